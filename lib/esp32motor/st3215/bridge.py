# Python twin of the C module's stbus.Bridge (firmware/cmodules/stbus/stbus_bridge.c):
# bytes from the host go to the bus as they arrive and the bus's bytes go back, with
# no parsing. Two asyncio tasks instead of two C tasks, so the VM is in the loop: a
# byte waits for the next poll of the loop (about a millisecond) each way.
#   Bridge(bus_stream, host, sleep_ms, echo=False)
#     bus_stream  UART-like: write(buf), any(), readinto(buf) or read(n)
#     host        async read() -> bytes (b"" closed, None a held break), async write(b)
#   end() -> None while running, else why it ended ("stopped", "host closed", "break",
#   "host error", "bus error"); stop(); counts() -> (bytes to the bus, bytes back)
import asyncio

from ..compat import const

_CHUNK = const(256)


class Bridge:
    def __init__(self, bus_stream, host, sleep_ms, echo=False):
        self._bus = bus_stream
        self._host = host
        self._sleep = sleep_ms
        self._echo = bool(echo)
        self._pending = 0  # echo bytes still to come back from a one-wire bus
        self._end = None
        self.to_bus = self.to_host = 0
        self._mv = memoryview(bytearray(_CHUNK))
        self._readinto = getattr(bus_stream, "readinto", None)
        k = bus_stream.any()
        while k:  # a late reply to the firmware's last request is not the host's
            self._take(min(k, _CHUNK))
            k = bus_stream.any()
        self._tasks = [asyncio.create_task(self._up()), asyncio.create_task(self._down())]

    def end(self):
        return self._end

    def counts(self):
        return (self.to_bus, self.to_host)

    def stop(self):
        self._finish("stopped")

    def _finish(self, why):
        if self._end is not None:
            return
        self._end = why
        me = asyncio.current_task()
        for t in self._tasks:
            if t is not me:
                t.cancel()

    async def _up(self):
        # host -> bus
        while self._end is None:
            try:
                data = await self._host.read()
            except OSError:  # a reset connection
                data = b""
            if data is None:
                self._finish("break")
            elif not data:
                self._finish("host closed")
            else:
                if self._echo:
                    self._pending += len(data)
                try:
                    self._bus.write(data)
                except OSError:
                    self._finish("bus error")
                self.to_bus += len(data)

    def _take(self, k):
        # k bytes the bus has into the buffer; -> how many came
        if self._readinto is not None:
            return self._readinto(self._mv[:k]) or 0
        data = self._bus.read(k) or b""
        self._mv[:len(data)] = data
        return len(data)

    async def _down(self):
        # bus -> host: polled, as the bus twin polls
        s = self._bus
        mv = self._mv
        while self._end is None:
            try:
                k = s.any()
                if k:
                    n = self._take(min(k, _CHUNK))
            except OSError:
                self._finish("bus error")
                return
            if not k:
                await self._sleep(1)
                continue
            off = min(self._pending, n)
            self._pending -= off
            if n > off:
                try:
                    await self._host.write(bytes(mv[off:n]))
                except OSError:
                    self._finish("host closed")
                    return
                self.to_host += n - off
