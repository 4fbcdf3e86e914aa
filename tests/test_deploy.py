# tools/deploy.py against a fake mpremote that records every call and keeps
# a board's files in a folder (tests/support/fake_mpremote.py): the exact command
# plan for both builds, refusal of boards it cannot serve, incremental re-runs,
# and the settings store written through the firmware's own Settings.
import hashlib
import json
import os
import shlex
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FAKE = os.path.join(ROOT, "tests", "support", "fake_mpremote.py")
sys.path.insert(0, os.path.join(ROOT, "tools"))

import deploy  # noqa: E402

pytestmark = pytest.mark.xdist_group("build-deploy")  # deploy compiles into build/deploy (conftest.py)

STOCK = {"name": "micropython", "version": [1, 28, 0], "mpy": 6 | (3 << 8) | (10 << 10), "platform": "esp32"}
MIP_PKGS = ["aioble-peripheral@0.2.1", "aioble-server@0.4.1", "ssd1306@0.1.0"]
MIP_CMD = ["mip", "install", "--target", "/lib"] + MIP_PKGS


def board(tmp_path, info=STOCK):
    b = tmp_path / "board"
    (b / "fs").mkdir(parents=True)
    (b / "board.json").write_text(json.dumps(info))
    return b


def run(b, *args, check=True):
    env = dict(os.environ, FAKE_BOARD=str(b))
    cmd = [sys.executable, os.path.join(ROOT, "tools", "deploy.py"),
           "--mpremote", shlex.join([sys.executable, FAKE])] + list(args)
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    if check:
        assert r.returncode == 0, r.stdout + r.stderr
    return r


def calls(b):
    p = b / "log.jsonl"
    if not p.exists():
        return []
    return [json.loads(line) for line in p.read_text().splitlines()]


def printed(out):
    # The commands deploy printed, as word lists after "mpremote".
    fake = shlex.join([sys.executable, FAKE])
    return [shlex.split(line[2 + len(fake):]) for line in out.splitlines() if line.startswith("$ " + fake)]


def expected_files():
    # Every module of lib/esp32motor as .mpy, its data files as they are,
    # the pinned microdot modules, boot.py and main.py.
    out = {}
    pkg = os.path.join(ROOT, "lib", "esp32motor")
    for folder, dirs, names in os.walk(pkg):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        for n in names:
            rel = os.path.relpath(os.path.join(folder, n), os.path.join(ROOT, "lib"))
            if n.endswith(".py"):
                out["/lib/" + rel[:-3] + ".mpy"] = "build/deploy/" + rel[:-3] + ".mpy"
            elif not n.endswith(".pyc"):
                out["/lib/" + rel] = "lib/" + rel
    for n in ("__init__", "microdot", "helpers", "websocket"):
        out["/lib/microdot/%s.mpy" % n] = "build/deploy/microdot/%s.mpy" % n
    out["/boot.py"] = "boot.py"
    out["/main.py"] = "main.py"
    return out


def split_chain(words):
    steps, cur = [], []
    for w in words + ["+"]:
        if w == "+":
            steps.append(cur)
            cur = []
        else:
            cur.append(w)
    return steps


@pytest.mark.parametrize("motors", ["four", "two"])
def test_dry_run_without_board_prints_the_whole_plan(motors, tmp_path):
    b = board(tmp_path)
    r = run(b, "--dry-run", "--motors", motors)
    cmds = printed(r.stdout)
    assert cmds[0] == ["exec", "<probe: version, mpy ABI, file hashes, stored motor mode>"]
    copy = split_chain(cmds[1])
    dirs = sorted({"/lib"} | {p.rsplit("/", 1)[0] for p in expected_files() if p.startswith("/lib/")})
    assert copy[: len(dirs)] == [["fs", "mkdir", ":" + d] for d in dirs]
    files = expected_files()
    assert copy[len(dirs):] == [["fs", "cp", "-f", files[k], ":" + k] for k in sorted(files)]
    assert cmds[2:] == [MIP_CMD, ["run", "<settings script>"], ["reset"]]
    assert '# settings: motor_mode="%s_motor"' % motors in r.stdout
    assert calls(b) == []  # no board was asked anything


