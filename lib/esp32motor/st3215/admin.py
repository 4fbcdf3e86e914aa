# The driver's setup operations (calibration, mode and id changes, raw register
# reads), loaded on first use: Driver.__getattr__ takes the methods from Ops.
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
    w = drv._request
    tx = drv._tx
    build = drv.codec.build_write_u8
    await w(sid, build(tx, sid, _LOCK, 0))
    await w(sid, build(tx, sid, addr, value), 0, None if new_id is None else (sid, new_id))
    at = sid if new_id is None else new_id
    await w(at, build(tx, at, _LOCK, 1))


class Ops:
    # Methods of Driver, copied onto it by Driver.__getattr__ on first use.
    async def read(self, sid, addr, count):
        if count < 1 or count > len(self._rx) - _STATUS:
            raise CommandError("ST3215 read of 1-%d bytes only" % (len(self._rx) - _STATUS))
        async with self.lock:
            o = await self._request(sid, self.codec.build_read(self._tx, sid, addr, count), count)
            return self._st[2], bytes(self._rx[o:o + count])

    def calibrate(self, sid):
        return self._ack(self.codec.build_write_u8, sid, _TORQUE, _CALIBRATE)

    async def set_mode(self, sid, mode):
        async with self.lock:
            self.modes.pop(sid, None)
            await _eeprom_u8(self, sid, _MODE, mode)
            self.modes[sid] = mode

    async def set_id(self, old, new):
        async with self.lock:
            ping = self.codec.build_ping
            if await self._request(new, ping(self._tx, new), quiet=True) > 0:
                raise CommandError("ST3215 id %d is already in use" % new, 409)
            await self._request(old, ping(self._tx, old))
            await _eeprom_u8(self, old, _ID, new, new)
            if old in self.modes:
                self.modes[new] = self.modes.pop(old)
            try:
                await self._request(new, ping(self._tx, new))
            except CommandError:
                raise CommandError("ST3215 id %d: no reply at the new id %d" % (old, new), _NO_REPLY)
