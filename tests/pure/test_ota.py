# Over-the-air updates on the real application and the simulated board,
# through the server's own connection handler (the path real sockets take):
# the signature, every refusal changing nothing, the switch, the probation
# rules, the firmware path on the simulated partitions, bounded memory.
import asyncio
import hashlib
import json
import os

from esp32motor import VERSION, http
from esp32motor.ota import appslot, receive as ota, status as ota_status
from esp32motor.errors import CommandError
from esp32motor.ota.format import Hmac, build, check_path, hexlify, parse_line, version_tuple
from simulator.flash import SimFlash, image_version, make_image
from helpers import AsyncTestCase, make_app

KEY = "board-secret"
ROOT = __file__.rsplit("/", 3)[0]  # the tree (the VM copies main.py there too)
MPY = "none" if ota_status.MPY is None else str(ota_status.MPY)


def sha(b):
    return hexlify(hashlib.sha256(b).digest())


def app_files(version="0.2.0"):
    # The few modules a bundle must have, and the page.
    return [
        ("esp32motor/__init__.py", ('VERSION = "%s"\n' % version).encode()),
        ("esp32motor/main.py", b"def start():\n    pass\n"),
        ("esp32motor/app.py", b"# app\n" * 50),
        ("esp32motor/http/ui.html", b"<html></html>\n"),
    ]


def bundle(files=None, key=KEY, version="0.2.0", motor_mode="four_motor", mpy=MPY, kind="bundle",
           listed=None, force=False):
    # -> the upload's bytes; `listed` overrides the manifest's entries.
    files = app_files(version) if files is None else files
    entries = listed if listed is not None else [("file", len(b), sha(b), p) for p, b in files]
    meta = {"kind": kind, "version": version, "motor_mode": motor_mode, "mpy": mpy}
    if force:
        meta["force"] = "yes"
    return build(key.encode(), meta, entries) + b"".join(b for _, b in files)


def firmware(image, key=KEY, version="0.2.0", motor_mode="four_motor"):
    meta = {"kind": "firmware", "version": version, "motor_mode": motor_mode}
    return build(key.encode(), meta, [("image", len(image), sha(image))]) + image


class Stream:
    # A client's socket: the request in pieces, from byte strings or
    # (generator of pieces) so a large upload is never one object here.
    def __init__(self, *parts, cut=None):
        self.parts = list(parts)
        self.cut = cut  # stop sending after this many bytes (a dropped client)
        self.sent = 0

    async def read(self, n=-1):
        while self.parts:
            p = self.parts[0]
            if not isinstance(p, (bytes, bytearray)):
                try:
                    p = next(p)
                except StopIteration:
                    self.parts.pop(0)
                    continue
                self.parts.insert(0, p)  # the generator stays after its piece
            b, rest = p[:n if n > 0 else len(p)], p[n if n > 0 else len(p):]
            if self.cut is not None:
                b = b[:max(0, self.cut - self.sent)]
                if not b:
                    return b""
            self.sent += len(b)
            if rest:
                self.parts[0] = rest
            else:
                self.parts.pop(0)
            return b
        return b""

    async def readexactly(self, n):
        b = b""
        while len(b) < n:
            c = await self.read(n - len(b))
            if not c:
                raise EOFError
            b += c
        return b


class _Writer:
    def __init__(self):
        self.data = bytearray()

    def get_extra_info(self, name):
        return ("127.0.0.1", 1234)

    async def awrite(self, b):
        self.data += b

    async def aclose(self):
        pass


def tree(folder):
    # Every file under folder and its hash: what "nothing changed" compares.
    out = {}

    def walk(d):
        for n in sorted(os.listdir(d)):
            p = d + "/" + n
            if os.stat(p)[0] & 0x4000:
                walk(p)
            else:
                with open(p, "rb") as f:
                    out[p[len(folder):]] = sha(f.read())

    walk(folder)
    return out


