# manifest.py and the board definitions, evaluated with recording stand-ins
# for MicroPython's manifest functions (tools/manifestfile.py's API: include,
# require, package, module, freeze, metadata, options): every file they name
# exists, and the image freezes the modules tools/deploy.py copies.
import ast
import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BOARDS = os.path.join(ROOT, "firmware", "boards")
sys.path.insert(0, os.path.join(ROOT, "tools"))

import deploy  # noqa: E402
import frozen  # noqa: E402

PORT_DIR = "/<esp32 port>"  # the port's own files are not in this repo
BUILDS = {"four": "ESP32_FOUR_MOTOR", "two": "ESP32_TWO_MOTOR"}


class Options:
    def __init__(self, kw):
        self._kw = kw

    def defaults(self, **kw):
        self._kw = dict(kw, **self._kw)

    def __getattr__(self, name):
        return self._kw.get(name)


class Recorder:
    def __init__(self):
        self.dirs = []
        self.port_includes = []
        self.requires = []
        self.modules = {}  # dotted name -> source file
        self.freezes = []

    def _path(self, path):
        path = path.replace("$(PORT_DIR)", PORT_DIR).replace("$(BOARD_DIR)", self.dirs[0])
        assert "$(" not in path, "unknown path variable in " + path
        return os.path.normpath(os.path.join(self.dirs[-1], path))

    def run(self, manifest, **kw):
        if os.path.isdir(manifest):
            manifest = os.path.join(manifest, "manifest.py")
        assert os.path.isfile(manifest), manifest
        self.dirs.append(os.path.dirname(manifest))
        g = {"include": self.include, "require": self.require, "package": self.package,
             "module": self.module, "freeze": self.freeze, "metadata": lambda **k: None,
             "options": Options(kw)}
        try:
            with open(manifest) as f:
                exec(compile(f.read(), manifest, "exec"), g)
        finally:
            self.dirs.pop()

    def include(self, path, **kw):
        if path.startswith("$(PORT_DIR)"):
            self.port_includes.append(path)
            return
        self.run(self._path(path), **kw)

    def require(self, name, **kw):
        self.requires.append(name)

    def _add(self, base, rel):
        src = os.path.join(base, rel)
        assert os.path.isfile(src), "manifest names a missing file: " + src
        name = rel[:-3].replace("/", ".")
        if name.endswith(".__init__"):
            name = name[: -len(".__init__")]
        assert name not in self.modules, "frozen twice: " + name
        self.modules[name] = src

    def package(self, name, files=None, base_path=".", opt=None):
        base = self._path(base_path)
        top = os.path.join(base, name)
        assert os.path.isdir(top), "manifest names a missing package: " + top
        if files is None:
            for folder, dirs, names in os.walk(top):
                dirs[:] = [d for d in dirs if d != "__pycache__"]
                for n in names:
                    if n.endswith(".py"):
                        self._add(base, os.path.relpath(os.path.join(folder, n), base))
        else:
            for f in files:
                self._add(base, name + "/" + f)

    def module(self, path, base_path=".", opt=None):
        assert path.endswith(".py")
        self._add(self._path(base_path), path)

    def freeze(self, path, script=None, opt=None):
        self.freezes.append((path, script))


@pytest.fixture(scope="module")
def inputs():
    # What `make firmware` makes before the port reads the manifest.
    frozen.fetch_microdot()
    frozen.generate()


def evaluate(build):
    r = Recorder()
    r.dirs.append(os.path.join(BOARDS, BUILDS[build]))
    r.run(os.path.join(BOARDS, BUILDS[build], "manifest.py"))
    return r


def deployed_modules():
    # Module names deploy copies; a data file is frozen as its generated module.
    names = set()
    for rel, (src, compiled) in deploy.package_files().items():
        if compiled:
            name = rel[:-4].replace("/", ".")
            names.add(name[: -len(".__init__")] if name.endswith(".__init__") else name)
        else:
            assert rel == "esp32motor/http/ui.html", "deploy copies a data file the image lacks: " + rel
            names.add(frozen.UI_MODULE)
    return names


