# The REST API's route table (esp32motor/http ROUTES): every entry names a
# handler that exists and takes the pattern's arguments, every pattern
# reaches its handler (never 404 or 500), and a URL no entry names is a 404
# that changes nothing, never a 500.
import sys

from esp32motor import http
from test_http_api import Base

NOT_FOUND = {"error": "Not found (GET / lists the endpoints)"}


def entries():
    # -> [(segment count, pattern, handler)] in the table's order.
    out = []
    for n, text in enumerate(http.ROUTES):
        words = text.split()
        for i in range(0, len(words), 2):
            out.append((n + 1, words[i], words[i + 1]))
    return out


def handler(name):
    # "part.function" -> the function; the routes every front end uses are
    # answered in the face's run (test_every_pattern_reaches_its_handler).
    i = name.find(".")
    return getattr(http.part(name[:i]), name[i + 1:])


def example(pattern):
    # The pattern with each <name> filled: a path it fits.
    return "/".join("1" if s[:1] == "<" else s for s in pattern.split("/"))


class RouteTableTest(Base):
    def test_every_entry_names_a_handler_that_takes_its_arguments(self):
        seen = set()
        for n, pattern, name in entries():
            self.assertEqual(pattern.count("/"), n, pattern)  # in the text of its segment count
            self.assertFalse(pattern in seen, pattern)
            seen.add(pattern)
            if "." not in name:
                continue
            f = handler(name)
            self.assertTrue(callable(f), name)
            if sys.implementation.name != "cpython":
                continue  # no inspect.signature in MicroPython
            import inspect

            params = inspect.signature(f).parameters
            args = [s[1:-1] for s in pattern.split("/") if s[:1] == "<"]
            self.assertEqual(list(params)[0], "req", name)
            for a in args:
                self.assertTrue(a in params, "%s: %s takes no %s" % (pattern, name, a))
            for p, v in params.items():  # what the pattern does not give has a default
                if p != "req" and p not in args:
                    self.assertTrue(v.default is not inspect.Parameter.empty, "%s: %s needs %s" % (pattern, name, p))

    def test_every_pattern_finds_its_own_handler(self):
        for _, pattern, name in entries():
            args = {}
            for s in pattern.split("/"):
                if s[:1] == "<":
                    args[s[1:-1]] = "1"
            self.assertEqual(http.route(example(pattern)), (name, args), pattern)

    async def test_every_pattern_reaches_its_handler(self):
        # No route answers 404 or 500 for a path it names (POST routes: 405
        # for a GET; /ws: 400 without the upgrade; the reboots are recorded).
        for _, pattern, name in entries():
            path = example(pattern)
            r = await self.client.get(path)
            self.assertTrue(r.status_code not in (404, 500), "%s -> %d %s" % (path, r.status_code, r.text))

    async def test_the_endpoint_list_names_every_get_route(self):
        # GET / "lists available endpoints" (the API reference): every GET
        # route of the table is there, so a client can find each one.
        # A <name> is listed as one too, but for the motor id: the reference
        # lists /motor/a/<power>, /motor/b/<power>, ...
        listed = [e.split("?")[0].split("/") for e in (await self.json("/"))["endpoints"]]

        def fits(w, l):
            return w == l or w[:1] == "<" and (l[:1] == "<" or w == "<mid>")

        for _, pattern, name in entries():
            if pattern == "/" or name in ("ota.bundle", "ota.firmware"):  # itself; POST: the update tool's
                continue
            want = pattern.split("/")
            found = [e for e in listed if len(e) == len(want) and all(fits(w, l) for w, l in zip(want, e))]
            self.assertTrue(found, "GET / does not list " + pattern)

    async def test_unnamed_urls_are_404_and_change_nothing(self):
        before = self.outputs()
        # What a name built from the segments would have reached
        # (/st/<sid>/scan -> st_scan), patterns less a segment or with one
        # more, literals that are none of the table's.
        named = ["/st/1/scan", "/st/1/all", "/st/1/telemetry", "/st/1/pos", "/st/1/torque", "/st/1/setid",
                 "/st/1/ping/2", "/st/scan/1", "/st/all/1", "/st/1/pos/2/3", "/st/1/2",
                 "/motor", "/motors/a", "/servo/1/2", "/health/1", "/ota/1", "/ota/bundle/1", "/radio",
                 "/radio/wifi", "/radio/ble/1", "/ws/1", "/index", "/st_scan", "/st/", "//", "/ui/"]
        for path in named:
            self.assertEqual(http.route(path), None, path)
        near = []
        for _, pattern, _name in entries():
            segs = pattern.split("/")
            near.append(example(pattern) + "/x")
            for i, s in enumerate(segs):
                if s and s[:1] != "<":
                    near.append(example("/".join(segs[:i] + [s + "x"] + segs[i + 1:])))
        for path in named + [p for p in near if http.route(p) is None]:
            r = await self.client.get(path)
            self.assertEqual((r.status_code, r.json), (404, NOT_FOUND), path)
        self.assertEqual(self.outputs(), before)
        self.assertEqual(self.reboots, [])