class Base(AsyncTestCase):
    def setUp(self):
        self.app = make_app()
        self.board = self.app.board
        self.folder = self.board.storage
        self.app.settings.update({"ota_key": KEY})
        self.api = http.create_app(self.app)
        self.reboots = []
        self.app.commands.reboot_hook = self.reboots.append

    async def post(self, path, *body, length=None, cut=None, headers=b""):
        n = length if length is not None else sum(len(b) for b in body)
        head = b"POST " + path.encode() + b" HTTP/1.1\r\nContent-Length: " + str(n).encode() + b"\r\n" + headers + b"\r\n"
        return await self.send(Stream(head, *body, cut=None if cut is None else len(head) + cut))

    async def send(self, stream):
        w = _Writer()
        # in a task of its own, as the server runs each connection (the VM's
        # top-level coroutine cannot be woken by asyncio.wait_for)
        await asyncio.create_task(self.api.handle_request(stream, w))
        head, _, body = bytes(w.data).partition(b"\r\n\r\n")
        status = int(head.split(b" ", 2)[1])
        if body[:1] == b"{":
            body = json.loads(body)
        return status, body

    async def get(self, path):
        return await self.send(Stream(b"GET " + path.encode() + b" HTTP/1.1\r\n\r\n"))

    def record(self):
        return appslot.load(self.folder)


class FormatTest(AsyncTestCase):
    def test_hmac_sha256_rfc4231(self):
        # RFC 4231 test cases 1, 2 and 6 (a key longer than the block).
        for key, data, mac in (
            (b"\x0b" * 20, b"Hi There", "b0344c61d8db38535ca8afceaf0bf12b881dc200c9833da726e9376c2e32cff7"),
            (b"Jefe", b"what do ya want for nothing?",
             "5bdcc146bf60754e6a042426089575c75a003f089d2739839dec58b964ec3843"),
            (b"\xaa" * 131, b"Test Using Larger Than Block-Size Key - Hash Key First",
             "60e431591ee0b67f0d8a26aacbf5b77f8e0bc6213728c5140546040f0ee37f54"),
        ):
            h = Hmac(key)
            h.update(data[:5])
            h.update(data[5:])  # in pieces, as an upload arrives
            self.assertEqual(h.hexdigest(), mac)

    def test_manifest_lines(self):
        s = "ab" * 32
        self.assertEqual(parse_line("file 12 %s esp32motor/app.mpy" % s), ("file", (12, s, "esp32motor/app.mpy")))
        self.assertEqual(parse_line("image 9 %s" % s), ("image", (9, s, None)))
        self.assertEqual(parse_line("version 0.2.0"), ("version", "0.2.0"))
        for bad in ("file 12 %s ../boot.py" % s, "file 12 %s /lib/x.py" % s, "file 12 %s main.py" % s,
                    "file 12 %s esp32motor/../../x" % s, "file x %s esp32motor/a.py" % s,
                    "file 1 %s esp32motor/a.py" % s[:-1], "run rm -rf", "version", "file 1 2"):
            with self.assertRaises(CommandError):
                parse_line(bad)
        self.assertEqual(check_path("esp32motor/st3215/bus.mpy"), "esp32motor/st3215/bus.mpy")
        self.assertTrue(version_tuple("0.10.0") > version_tuple("0.9.1"))


