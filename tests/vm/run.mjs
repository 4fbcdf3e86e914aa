// Runs the pure-logic tests (tests/pure) under the real MicroPython VM
// (WebAssembly port). The device package, the simulated board and the test
// data are copied into the VM's filesystem; mpy=1 loads .mpy files instead.
import { loadMicroPython } from "@micropython/micropython-webassembly-pyscript";
import fs from "node:fs";
import path from "node:path";
import { fileURLToPath } from "node:url";

const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "../..");
const args = process.argv.slice(2);
const mpyDir = process.env.VM_MPY_DIR || "";  // a tree of .mpy files built by mpy-cross

let out = "";
const mp = await loadMicroPython({
  stdout: (l) => { process.stdout.write(l + "\n"); out += l + "\n"; },
  stderr: (l) => process.stderr.write(l + "\n"),
  linebuffer: true,
});

function copyTree(src, dst, filter) {
  mp.FS.mkdirTree ? mp.FS.mkdirTree(dst) : mkdirp(dst);
  for (const e of fs.readdirSync(src, { withFileTypes: true })) {
    const s = path.join(src, e.name), d = dst + "/" + e.name;
    if (e.isDirectory()) { if (e.name !== "__pycache__") copyTree(s, d, filter); }
    else if (filter(e.name)) mp.FS.writeFile(d, fs.readFileSync(s));
  }
}
function mkdirp(p) {
  let cur = "";
  for (const part of p.split("/").filter(Boolean)) {
    cur += "/" + part;
    try { mp.FS.mkdir(cur); } catch (e) { /* exists */ }
  }
}

const py = (n) => n.endsWith(".py");
if (mpyDir) copyTree(mpyDir, "/proj/lib", (n) => n.endsWith(".mpy"));
else copyTree(path.join(root, "lib"), "/proj/lib", (n) => py(n) || n.endsWith(".html"));  // ui.html ships with the package
// the simulator's package: the simulated board, its partitions and virtual servos
copyTree(path.join(root, "tools/simulator"), "/proj/tools/simulator", py);
copyTree(path.join(root, "tests/pure"), "/proj/tests/pure", py);
copyTree(path.join(root, "tests/data"), "/proj/tests/data", () => true);
// the board's main.py (tests/pure/test_ota.py starts each package from it)
mp.FS.writeFile("/proj/main.py", fs.readFileSync(path.join(root, "main.py")));
// Package folders from the venv (e.g. microdot), colon-separated; each keeps
// its name under /proj/extra so `import microdot.websocket` works.
for (const extra of (process.env.VM_EXTRA_LIB || "").split(":").filter(Boolean))
  copyTree(extra, "/proj/extra/" + path.basename(extra), py);

let mods = args.length ? args : fs.readdirSync(path.join(root, "tests/pure"))
  .filter((n) => n.startsWith("test_") && n.endsWith(".py")).map((n) => n.slice(0, -3)).sort();
mp.globals.set("MODS", mods.join(","));
mp.FS.mkdirTree ? mp.FS.mkdirTree("/tmp/vm") : mkdirp("/tmp/vm");

await mp.runPythonAsync(fs.readFileSync(path.join(root, "tests/vm/runner.py"), "utf8"));
const m = out.match(/^VM RESULT ran=(\d+) failed=(\d+) skipped=(\d+)$/m);
if (!m) { console.error("VM runner printed no result"); process.exit(2); }
process.exit(Number(m[2]) === 0 && Number(m[1]) > 0 ? 0 : 1);