@pytest.mark.parametrize("build", sorted(BUILDS))
def test_every_named_file_exists_and_nothing_is_frozen_twice(build, inputs):
    r = evaluate(build)  # the asserts are in the recorder
    assert r.port_includes == ["$(PORT_DIR)/boards/manifest.py"]
    assert r.freezes == []  # package()/module() only: they say what is frozen
    for name, src in r.modules.items():
        assert not src.startswith(os.path.join(ROOT, "tools")), name + " is a host tool"


@pytest.mark.parametrize("build", sorted(BUILDS))
def test_frozen_paths_give_distinct_c_names(build, inputs):
    # mpy-tool names each frozen module's C symbols after its path with "/"
    # made "_" (esp32motor/board/__init__.py and esp32motor_board/__init__.py would clash).
    r = evaluate(build)
    names = {}
    for name, src in r.modules.items():
        path = name.replace(".", "/") + ("/__init__.py" if src.endswith("__init__.py") else ".py")
        names.setdefault(path.replace("/", "_")[:-3], []).append(path)
    assert [p for p in names.values() if len(p) > 1] == []


@pytest.mark.parametrize("build", sorted(BUILDS))
def test_the_image_freezes_what_deploy_copies(build, inputs):
    r = evaluate(build)
    # main.py: deploy copies it to the filesystem's root, the image freezes it
    extra = {"main"} | ({"esp32motor_board"} if build == "two" else set())
    assert set(r.modules) == deployed_modules() | extra
    assert sorted(r.requires) == sorted(deploy.MIP_PACKAGES)


@pytest.mark.parametrize("build", sorted(BUILDS))
def test_a_flashed_image_starts_the_app_by_itself(build, inputs):
    # The port runs a frozen main.py (shared/runtime/pyexec.c looks among the
    # frozen modules first): erase-flash and write-flash leave a filesystem
    # with only the port's boot.py, and the board must still boot the app.
    r = evaluate(build)
    assert r.modules.get("main") == os.path.join(ROOT, "main.py")
    assert "ota.start" in open(r.modules["main"]).read()


def test_only_the_aioble_parts_in_use():
    r = Recorder()
    r.dirs.append(ROOT)
    r.run(os.path.join(ROOT, "manifest.py"))
    assert "aioble" not in r.requires  # the umbrella package pulls in every role
    assert set(r.requires) == {"aioble-peripheral", "aioble-server", "ssd1306"}


# Modules the esp32 port provides (built in, frozen by the port's manifest) and
# the C user module; anything else a device file imports must be frozen here.
_PORT_MODULES = set(
    "array asyncio binascii bluetooth builtins cmath collections cryptolib deflate errno esp esp32 "
    "framebuf gc hashlib heapq io json machine math micropython network os platform random re select "
    "socket ssl struct sys time tls uctypes vfs _thread stbus".split()
)


def _imports(path):
    # Top-level names a file imports, leaving out imports guarded by an
    # `except ImportError` (CPython fallbacks) and the package's own.
    tree = ast.parse(open(path).read(), path)
    guarded = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Try) and any(
            h.type is not None and "ImportError" in ast.dump(h.type) for h in node.handlers
        ):
            for sub in node.body:
                guarded.update(id(n) for n in ast.walk(sub))
    names = set()
    for node in ast.walk(tree):
        if id(node) in guarded:
            continue
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module)
    return names


def test_every_import_of_the_device_code_is_in_the_image(inputs):
    r = evaluate("four")
    frozen_top = {m.split(".")[0] for m in r.modules}
    by_require = {"aioble": "aioble-", "ssd1306": "ssd1306", "aiorepl": "aiorepl"}
    missing = []
    for folder, dirs, names in os.walk(os.path.join(ROOT, "lib")):
        for n in names:
            if not n.endswith(".py"):
                continue
            path = os.path.join(folder, n)
            for name in _imports(path):
                top = name.split(".")[0]
                if top in _PORT_MODULES:
                    continue
                if top in by_require:
                    ok = any(q.startswith(by_require[top]) for q in r.requires)
                elif top == "microdot":
                    ok = name in r.modules or name == "microdot"
                else:
                    ok = top in frozen_top
                if not ok:
                    missing.append("%s imports %s" % (os.path.relpath(path, ROOT), name))
    assert missing == []


