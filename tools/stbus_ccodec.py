# The C core's codec on the host: stbus_core.c built by gcc (`make c-lib`,
# build/c/libstbus_core.so) behind the codec interface the driver uses, the
# same functions and results as the Python codec (esp32motor.st3215.protocol)
# and the firmware's stbus.codec (firmware/cmodules/stbus/stbus_codec.c).
# Host tools and tests only (CPython, ctypes): the benchmarks time the driver
# with it, the parity tests hold it against the Python codec.
#   codec = load()          # OSError when the library is not built
#   Driver(bus, codec=codec)
import ctypes
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LIB = os.path.join(ROOT, "build", "c", "libstbus_core.so")

_E_ARG = -1
_E_NONE = -3
_BROADCAST = 0xFE
_MAX_ID = 0xFD
_MAX_PARAMS = 253
_WRITE = 0x03
_ACC = 41
_MOVE_LEN = 7


class _Status(ctypes.Structure):
    _fields_ = [("start", ctypes.c_size_t), ("params", ctypes.POINTER(ctypes.c_uint8)),
                ("id", ctypes.c_uint8), ("error", ctypes.c_uint8), ("n_params", ctypes.c_uint8)]


def _ids(ids):
    # bytes of the ids; one out of 0..255 becomes 0xFF, which the core refuses
    # (E_ARG) after its space check, as the Python codec does
    try:
        return bytes(ids)
    except (ValueError, TypeError):
        return bytes(i if 0 <= i <= 255 else 0xFF for i in ids)


