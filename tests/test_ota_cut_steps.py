# A power cut at every flash operation of a bundle install, in turn: the
# k-th write, rename, mkdir or remove of ota/receive.py and ota/appslot.py stops the
# "power" (that operation half done for a write, every later one failing, so
# no clean-up runs), and what is left must boot the old app or the whole new
# one. The deterministic twin of test_ota_power_cut.py's random SIGKILLs.
import asyncio
import hashlib
import os

import pytest

from esp32motor.ota import appslot, receive as ota
from test_ota import Base, Stream, bundle


class Cut(BaseException):
    pass


class Flash:
    # Counts the operations; the k-th and all after it fail.
    def __init__(self, k):
        self.k = k
        self.n = 0

    def tick(self):
        self.n += 1
        if self.k and self.n >= self.k:
            raise Cut()


def _wrap_os(flash):
    class Os:
        def __getattr__(self, name):
            f = getattr(os, name)
            if name not in ("rename", "remove", "mkdir", "rmdir"):
                return f

            def op(*a):
                flash.tick()
                return f(*a)

            return op

    return Os()


def _wrap_open(flash):
    class File:
        def __init__(self, f):
            self.f = f

        def write(self, b):
            try:
                flash.tick()
            except Cut:
                self.f.write(b[:len(b) // 2])  # half of it reached the flash
                self.f.flush()
                raise
            return self.f.write(b)

        def __getattr__(self, name):
            return getattr(self.f, name)

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.f.close()

        def __iter__(self):
            return iter(self.f)

    def op(path, mode="r", *a):
        if "w" in mode:
            flash.tick()
        return File(open(path, mode, *a))

    return op


def whole(folder, slot):
    d = appslot.slot_dir(folder, slot)
    with open(d + "/MANIFEST") as f:
        for line in f:
            w = line.split()
            if w[0] == "file":
                with open(d + "/" + w[3], "rb") as g:
                    assert hashlib.sha256(g.read()).hexdigest() == w[2], w[3]


def install(k, monkeypatch, prior):
    # -> (operations counted, the record left): one install cut at step k.
    t = Base("setUp")
    t.setUp()
    if prior:
        appslot.save(t.folder, {"crashes": 0, "running": True})  # a board that has booted before
    flash = Flash(k)
    for mod in (ota, appslot):
        monkeypatch.setattr(mod, "os", _wrap_os(flash), raising=False)
        monkeypatch.setattr(mod, "open", _wrap_open(flash), raising=False)
    data = bundle()
    head = b"POST /ota/bundle HTTP/1.1\r\nContent-Length: " + str(len(data)).encode() + b"\r\n\r\n"
    try:
        asyncio.run(t.send(Stream(head, data)))
    except Cut:
        pass
    monkeypatch.undo()
    return flash.n, t.folder


@pytest.mark.parametrize("prior", [True, False], ids=["booted-before", "fresh"])
def test_a_cut_at_every_flash_operation_leaves_old_or_whole_new(monkeypatch, prior):
    n, _ = install(0, monkeypatch, prior)  # uncut: how many operations an install takes
    assert n > 10
    outcomes = set()
    for k in range(1, n + 2):  # n + 1: the power stays on to the end
        _, folder = install(k, monkeypatch, prior)
        rec = appslot.load(folder)  # what the next boot reads (a torn record would read as {})
        new, trial = appslot.decide(rec)
        slot = (new or rec).get("app")
        if slot:
            whole(folder, slot)  # the new app, every file as signed
            assert trial, k
            outcomes.add("new")
        else:
            outcomes.add("old")
        assert os.path.exists(os.path.join(folder, "settings.json"))
    assert outcomes == {"old", "new"}