def test_frozen_microdot_modules_import_only_each_other(inputs):
    r = evaluate("four")
    for name, src in r.modules.items():
        if name.split(".")[0] != "microdot":
            continue
        for imp in _imports(src):
            if imp.startswith("microdot"):
                assert imp in r.modules, "%s needs %s" % (name, imp)


def test_generated_board_module_sets_the_two_motor_default(inputs):
    gen = os.path.join(ROOT, "build", "gen", "two_motor")
    code = "import sys; sys.path[:0] = %r; from esp32motor import board; print(board.default_mode())"
    out = subprocess.run([sys.executable, "-c", code % [gen, os.path.join(ROOT, "lib")]],
                         capture_output=True, text=True, check=True).stdout
    assert out.strip() == "two_motor"
    # without it the image's default is four_motor
    out = subprocess.run([sys.executable, "-c", code % [os.path.join(ROOT, "lib")]],
                         capture_output=True, text=True, check=True).stdout
    assert out.strip() == "four_motor"


def test_generated_page_module_holds_the_page_bytes(inputs):
    g = {}
    with open(os.path.join(ROOT, "build", "gen", frozen.UI_MODULE + ".py")) as f:
        exec(f.read(), g)
    with open(frozen.UI_HTML, "rb") as f:
        assert g["PAGE"] == f.read()


@pytest.mark.parametrize("build", sorted(BUILDS))
def test_board_definition_is_esp32_generic_with_ble_and_the_c_module(build):
    d = os.path.join(BOARDS, BUILDS[build])
    assert sorted(n for n in os.listdir(d) if not n.startswith(".")) == [
        "manifest.py", "mpconfigboard.cmake", "mpconfigboard.h", "mpconfigvariant_OTA.cmake"]
    # VARIANT=OTA: the port's OTA layout plus the bootloader's rollback
    ota = open(os.path.join(d, "mpconfigvariant_OTA.cmake")).read()
    assert "boards/ESP32_GENERIC/sdkconfig.ota" in ota and "${MICROPY_BOARD_DIR}/../sdkconfig.rollback" in ota
    with open(os.path.join(BOARDS, "sdkconfig.rollback")) as f:
        assert "CONFIG_BOOTLOADER_APP_ROLLBACK_ENABLE=y" in f.read()
    cmake = open(os.path.join(d, "mpconfigboard.cmake")).read()
    defaults = re.search(r"set\(SDKCONFIG_DEFAULTS(.*?)\)", cmake, re.S).group(1).split()
    assert defaults == ["boards/sdkconfig.base", "boards/sdkconfig.ble"]  # as ESP32_GENERIC
    assert "set(MICROPY_FROZEN_MANIFEST ${MICROPY_BOARD_DIR}/manifest.py)" in cmake
    mods = re.search(r"set\(USER_C_MODULES (\S+)\)", cmake).group(1)
    assert os.path.isfile(os.path.normpath(mods.replace("${MICROPY_BOARD_DIR}", d)))
    h = open(os.path.join(d, "mpconfigboard.h")).read()
    assert '#define MICROPY_HW_MCU_NAME "ESP32"' in h
    assert "%s_motor" % build in h


def _mpconfig(mp, minor):
    (mp / "py").mkdir(parents=True, exist_ok=True)
    (mp / "py" / "mpconfig.h").write_text("#define MICROPY_VERSION_MAJOR (1)\n#define MICROPY_VERSION_MINOR (%d)\n"
                                          "#define MICROPY_VERSION_MICRO (0)\n" % minor)