def test_dry_run_with_a_port_only_asks(tmp_path):
    b = board(tmp_path)
    r = run(b, "--dry-run", "--port", "/dev/ttyUSB0", "--motors", "two")
    log = calls(b)
    assert len(log) == 1 and log[0]["argv"][:3] == ["connect", "/dev/ttyUSB0", "exec"]
    assert "DEPLOY-PROBE" in log[0]["argv"][3]
    cmds = printed(r.stdout)
    assert [c[:2] for c in cmds] == [["connect", "/dev/ttyUSB0"]] * 5
    assert cmds[-1][2:] == ["reset"]
    assert not os.listdir(b / "fs")


@pytest.mark.parametrize("info, why", [
    (dict(STOCK, version=[1, 22, 2]), "MicroPython 1.22.2; this firmware needs v1.28.0"),
    (dict(STOCK, version=[1, 19, 1], mpy=5), "MicroPython 1.19.1"),
    (dict(STOCK, version=[2, 0, 0], mpy=7), "loads .mpy v7"),
    (dict(STOCK, platform="rp2"), "not an esp32"),
    (dict(STOCK, name="circuitpython"), "not MicroPython"),
])
def test_refuses_a_board_it_cannot_serve(tmp_path, info, why):
    b = board(tmp_path, info)
    r = run(b, "--port", "/dev/ttyUSB0", check=False)
    assert r.returncode != 0
    assert "deploy refused" in r.stderr and why in r.stderr
    assert [c["argv"][2] for c in calls(b)] == ["exec"]  # asked, changed nothing
    assert not os.listdir(b / "fs")


def test_deploy_then_rerun_copies_only_what_changed(tmp_path):
    b = board(tmp_path)
    run(b, "--port", "p", "--motors", "two", "--wifi", "home net", "s3cret pw", "--radio", "wifi")
    fs = b / "fs"
    files = expected_files()
    for remote, src in files.items():
        assert (fs / remote.lstrip("/")).read_bytes() == open(os.path.join(ROOT, src), "rb").read()
    assert (fs / "lib/aioble/server.mpy").exists() and (fs / "lib/ssd1306.mpy").exists()
    stored = json.loads((fs / "settings.json").read_text())
    assert stored == {"motor_mode": "two_motor", "radio_mode": "wifi",
                      "wifi_ssid": "home net", "wifi_password": "s3cret pw"}
    first = [c["argv"][2:] for c in calls(b)]
    assert [w[0] for w in first] == ["exec", "fs", "mip", "run", "reset"]
    assert first[2] == MIP_CMD

    # Re-run, nothing changed: ask, write the settings, reset. The stored
    # credentials stay (the run gives none), the motor mode follows --motors.
    (b / "log.jsonl").unlink()
    run(b, "--port", "p", "--motors", "four")
    again = [c["argv"][2:] for c in calls(b)]
    assert [w[0] for w in again] == ["exec", "run", "reset"]
    stored = json.loads((fs / "settings.json").read_text())
    assert stored["motor_mode"] == "four_motor" and stored["wifi_password"] == "s3cret pw"

    # One changed module, one stale source file that would shadow its .mpy,
    # one file of ours the board lost: exactly those are fixed.
    (fs / "lib/esp32motor/app.mpy").write_bytes(b"old")
    (fs / "lib/esp32motor/app.py").write_bytes(b"old source")
    (fs / "lib/microdot/helpers.mpy").unlink()
    (b / "log.jsonl").unlink()
    run(b, "--port", "p")
    third = [c["argv"][2:] for c in calls(b)]
    assert split_chain(third[1]) == [
        ["fs", "cp", "-f", "build/deploy/esp32motor/app.mpy", ":/lib/esp32motor/app.mpy"],
        ["fs", "cp", "-f", "build/deploy/microdot/helpers.mpy", ":/lib/microdot/helpers.mpy"],
        ["fs", "rm", ":/lib/esp32motor/app.py"],
    ]
    assert not (fs / "lib/esp32motor/app.py").exists()
    assert hashlib.sha256((fs / "lib/esp32motor/app.mpy").read_bytes()).hexdigest() == \
        hashlib.sha256(open(os.path.join(ROOT, "build/deploy/esp32motor/app.mpy"), "rb").read()).hexdigest()