class DecideTest(AsyncTestCase):
    # appslot.decide: the probation rules, before any app code runs.
    def test_trial_boots_once_then_rolls_back(self):
        rec = {"crashes": 0, "app": "app2", "prev": "app1",
               "trial": {"kind": "bundle", "version": "0.3.0", "from": "0.2.0", "booted": False}}
        new, trial = appslot.decide(rec)
        self.assertTrue(trial)
        self.assertEqual((new["app"], new["trial"]["booted"]), ("app2", True))
        again, trial = appslot.decide(new)  # it never said it was healthy
        self.assertFalse(trial)
        self.assertEqual(again["app"], "app1")
        self.assertFalse("trial" in again or "prev" in again)
        self.assertTrue(again["result"].startswith("rolled back from 0.3.0 to 0.2.0"))

    def test_rollback_to_the_deployed_app_and_firmware(self):
        rec = {"app": "app1", "prev": "", "trial": {"kind": "bundle", "version": "2", "from": "1", "booted": True}}
        new, _ = appslot.decide(rec)
        self.assertFalse("app" in new)  # the app in /lib again
        rec = {"trial": {"kind": "firmware", "version": "2", "from": "1", "booted": True, "part": "ota_1",
                         "was": "ota_0", "app": "app4"}}
        new, _ = appslot.decide(rec)
        self.assertEqual((new["app"], new["fw_rollback"]), ("app4", ["ota_1", "ota_0"]))
        self.assertEqual(appslot.decide({"crashes": 1}), (None, False))

    def test_the_boots_choice_forgets_the_slot_module(self):
        # main.py's ota.start: the choice settles the trial, then appslot's
        # code leaves the heap (safety/ loads it again for each write).
        import sys

        from esp32motor import ota as face
        from helpers import tempdir

        d = tempdir()
        appslot.save(d, {"crashes": 0, "trial": {"kind": "firmware", "version": "2", "from": "1", "booted": False}})
        try:
            self.assertTrue(face.choose(d))
            self.assertFalse("esp32motor.ota.appslot" in sys.modules)
            self.assertFalse("appslot" in face.__dict__)
        finally:  # the other tests hold this module: it stays the one loaded
            sys.modules["esp32motor.ota.appslot"] = appslot
            face.appslot = appslot
        self.assertTrue(appslot.load(d)["trial"]["booted"])  # the record says it booted once
        logs = []
        self.assertFalse(face.choose(d, logs.append))  # the next boot: it never passed, rolled back
        self.assertFalse("trial" in appslot.load(d))
        # said through the log it is given (the simulator's goes to its console)
        self.assertEqual(logs, ["ota: rolled back from 2 to 1: it did not reach serving on probation"])
        sys.modules["esp32motor.ota.appslot"] = appslot
        face.appslot = appslot


class EntryTest(AsyncTestCase):
    # main.py is the board's and stays: a firmware image replaces the package
    # (frozen) but never the file, and an app bundle replaces neither. So
    # each package must start the board from the main.py of another release.
    def run_main(self, text, folder, app_start):
        import sys

        import esp32motor
        from esp32motor import ota as face

        had = sys.modules.get("esp32motor.main")
        fake = App0()
        fake.start = app_start
        sys.modules["esp32motor.main"] = fake
        esp32motor.main = fake
        try:
            exec(text.replace("start()", "start(%r)" % folder), {})
        finally:
            if had is None:
                sys.modules.pop("esp32motor.main", None)
                del esp32motor.main
            else:
                sys.modules["esp32motor.main"] = esp32motor.main = had
            sys.modules["esp32motor.ota.appslot"] = appslot  # the other tests hold this one
            face.appslot = appslot

    def test_the_main_py_of_the_release_before_starts_this_package(self):
        # Its main.py: `from esp32motor.ota import appslot; appslot.start()`.
        from helpers import tempdir

        d = tempdir()
        appslot.save(d, {"crashes": 0, "trial": {"kind": "firmware", "version": "2", "from": "1", "booted": False}})
        ran = []
        self.run_main("from esp32motor.ota import appslot\nappslot.start()\n", d, lambda: ran.append(1))
        self.assertEqual(ran, [1])
        self.assertTrue(appslot.load(d)["trial"]["booted"])  # on probation, as from this main.py

    def test_this_main_py_starts_a_package_of_the_release_before(self):
        # A firmware image rolled back to one from before ota.start: its
        # face has no start, its appslot.start chose the slot and started
        # the app (what ota.start does now).
        from esp32motor import ota as face
        from helpers import tempdir

        with open(ROOT + "/main.py") as f:
            text = f.read()
        start, stub = face.start, appslot.start
        del face.start
        appslot.start = start
        ran = []
        try:
            self.run_main(text, tempdir(), lambda: ran.append(1))
        finally:
            face.start, appslot.start = start, stub
        self.assertEqual(ran, [1])


