// Runs one benchmark script (tools/bench/vm_*.py) in a fresh MicroPython VM
// (WebAssembly port): heap, import time and speed of the device package.
//   node tests/vm/bench.mjs SCRIPT CONFIG_JSON LIB_DIR...
// Each LIB_DIR's .py/.mpy files go under /proj/lib (mpy-cross output or the
// sources); the simulated board and its virtual servos under /proj/tools,
// the benchmarks' shared cases (tools/bench/cases.py) under /proj/bench.
// The script reads CONFIG (a JSON string), defines async main() (awaited
// here) and prints its result lines.
import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "../..");
const [script, config, ...libs] = process.argv.slice(2);
// The soak (tools/bench/soak.py) starts the heap at the board's 56 KiB and
// hands its ROM filesystem image to the VM itself, outside the GC heap (the
// VM mounts it at /rom), as a board's ROMFS partition is flash.
const { heapsize, romfs } = JSON.parse(config || "{}");
if (!script || !config) {
  console.error("usage: node tests/vm/bench.mjs SCRIPT CONFIG_JSON LIB_DIR...");
  process.exit(2);
}

const mp = await loadMicroPython({
  ...(heapsize ? { heapsize } : {}),
  ...(romfs ? { romfs: fs.readFileSync(romfs) } : {}),
  stdout: (l) => process.stdout.write(l + "\n"),
  stderr: (l) => process.stderr.write(l + "\n"),
  linebuffer: true,
});

function mkdirp(p) {
  let cur = "";
  for (const part of p.split("/").filter(Boolean)) {
    cur += "/" + part;
    try { mp.FS.mkdir(cur); } catch (e) { /* exists */ }
  }
}
function copyTree(src, dst) {
  mkdirp(dst);
  for (const e of fs.readdirSync(src, { withFileTypes: true })) {
    const s = path.join(src, e.name), d = dst + "/" + e.name;
    if (e.isDirectory()) { if (e.name !== "__pycache__") copyTree(s, d); }
    else if (/\.(py|mpy|html)$/.test(e.name)) mp.FS.writeFile(d, fs.readFileSync(s));  // ui.html: the page
  }
}

// A LIB_DIR ending in .romfs is a ROM filesystem image (vm_heap.py mounts it).
for (const lib of libs) {
  if (lib.endsWith(".romfs")) mkdirp("/proj"), mp.FS.writeFile("/proj/app.romfs", fs.readFileSync(lib));
  else copyTree(lib, "/proj/lib");
}
copyTree(path.join(root, "tools/simulator"), "/proj/tools/simulator");  // the simulated board (.py)
mkdirp("/proj/bench");
mp.FS.writeFile("/proj/bench/cases.py", fs.readFileSync(path.join(root, "tools", "bench", "cases.py")));
mkdirp("/proj/state");  // the simulated flash (settings)
mp.globals.set("CONFIG", config);
try {
  await mp.runPythonAsync(fs.readFileSync(script, "utf8"));
  await mp.runPythonAsync("await main()");
} catch (e) {
  console.error(e.message || e);
  process.exit(1);
}
process.exit(0);  // tasks the script left sleeping would keep node alive