def test_existing_settings_are_kept(tmp_path):
    b = board(tmp_path)
    (b / "fs" / "settings.json").write_text(json.dumps(
        {"wifi_ssid": "old", "wifi_password": "keep me", "hostname": "robot-1", "radio_mode": "wifi"}))
    run(b, "--port", "p", "--motors", "two", "--no-mip")
    stored = json.loads((b / "fs" / "settings.json").read_text())
    assert stored == {"wifi_ssid": "old", "wifi_password": "keep me", "hostname": "robot-1",
                      "radio_mode": "wifi", "motor_mode": "two_motor"}
    assert "mip" not in [c["argv"][2] for c in calls(b)]


def test_password_is_never_on_a_command_line_or_printed(tmp_path):
    b = board(tmp_path)
    r = run(b, "--port", "p", "--wifi", "home", "pw-123456", "--no-mip")
    assert "pw-123456" not in r.stdout + r.stderr
    assert "wifi_password=********" in r.stdout
    for c in calls(b):
        assert "pw-123456" not in json.dumps(c["argv"])
    script = [c for c in calls(b) if c["argv"][2] == "run"][0]["script"]
    assert "pw-123456" in script  # it went to the board in the script file only
    run_file = [c for c in calls(b) if c["argv"][2] == "run"][0]["argv"][3]
    assert not os.path.exists(run_file)


def test_set_stores_settings_by_the_consoles_rules_and_masks_secrets(tmp_path):
    b = board(tmp_path)
    r = run(b, "--port", "p", "--motors", "two", "--no-mip", "--set", "mqtt_host=192.168.1.10",
            "--set", "mqtt_password=mq-98765", "--set", "mqtt_discovery=0")
    assert "mq-98765" not in r.stdout + r.stderr
    assert 'mqtt_discovery=false mqtt_host="192.168.1.10" mqtt_password=********' in r.stdout
    stored = json.loads((b / "fs" / "settings.json").read_text())
    assert (stored["mqtt_host"], stored["mqtt_password"], stored["mqtt_discovery"]) == ("192.168.1.10", "mq-98765", False)
    for item, why in (("mqtt_port=0", "mqtt_port must be between 1 and 65535"), ("nope=1", "Unknown setting 'nope'"),
                      ("mqtt_host", "--set takes NAME=VALUE"), ("wifi_password=x", "it has its own option")):
        c = board(tmp_path / item.replace("=", "_"))
        r = run(c, "--port", "p", "--set", item, check=False)
        assert r.returncode != 0 and why in r.stderr, r.stderr
        assert calls(c) == []


@pytest.mark.parametrize("ssid, pw, why", [
    ("x" * 33, "pw", "SSID must be 1-32 bytes"),
    ("", "pw", "SSID must be 1-32 bytes"),
    ("home", "p" * 65, "Password must be at most 64 bytes"),
])
def test_bad_credentials_are_refused_before_the_board_is_touched(tmp_path, ssid, pw, why):
    b = board(tmp_path)
    r = run(b, "--port", "p", "--wifi", ssid, pw, check=False)
    assert r.returncode != 0 and why in r.stderr
    assert calls(b) == []


def test_unix_port_target_uses_its_root_and_never_resets(tmp_path):
    b = board(tmp_path, dict(STOCK, platform="linux"))
    r = run(b, "--dry-run", "--port", "p", "--unix-root", "/srv/mp")
    cmds = printed(r.stdout)
    assert all(c[:3] == ["connect", "p", "resume"] for c in cmds)
    assert cmds[-2][3:] == ["mip", "install", "--target", "/srv/mp/lib"] + MIP_PKGS
    assert ["reset"] not in [c[3:] for c in cmds]
    assert ":/srv/mp/main.py" in cmds[1]