class App0:
    pass


class BundleTest(Base):
    async def test_good_bundle_is_staged_verified_and_switched(self):
        data = bundle()
        status, body = await self.post("/ota/bundle", data)
        self.assertEqual(status, 200, body)
        self.assertEqual((body["ok"], body["version"], body["files"], body["rebooting"]), (True, "0.2.0", 4, True))
        self.assertEqual(self.reboots, ["ota bundle"])  # after the answer went out
        rec = self.record()
        self.assertEqual((rec["app"], rec["prev"]), ("app1", ""))
        self.assertEqual(rec["trial"], {"kind": "bundle", "version": "0.2.0", "from": VERSION, "booted": False})
        slot = appslot.slot_dir(self.folder, "app1")
        for path, content in app_files():
            with open(slot + "/" + path, "rb") as f:
                self.assertEqual(f.read(), content)
        self.assertFalse("new" in os.listdir(self.folder + "/ota"))  # staging renamed away
        status, s = await self.get("/ota")
        self.assertEqual((status, s["version"], s["app"], s["rollback"]), (200, VERSION, "app1", "bundle"))
        # A second update keeps this one as the previous app.
        self.app.boot.rec = rec
        status, body = await self.post("/ota/bundle", bundle(version="0.3.0"))
        self.assertEqual(status, 200, body)
        rec = self.record()
        self.assertEqual((rec["app"], rec["prev"]), ("app2", "app1"))

    async def test_every_refusal_changes_nothing(self):
        good = app_files()
        s = "0" * 64
        short = bundle()[:-10]
        cases = [
            (bundle(key="wrong-key"), None, 403, "Bad signature"),
            (short, len(short) + 10, 400, "Upload truncated in esp32motor/http/ui.html"),  # the client stopped
            (short, None, 400, "Upload truncated in esp32motor/http/ui.html (4 of 14 bytes)"),  # said so at once
            (bundle(motor_mode="two_motor"), None, 409, "Built for two_motor, this board runs four_motor"),
            (bundle(listed=[("file", len(b), sha(b), p) for p, b in good] + [("file", 5, s, "esp32motor/x.py")]),
             None, 400, "esp32motor/x.py is listed in the manifest but missing"),
            (bundle(files=good[:3], listed=[("file", len(b), sha(b), p) for p, b in good]), None, 400,
             "missing from the upload"),
            (bundle(version="0.0.1"), None, 409, "older than the running"),
            (bundle(mpy="5" if MPY != "5" else "4"), None, 409, "compiled for .mpy"),
            (bundle(kind="firmware"), None, 400, "This is a firmware, not a bundle"),
            (bundle(files=good[1:]), None, 400, "no esp32motor/__init__ module"),
            (bundle(files=[(p, b"x" + b[1:]) if p.endswith("app.py") else (p, b) for p, b in good],
                    listed=[("file", len(b), sha(b), p) for p, b in good]), None, 400, "does not match its SHA-256"),
            (b"GET / HTTP/1.1\r\n" * 3, None, 400, "Not an update"),
        ]
        before = tree(self.folder)
        for data, length, status, error in cases:
            code, body = await self.post("/ota/bundle", data, length=length)
            self.assertEqual(code, status, (error, body))
            self.assertTrue(error in body["error"], (error, body))
            self.assertEqual(tree(self.folder), before, error)
            self.assertEqual(self.reboots, [])
        status, s = await self.get("/ota")
        self.assertTrue(s["last_result"].startswith("refused: Not an update"))
        # Forcing is part of what is signed: a query cannot add it, the key can.
        before = tree(self.folder)  # (GET /ota made the simulated partitions)
        code, body = await self.post("/ota/bundle?force=1", bundle(version="0.0.1"))
        self.assertEqual(code, 409, body)
        forged = bundle(version="0.0.1").replace(b"mpy " + MPY.encode() + b"\n", b"mpy " + MPY.encode() + b"\nforce yes\n")
        code, body = await self.post("/ota/bundle", forged)
        self.assertEqual((code, body["error"][:13]), (403, "Bad signature"))
        self.assertEqual(tree(self.folder), before)
        status, body = await self.post("/ota/bundle", bundle(version="0.0.1", force=True))
        self.assertEqual(status, 200, body)

    async def test_no_key_no_updates_and_the_token(self):
        self.app.settings.update({"ota_key": ""})
        before = tree(self.folder)
        status, body = await self.post("/ota/bundle", bundle())
        self.assertEqual((status, body["error"][:16]), (403, "Updates are off:"))
        self.app.settings.update({"ota_key": KEY, "api_token": "t0k"})
        before = tree(self.folder)
        status, body = await self.post("/ota/bundle", bundle())
        self.assertEqual(status, 401)
        status, body = await self.get("/ota")
        self.assertEqual(status, 401)
        self.assertEqual(tree(self.folder), before)
        status, body = await self.post("/ota/bundle", bundle(), headers=b"Authorization: Bearer t0k\r\n")
        self.assertEqual(status, 200, body)

    async def test_only_the_uploads_take_a_body(self):
        for method, path, status in (("GET", "/ota/bundle", 405), ("POST", "/ota", 405),
                                     ("POST", "/ota/rollback", 405), ("PUT", "/ota/firmware", 405)):
            code, _ = await self.send(Stream(method.encode() + b" " + path.encode() + b" HTTP/1.1\r\n\r\n"))
            self.assertEqual(code, status, (method, path))
        big = b"x" * 4000  # other routes keep their 256-byte limit
        code, _ = await self.send(Stream(b"POST /motors HTTP/1.1\r\nContent-Length: 4000\r\n\r\n", big))
        self.assertEqual(code, 413)
        code, _ = await self.send(Stream(b"POST /ota/bundle HTTP/1.1\r\nContent-Length: 99999999\r\n\r\n"))
        self.assertEqual(code, 413)

    async def test_a_wrong_method_on_an_upload_names_post(self):
        # The uploads take POST only: their 405 says so in Allow (RFC 9110:
        # the methods the target supports) and in the message, not GET.
        for method, path, allow in (("GET", "/ota/bundle", "POST"), ("PUT", "/ota/firmware", "POST"),
                                    ("POST", "/ota", "GET")):
            w = _Writer()
            stream = Stream(method.encode() + b" " + path.encode() + b" HTTP/1.1\r\n\r\n")
            await asyncio.create_task(self.api.handle_request(stream, w))
            head, _, body = bytes(w.data).partition(b"\r\n\r\n")
            self.assertIn(b"\r\nAllow: " + allow.encode() + b"\r\n", head + b"\r\n", (method, path))
            self.assertEqual(json.loads(body), {"error": "Method not allowed (%s)" % (
                "this path takes POST only: an update upload" if allow == "POST" else "the API takes GET only")})

    async def test_rollback(self):
        status, body = await self.get("/ota/rollback")
        self.assertEqual(status, 409)
        await self.post("/ota/bundle", bundle())
        self.app.boot.rec = self.record()
        status, body = await self.get("/ota/rollback")
        self.assertEqual((status, body["rollback"], body["to"]), (200, "bundle", "deployed"), body)
        rec = self.record()
        self.assertFalse("app" in rec or "trial" in rec or "prev" in rec)
        self.assertEqual(self.reboots, ["ota bundle", "ota rollback"])

    async def test_memory_stays_bounded(self):
        # A 256 KiB file streams through in pieces: the upload never holds
        # more than a piece and a manifest line.
        piece = bytes(range(256)) * 4
        n = 256
        h = hashlib.sha256()
        for _ in range(n):
            h.update(piece)
        big = ("esp32motor/big.bin", n * len(piece), hexlify(h.digest()))
        files = app_files()
        listed = [("file", len(b), sha(b), p) for p, b in files] + [("file", big[1], big[2], big[0])]
        head = build(KEY.encode(), {"kind": "bundle", "version": "0.2.0", "motor_mode": "four_motor", "mpy": MPY},
                     listed)
        pieces = (piece for _ in range(n))
        status, body = await self.post("/ota/bundle", head, b"".join(b for _, b in files), pieces,
                                       length=len(head) + sum(len(b) for _, b in files) + big[1])
        self.assertEqual(status, 200, body)
        self.assertTrue(0 < self.app.ota_peak <= ota.CHUNK + 256, self.app.ota_peak)
        self.assertEqual(os.stat(appslot.slot_dir(self.folder, "app1") + "/" + big[0])[6], big[1])


