# The ST3215 bus-servo verbs (ping, move, torque, state, mode, wheel,
# calibrate): loaded by the first of them, through the Commands stubs. The
# scan and the telemetry the app runs stay in the face; a new id and
# telemetry's settings are setup.py's.
from ..errors import CommandError
from . import number, st_id

ST_SPEED_DEFAULT = 1000  # steps/s when a move gives none
ST_ACC_DEFAULT = 50      # x100 steps/s^2, as the seed's app examples


def st_ids(self):
    return list(self.state.st_ids)


def st_list(self):
    return self.st_scan()


async def st_ping(self, sid):
    sid = st_id(sid)
    err = await self.st_driver().ping(sid)
    _error(self, sid, err)
    return {"id": sid, "ok": True, "error": err}


async def st_move(self, sid, pos, speed=None, acc=None):
    sid = st_id(sid)
    pos = number(pos, "u16", 0, 4095, "Position")
    speed, acc = _speed_acc(speed, acc)
    _not_wheel(self, [sid])
    _error(self, sid, await self.st_driver().move(sid, pos, speed, acc))
    return {"id": sid, "position": pos, "speed": speed, "acc": acc}


async def st_move_all(self, targets, speed=None, acc=None):
    # targets {id: position}: every id discovered, one SYNC_WRITE.
    speed, acc = _speed_acc(speed, acc)
    moves = []
    seen = []
    for sid, pos in targets.items():
        sid = st_id(sid)
        if sid in seen:
            raise CommandError("ST3215 id %d given twice" % sid)
        seen.append(sid)
        moves.append((sid, number(pos, "u16", 0, 4095, "Position"), speed, acc))
    if not moves:
        raise CommandError("Give at least one <id>=<position>")
    for sid in seen:
        if sid not in self.state.st_ids:
            raise CommandError("ST3215 id %d is not discovered (scan first)" % sid, 409)
    moves.sort()
    _not_wheel(self, seen)
    await self.st_driver().move_many(moves)
    return {"moved": [m[0] for m in moves], "positions": [m[1] for m in moves], "speed": speed, "acc": acc}


async def st_move_discovered(self, pos, speed=None, acc=None):
    pos = number(pos, "u16", 0, 4095, "Position")
    speed, acc = _speed_acc(speed, acc)
    ids = _discovered(self)
    _not_wheel(self, ids)
    await self.st_driver().move_many([(sid, pos, speed, acc) for sid in ids])
    return {"moved": ids, "position": pos, "speed": speed, "acc": acc}


async def st_torque(self, sid, on):
    # sid None: every discovered servo at once (one SYNC_WRITE).
    on = _flag(on, "Torque must be 0 or 1")
    if sid is None:
        ids = _discovered(self)
        await self.st_driver().torque_many(ids, on)
        return {"ids": ids, "torque": on}
    sid = st_id(sid)
    _error(self, sid, await self.st_driver().torque(sid, on))
    return {"id": sid, "torque": on}


async def st_state(self, sid):
    sid = st_id(sid)
    try:
        d = await self.st_driver().state(sid)
    except CommandError:
        self.state.st_state = (sid, 0xFF, 0, 0, 0, 0)
        self.state.notify("st_state")
        raise
    self.state.st_state = (sid, 0, d.pop("position_raw"), d.pop("load_raw"), d["voltage"], d["temperature"])
    self.state.notify("st_state")
    _error(self, sid, d["error"])
    d["id"] = sid
    return d


async def st_mode(self, sid, mode):
    sid = st_id(sid)
    if mode in ("servo", "position"):
        mode = 0
    elif mode in ("wheel", "speed"):
        mode = 1
    m = _flag(mode, "Mode must be servo (0) or wheel (1)")
    await self.st_driver().set_mode(sid, 1 if m else 0)
    return {"id": sid, "mode": "wheel" if m else "servo"}


async def st_wheel(self, sid, speed, acc=None):
    # Wheel mode only: turn at a signed speed (0 stops), WritePosEx layout.
    sid = st_id(sid)
    speed = number(speed, "i16", -4095, 4095, "Wheel speed")
    acc = _acc(acc)
    drv = self.st_driver()
    if await drv.mode(sid) != 1:
        raise CommandError("ST3215 id %d is in servo mode: set wheel mode first" % sid, 409)
    _error(self, sid, await drv.move(sid, 0, speed, acc))
    return {"id": sid, "speed": speed, "acc": acc}


async def st_calibrate(self, sid):
    # The present position becomes the middle (2048).
    sid = st_id(sid)
    _error(self, sid, await self.st_driver().calibrate(sid))
    return {"id": sid, "position": 2048}


def _not_wheel(self, ids):
    # A position written in wheel mode would make the servo turn on and on.
    modes = self.st_driver().modes
    for sid in ids:
        if modes.get(sid) == 1:
            raise CommandError("ST3215 id %d is in wheel mode: use st_wheel or set servo mode" % sid, 409)


def _discovered(self):
    self.st_driver()  # a missing or bridged bus is the first thing to say
    if not self.state.st_ids:
        raise CommandError("No ST3215 servos discovered (scan first)", 409)
    return list(self.state.st_ids)


def _error(self, sid, err):
    if err:
        self.log("st: id %d reports error 0x%02X" % (sid, err))


def _acc(acc):
    return ST_ACC_DEFAULT if acc is None else number(acc, "u8", 0, 254, "Acceleration")


def _speed_acc(speed, acc):
    return ST_SPEED_DEFAULT if speed is None else number(speed, "u16", 0, 4095, "Speed"), _acc(acc)


def _flag(value, message):
    if value is True or value is False:
        return value
    try:
        return number(value, "u8", 0, 1, "") == 1
    except CommandError:
        raise CommandError(message)