def test_package_json_is_in_mips_format_and_names_real_files():
    # mip's package.json: "urls" [board path, source], "deps" [name, version],
    # "version". Relative sources are files of this repository.
    with open(os.path.join(ROOT, "package.json")) as f:
        pj = json.load(f)
    assert set(pj) == {"urls", "deps", "version"}
    for dest, src in pj["urls"]:
        if src.startswith("https://"):
            assert dest.startswith("lib/microdot/") and "/v2.7.0/" in src
        else:
            assert src == dest and os.path.isfile(os.path.join(ROOT, src)), src
    listed = {d for d, s in pj["urls"]}
    for must in ("boot.py", "main.py", "lib/esp32motor/__init__.py", "lib/esp32motor/main.py",
                 "lib/esp32motor/app.py", "lib/microdot/microdot.py"):
        assert must in listed
    assert pj["deps"] == [[n, deploy.MIP_PACKAGES[n][0]] for n in sorted(deploy.MIP_PACKAGES)]
    import esp32motor

    assert pj["version"] == esp32motor.VERSION


def test_package_json_lists_every_file_of_the_package():
    # A module missing from package.json is a board that fails to import it
    # after `mip install`; regenerate it whenever the package changes.
    with open(os.path.join(ROOT, "package.json")) as f:
        on_disk = f.read()
    assert on_disk == deploy.package_json_text(), "package.json is stale: run make package-json"


def test_package_json_generator_lists_every_file_it_is_given(tmp_path, monkeypatch):
    monkeypatch.setattr(deploy, "_tracked_files", lambda folder: ["lib/esp32motor/a.py", "lib/esp32motor/http/ui.html"])
    pj = json.loads(deploy.package_json_text())
    assert pj["urls"][:2] == [["lib/esp32motor/a.py", "lib/esp32motor/a.py"],
                              ["lib/esp32motor/http/ui.html", "lib/esp32motor/http/ui.html"]]
    assert pj["urls"][-2:] == [["boot.py", "boot.py"], ["main.py", "main.py"]]


def test_board_overrides_are_checked_by_board_config_and_stored(tmp_path):
    b = board(tmp_path)
    good = tmp_path / "pins.json"
    good.write_text(json.dumps({"st_echo": True, "servo_pin": 12}))
    run(b, "--port", "p", "--motors", "two", "--board", str(good), "--no-mip")
    stored = json.loads((b / "fs" / "settings.json").read_text())
    assert stored["board"] == {"st_echo": True, "servo_pin": 12}

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"motor_pins": [[25, 21, 17]]}))  # two_motor needs two
    (b / "log.jsonl").unlink()
    r = run(b, "--port", "p", "--motors", "two", "--board", str(bad), check=False)
    assert r.returncode != 0 and "one (pwm, in1, in2) per motor" in r.stderr
    bad.write_text(json.dumps({"sevro_pin": 12}))
    r = run(b, "--port", "p", "--board", str(bad), check=False)
    assert r.returncode != 0 and "unknown board option sevro_pin" in r.stderr
    assert calls(b) == []