class FirmwareTest(Base):
    def flash(self):
        return self.board.app_flash()

    async def test_image_into_the_next_partition_then_probation(self):
        f = self.flash()
        image = make_image("0.2.0", size=3 * 4096 + 100)
        status, body = await self.post("/ota/firmware", firmware(image))
        self.assertEqual(status, 200, body)
        self.assertEqual((body["partition"], body["bytes"]), ("ota_1", len(image)))
        self.assertEqual(f.read("ota_1", 0, len(image)), image)
        self.assertEqual(f.read("ota_1", len(image), 8), b"\xff" * 8)  # the rest of the last block erased
        self.assertEqual(f.otadata(), {"boot": "ota_1", "state": {"ota_1": "new"}})
        self.assertEqual(f.largest_write, 4096)  # one block at a time
        self.assertTrue(self.app.ota_peak <= ota.CHUNK + 256)
        t = self.record()["trial"]
        self.assertEqual((t["kind"], t["part"], t["was"]), ("firmware", "ota_1", "ota_0"))
        # Reset: the bootloader boots it pending verify; healthy marks it valid.
        self.assertEqual(f.boot(), "ota_1")
        rec, trial = appslot.decide(self.record())
        appslot.save(self.folder, rec)
        self.app.boot.rec = rec
        self.app.serving()
        self.assertEqual(f.otadata()["state"]["ota_1"], "valid")
        self.assertFalse("trial" in self.record())
        self.assertEqual(f.boot(), "ota_1")

    async def test_an_unconfirmed_image_rolls_back(self):
        f = self.flash()
        status, body = await self.post("/ota/firmware", firmware(make_image("0.2.0")))
        self.assertEqual(status, 200, body)
        self.assertEqual(f.boot(), "ota_1")  # on probation: pending verify
        self.assertEqual(f.boot(), "ota_0")  # never marked valid: back to the old one
        self.assertEqual(f.otadata()["state"]["ota_1"], "aborted")
        self.assertEqual(image_version(f.read("ota_0", 0, 80)), VERSION)

    def kept(self, f):
        # The running partition, the boot choice and every file; the spare
        # partition is scratch (an upload that fails late wrote into it).
        t = tree(self.folder)
        t.pop("/flash/ota_1.bin", None)
        return t, f.otadata()

    async def test_refusals_leave_the_partitions_alone(self):
        f = self.flash()
        image = make_image("0.2.0")
        before = self.kept(f)
        bad = bytearray(firmware(image))
        bad[-100] ^= 1
        for data, length, status, error in (
            (firmware(image, key="nope"), None, 403, "Bad signature"),
            (bytes(bad), None, 400, "does not match its SHA-256"),
            (firmware(image)[:-5], len(firmware(image)), 400, "Upload truncated"),
            (firmware(image, motor_mode="two_motor"), None, 409, "Built for two_motor"),
            (firmware(image, version="0.0.1"), None, 409, "older than the running"),
            (firmware(b"\x00" * 5000), None, 400, "not a bootable ESP32 app"),
            (firmware(image[:-40] + bytes(40)), None, 400, "not a bootable ESP32 app"),  # its own hash is wrong
            (firmware(b"\xe9" + bytes(0x180000)), None, 413, "partition ota_1 holds"),
            (bundle(), None, 400, "This is a bundle, not a firmware"),
        ):
            code, body = await self.post("/ota/firmware", data, length=length)
            self.assertEqual(code, status, (error, body))
            self.assertTrue(error in body["error"], (error, body))
            self.assertEqual(self.kept(f), before, error)
        self.assertEqual(f.boot(), "ota_0")
        with self.assertRaises(OSError):  # what the failed uploads left there never boots
            f.set_boot("ota_1")

    async def test_rollback_sets_the_old_partition(self):
        f = self.flash()
        await self.post("/ota/firmware", firmware(make_image("0.2.0")))
        f.boot()
        self.app.boot.rec = appslot.decide(self.record())[0]
        self.app.serving()  # 0.2.0 is healthy
        self.app.boot.rec = self.record()
        status, body = await self.get("/ota/rollback")
        self.assertEqual((status, body["rollback"], body["to"]), (200, "firmware", "ota_0"), body)
        self.assertEqual(f.otadata()["boot"], "ota_0")
        self.assertEqual(f.boot(), "ota_0")


