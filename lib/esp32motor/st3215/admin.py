# The driver's setup operations (calibration, mode and id changes, raw register
# reads), loaded by the first of them through the Driver's forwarding stubs.
from ..compat import const
from ..errors import CommandError

_ID = const(5)
_MODE = const(33)
_TORQUE = const(40)
_CALIBRATE = const(128)       # written to TORQUE: the present position becomes 2048
_LOCK = const(55)             # 0 unlocks the EEPROM (addresses below 40)
_STATUS = const(6)            # a status packet without params
_NO_REPLY = const(504)


async def _eeprom_u8(drv, sid, addr, value, new_id=None):
    # Unlock, write, lock again (at the new id after an id change).
    w = drv.request
    tx = drv.tx
    build = drv.codec.build_write_u8
    await w(sid, build(tx, sid, _LOCK, 0))
    await w(sid, build(tx, sid, addr, value), 0, None if new_id is None else (sid, new_id))
    at = sid if new_id is None else new_id
    await w(at, build(tx, at, _LOCK, 1))


async def read(drv, sid, addr, count):
    if count < 1 or count > len(drv.rx) - _STATUS:
        raise CommandError("ST3215 read of 1-%d bytes only" % (len(drv.rx) - _STATUS))
    async with drv.lock:
        o = await drv.request(sid, drv.codec.build_read(drv.tx, sid, addr, count), count)
        return drv.status[2], bytes(drv.rx[o:o + count])


def calibrate(drv, sid):
    return drv.ack(drv.codec.build_write_u8, sid, _TORQUE, _CALIBRATE)


async def set_mode(drv, sid, mode):
    async with drv.lock:
        drv.modes.pop(sid, None)
        await _eeprom_u8(drv, sid, _MODE, mode)
        drv.modes[sid] = mode


async def set_id(drv, old, new):
    async with drv.lock:
        ping = drv.codec.build_ping
        if await drv.request(new, ping(drv.tx, new), quiet=True) > 0:
            raise CommandError("ST3215 id %d is already in use" % new, 409)
        await drv.request(old, ping(drv.tx, old))
        await _eeprom_u8(drv, old, _ID, new, new)
        if old in drv.modes:
            drv.modes[new] = drv.modes.pop(old)
        try:
            await drv.request(new, ping(drv.tx, new))
        except CommandError:
            raise CommandError("ST3215 id %d: no reply at the new id %d" % (old, new), _NO_REPLY)