def _make_firmware(tmp_path, mp, idf):
    # make firmware with a PATH that has idf.py or not (nothing else of ours).
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    if idf:
        (bin_dir / "idf.py").write_text("#!/bin/sh\n")
        (bin_dir / "idf.py").chmod(0o755)
    env = dict(os.environ, PATH="%s:/usr/bin:/bin" % bin_dir)
    r = subprocess.run(["make", "--no-print-directory", "firmware", "BOARD=four", "MPY_DIR=%s" % mp],
                       cwd=ROOT, env=env, capture_output=True, text=True)
    assert r.returncode != 0
    return r.stdout + r.stderr


def test_make_firmware_checks_esp_idf_first_then_shows_and_checks_the_checkout(tmp_path):
    # The order a newcomer meets them: no idf.py is said before anything about
    # the checkout (its submodules target needs idf.py too).
    mp = tmp_path / "mp"
    (mp / "ports" / "esp32").mkdir(parents=True)
    (mp / "ports" / "esp32" / "Makefile").write_text("all:\n\t@echo PORT RAN\n")
    out = _make_firmware(tmp_path, mp, idf=False)
    assert "ESP-IDF is not set up" in out and "export.sh" in out and "micropython-lib" not in out

    out = _make_firmware(tmp_path, mp, idf=True)
    assert "MPY_DIR = %s" % mp in out and "is not a MicroPython checkout" in out

    _mpconfig(mp, 27)
    out = _make_firmware(tmp_path, mp, idf=True)
    assert "MicroPython checkout: v1.27.0" in out and "needs MicroPython v1.28" in out
    assert "submodules" not in out and "PORT RAN" not in out

    _mpconfig(mp, 28)
    out = _make_firmware(tmp_path, mp, idf=True)
    assert "MicroPython checkout: v1.28.0" in out
    assert "micropython-lib missing: make -C %s/ports/esp32 BOARD_DIR=" % mp in out and "PORT RAN" not in out


def test_make_firmware_runs_the_port_with_the_board_the_c_module_and_the_manifest(tmp_path, inputs):
    # A stand-in for the esp32 port's make and for idf.py: the recipe runs for
    # real and the port sees exactly these variables.
    port = tmp_path / "mp" / "ports" / "esp32"
    port.mkdir(parents=True)
    (port / "Makefile").write_text(
        "all:\n\t@echo PORT BOARD_DIR=$(BOARD_DIR) USER_C_MODULES=$(USER_C_MODULES)"
        " FROZEN_MANIFEST=$(FROZEN_MANIFEST) BOARD=$(BOARD)\n"
        "\tmkdir -p $(BUILD) && echo image > $(BUILD)/firmware.bin\n")
    (tmp_path / "mp" / "lib" / "micropython-lib").mkdir(parents=True)
    (tmp_path / "mp" / "lib" / "micropython-lib" / "README.md").write_text("")
    _mpconfig(tmp_path / "mp", 28)
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    (bin_dir / "idf.py").write_text("#!/bin/sh\n")
    (bin_dir / "idf.py").chmod(0o755)
    env = dict(os.environ, PATH="%s:%s" % (bin_dir, os.environ["PATH"]))
    r = subprocess.run(["make", "--no-print-directory", "firmware", "BOARD=two", "MPY_DIR=%s" % (tmp_path / "mp"),
                        "BUILD=%s" % (tmp_path / "out")], cwd=ROOT, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    b = "%s/firmware/boards/ESP32_TWO_MOTOR" % ROOT
    assert ("PORT BOARD_DIR=%s USER_C_MODULES=%s/firmware/cmodules/micropython.cmake FROZEN_MANIFEST=%s/manifest.py"
            " BOARD=ESP32_TWO_MOTOR" % (b, ROOT, b)) in r.stdout
    fw = tmp_path / "out" / "firmware-two" / "firmware.bin"
    assert fw.read_text() == "image\n"
    assert "esptool --chip esp32 --port PORT --baud 460800 write-flash 0x1000 %s" % fw in r.stdout

    bad = subprocess.run(["make", "--no-print-directory", "firmware", "BOARD=three", "MPY_DIR=%s" % (tmp_path / "mp")],
                         cwd=ROOT, env=env, capture_output=True, text=True)
    assert bad.returncode != 0 and "BOARD must be four or two" in bad.stdout