class KeyAndConsoleTest(Base):
    async def test_the_key_is_secret_and_not_settable_over_http(self):
        from esp32motor.console.table import execute

        status, body = await self.get("/settings?ota_key=new")
        self.assertEqual(status, 403)
        self.assertTrue("serial console" in body["error"])
        self.assertEqual(self.app.settings.get("ota_key"), KEY)
        status, body = await self.get("/settings")
        self.assertEqual(body["ota_key"], "********")
        self.assertEqual(await execute(self.app, b"set ota_key other"), ["settings: ota_key = ********"])
        self.assertEqual(self.app.settings.get("ota_key"), "other")
        self.assertFalse(any("other" in line for line in self.app.logs))

    async def test_console_status_and_rollback(self):
        from esp32motor.console.table import execute

        lines = await execute(self.app, b"ota status")
        self.assertEqual(lines[:2], ["ota:", "  version: " + VERSION])
        self.assertTrue("  rollback: nothing to roll back to" in lines)
        self.assertEqual(await execute(self.app, b"ota rollback"), [
            "error: Nothing to roll back to: no update was installed over the air"])  # a refusal: no usage
        await self.post("/ota/bundle", bundle())
        self.app.boot.rec = self.record()
        self.assertTrue("  rollback: bundle" in await execute(self.app, b"ota status"))
        self.assertEqual(await execute(self.app, b"ota rollback"), ["ota: rolled back (bundle) to deployed, rebooting"])
        self.assertEqual(self.reboots, ["ota bundle", "ota rollback"])
        self.assertEqual(await execute(self.app, b"ota"), ["error: say status or rollback (usage: ota status|rollback)"])


class ProgressTest(Base):
    async def test_get_ota_shows_progress_during_an_upload(self):
        data = bundle()
        seen = []
        app = self.app

        class Watch(Stream):
            async def read(self, n=-1):
                if self.sent > 600 and not seen:
                    seen.append(ota_status.status(app))
                return await Stream.read(self, n)

        head = b"POST /ota/bundle HTTP/1.1\r\nContent-Length: " + str(len(data)).encode() + b"\r\n\r\n"
        status, body = await self.send(Watch(head, data))
        self.assertEqual(status, 200, body)
        p = seen[0]["progress"]
        self.assertEqual((p["kind"], p["total"]), ("bundle", len(data)))
        self.assertTrue(0 < p["received"] < len(data), p)
        status, s = await self.get("/ota")
        self.assertFalse("progress" in s)  # none once it is done