def test_board_side_scripts_compile_for_micropython(tmp_path):
    # The probe and the settings script run on the board: MicroPython's own
    # compiler (the pinned mpy-cross) must take them.
    for name, text in (
        ("probe.py", deploy.PROBE % {"lib": "/lib", "root": "/", "mark": "M"}),
        ("settings.py", deploy.SETTINGS_SCRIPT % {"root": "/", "lib": "/lib", "values": "{}", "mark": "M"}),
    ):
        src = tmp_path / name
        src.write_text(text)
        r = subprocess.run([deploy._mpy_cross(), "-o", str(tmp_path / "out.mpy"), str(src)],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr


def test_default_mpremote_is_this_pythons_module_without_an_activated_venv(tmp_path):
    # A newcomer runs .venv/bin/python tools/deploy.py with nothing on PATH:
    # the plan names the venv's own mpremote, run as a module.
    env = {k: v for k, v in os.environ.items() if k not in ("MPREMOTE", "VIRTUAL_ENV")}
    env["PATH"] = str(tmp_path)  # no mpremote anywhere on PATH
    r = subprocess.run([sys.executable, os.path.join(ROOT, "tools", "deploy.py"), "--dry-run", "--motors", "two"],
                       cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = [line for line in r.stdout.splitlines() if line.startswith("$ ")]
    assert lines and all(shlex.split(line[2:])[1:3] == ["-m", "mpremote"] for line in lines)
    assert os.path.samefile(shlex.split(lines[0][2:])[0], sys.executable)
    assert "# deploying esp32motor %s" % deploy.VERSION in r.stdout


def test_missing_mpremote_is_one_line_saying_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "mpremote", None)  # import fails
    monkeypatch.setattr(deploy.shutil, "which", lambda name: None)
    with pytest.raises(SystemExit) as e:
        deploy.mpremote_command(None)
    msg = str(e.value)
    assert "\n" not in msg and "mpremote" in msg and "make venv" in msg and "pip install mpremote" in msg
    assert deploy.mpremote_command("my-mpremote --x") == ["my-mpremote", "--x"]


def test_deploy_reports_the_version_the_board_holds(tmp_path):
    b = board(tmp_path)
    r = run(b, "--port", "p", "--motors", "two")
    assert "# the board holds esp32motor %s" % deploy.VERSION in r.stdout


def test_rerun_without_motors_keeps_the_stored_mode_and_says_why(tmp_path):
    b = board(tmp_path)
    r = run(b, "--port", "p", "--motors", "two")
    assert "# motor mode: two_motor, written (--motors two)" in r.stdout
    for args in (("--port", "p"), ("--port", "p", "--radio", "wifi")):
        r = run(b, *args)
        assert "# motor mode: two_motor, kept: the board stores it and --motors was not given" in r.stdout
        stored = json.loads((b / "fs" / "settings.json").read_text())
        assert stored["motor_mode"] == "two_motor", stored
    r = run(b, "--port", "p", "--motors", "four", "--dry-run")
    assert "# motor mode: four_motor, written (--motors four) (the board stores two_motor)" in r.stdout
    assert json.loads((b / "fs" / "settings.json").read_text())["motor_mode"] == "two_motor"  # a dry run
    run(b, "--port", "p", "--motors", "four")
    assert json.loads((b / "fs" / "settings.json").read_text())["motor_mode"] == "four_motor"
    r = run(board(tmp_path / "new"), "--dry-run")
    assert "# motor mode: four_motor, the firmware's default: the board stores none" in r.stdout


def test_staleness_is_decided_by_content_not_by_time(tmp_path):
    src, dst = tmp_path / "m.py", tmp_path / "out" / "m.mpy"
    src.write_text("X = 1\n")
    assert deploy._compile(str(src), str(dst), "m.py") is True
    first = dst.read_bytes()
    assert deploy._compile(str(src), str(dst), "m.py") is False  # unchanged: kept
    # An edit that keeps an old time (a checkout, cp -p): compiled again.
    old = os.path.getmtime(dst) - 3600
    src.write_text("X = 2\n")
    os.utime(src, (old, old))
    assert deploy._compile(str(src), str(dst), "m.py") is True
    assert dst.read_bytes() != first
    # --force compiles what is up to date.
    os.utime(dst, (old, old))
    assert deploy._compile(str(src), str(dst), "m.py", force=True) is True
    assert os.path.getmtime(dst) > old


def test_build_tree_keeps_only_what_the_board_gets(tmp_path):
    # A module the package moved or dropped leaves no .mpy behind in the build tree.
    for rel in ("pkg/kept.mpy", "pkg/kept.mpy.src-sha256", "pkg/moved.mpy", "pkg/moved.mpy.src-sha256",
                "pkg/ui.html", "MPY_CROSS"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("x")
    deploy.prune(str(tmp_path), [str(tmp_path / "pkg" / "kept.mpy")])
    left = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert left == ["MPY_CROSS", "pkg/kept.mpy", "pkg/kept.mpy.src-sha256", "pkg/ui.html"]