class CCodec:
    def __init__(self, path=LIB):
        self.lib = lib = ctypes.CDLL(path)
        u8, sz, vp, i32, ci = ctypes.c_uint8, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_int32, ctypes.c_int
        for name, args in {
            "stbus_build": [vp, sz, u8, u8, vp, sz],
            "stbus_build_ping": [vp, sz, u8],
            "stbus_build_read": [vp, sz, u8, u8, u8],
            "stbus_build_write": [vp, sz, u8, u8, vp, sz],
            "stbus_build_sync_write": [vp, sz, u8, u8, vp, sz, vp],
            "stbus_build_sync_read": [vp, sz, u8, u8, vp, sz],
            "stbus_move_payload": [vp, i32, i32, u8],
            "stbus_parse_status": [vp, sz, ci, ci, ctypes.POINTER(_Status)],
            "stbus_parse_sync_offsets": [vp, sz, vp, sz, u8, vp],
        }.items():
            getattr(lib, name).argtypes = args
            getattr(lib, name).restype = None if name == "stbus_move_payload" else ci
        self._views = {}
        self._st = _Status()
        self._offs = (ctypes.c_int * _MAX_PARAMS)()
        self._row = (ctypes.c_uint8 * (1 + _MOVE_LEN))()
        self._rows = (ctypes.c_uint8 * (_MAX_PARAMS * _MOVE_LEN))()

    def _view(self, buf):
        # (address, length) of a buffer; the driver's buffers are looked up once
        # (the cache holds them, so their id stays theirs).
        v = self._views.get(id(buf))
        if v is None:
            try:
                arr = (ctypes.c_uint8 * len(buf)).from_buffer(buf)
            except TypeError:  # read-only (bytes): a copy serves for parsing
                arr = (ctypes.c_uint8 * max(len(buf), 1)).from_buffer_copy(bytes(buf) or b"\0")
                return ctypes.addressof(arr), len(buf), arr
            if len(self._views) > 16:  # a test's fresh buffers: keep only the recent
                self._views.clear()
            v = self._views[id(buf)] = (ctypes.addressof(arr), len(buf), arr, buf)
        return v

    @staticmethod
    def _sid(sid, top=_BROADCAST):
        return 0 <= sid <= top

    # --- builders: the packet length, or E_ARG / E_SPACE ----------------------
    def build_ping(self, buf, sid):
        a, n = self._view(buf)[:2]
        return self.lib.stbus_build_ping(a, n, sid) if self._sid(sid) else _E_ARG

    def build_read(self, buf, sid, addr, count):
        a, n = self._view(buf)[:2]
        return self.lib.stbus_build_read(a, n, sid, addr & 0xFF, count & 0xFF) if self._sid(sid) else _E_ARG

    def build_write_u8(self, buf, sid, addr, value):
        if not self._sid(sid):
            return _E_ARG
        a, n = self._view(buf)[:2]
        v = ctypes.c_uint8(value & 0xFF)
        return self.lib.stbus_build_write(a, n, sid, addr & 0xFF, ctypes.addressof(v), 1)

    def build_move(self, buf, sid, pos, speed, acc, inst=_WRITE):
        if not self._sid(sid):
            return _E_ARG
        a, n = self._view(buf)[:2]
        row = self._row
        row[0] = _ACC
        self.lib.stbus_move_payload(ctypes.addressof(row) + 1, _clamp(pos), _clamp(speed), acc & 0xFF)
        return self.lib.stbus_build(a, n, sid, inst & 0xFF, ctypes.addressof(row), len(row))

    def build_sync_move(self, buf, moves):
        k = len(moves)
        if k == 0 or k > (_MAX_PARAMS - 2) // (_MOVE_LEN + 1):
            return _E_ARG
        ids = bytearray(k)
        rows = ctypes.addressof(self._rows)
        for i, (sid, pos, speed, acc) in enumerate(moves):
            ids[i] = sid if self._sid(sid, _MAX_ID) else 0xFF  # refused after the space check
            self.lib.stbus_move_payload(rows + i * _MOVE_LEN, _clamp(pos), _clamp(speed), acc & 0xFF)
        a, n = self._view(buf)[:2]
        return self.lib.stbus_build_sync_write(a, n, _ACC, _MOVE_LEN, bytes(ids), k, rows)

    def build_sync_write(self, buf, addr, dlen, ids, data):
        b = _ids(ids)
        if not 0 <= dlen <= 255 or len(data) != len(b) * dlen:
            return _E_ARG
        a, n = self._view(buf)[:2]
        return self.lib.stbus_build_sync_write(a, n, addr & 0xFF, dlen, b, len(b), bytes(data))

    def build_sync_read(self, buf, addr, dlen, ids):
        b = _ids(ids)
        if len(b) > _MAX_PARAMS:
            return _E_ARG
        a, n = self._view(buf)[:2]
        return self.lib.stbus_build_sync_read(a, n, addr & 0xFF, dlen & 0xFF, b, len(b))

    # --- parsers -------------------------------------------------------------------
    def parse_status(self, buf, n, expect_id=-1, expect_params=-1, st=None, start=0):
        a, cap = self._view(buf)[:2]
        if not 0 <= n <= cap or start < 0:
            raise ValueError("n must be 0..len(buf)")
        if start >= n:
            return _E_NONE
        s = self._st
        r = self.lib.stbus_parse_status(a + start, n - start, expect_id, expect_params, ctypes.byref(s))
        if r < 0:
            return r
        if st is not None:
            at = start + s.start
            st[0] = at
            st[1] = s.id
            st[2] = s.error
            st[3] = at + 5
            st[4] = s.n_params
        return r + start

    def parse_sync_offsets(self, buf, n, ids, dlen, offs):
        a, cap = self._view(buf)[:2]
        b = _ids(ids)
        if not 0 <= n <= cap or len(b) > _MAX_PARAMS or len(offs) < len(b):
            raise ValueError("bad arguments")
        k = len(b)
        r = self.lib.stbus_parse_sync_offsets(a, n, b, k, dlen, self._offs)
        offs[:k] = self._offs[:k]  # one copy: a per-element loop was a tenth of the cycle
        return r


def _clamp(v):
    # the bindings' clamp to int32 (the encoder saturates anyway)
    return max(-0x7FFFFFFF, min(0x7FFFFFFF, v))


def load(path=LIB):
    # The codec, or OSError when the library is not built (make c-lib).
    return CCodec(path)
