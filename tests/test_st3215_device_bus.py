# hw/device.py's choice of ST3215 transport: the C module's stbus.Bus when the
# firmware has it (called with the signature of stbus_bindings.c), else the
# Python twin on machine.UART. Fakes stand in for machine and stbus only, with
# their real signatures; the servos behind the fake UART are the virtual ones.
import asyncio
import importlib
import sys
import types

import pytest

from esp32motor.board import BoardConfig
from simulator.stbus_model import VirtualBus, VirtualStream


class FakeUART(VirtualStream):
    # machine.UART(id, baudrate=..., tx=..., rx=..., timeout=..., rxbuf=...)
    made = []

    def __init__(self, uart_id, baudrate=115200, *, tx=None, rx=None, timeout=0, rxbuf=256, **kw):
        VirtualStream.__init__(self, VirtualBus((1, 2)))
        FakeUART.made.append((uart_id, baudrate, tx, rx, timeout, rxbuf))


class FakeCBus:
    # stbus.Bus(port, *, baudrate=1000000, tx=18, rx=19, echo=False, timeout_us=3000)
    made = []

    def __init__(self, port=2, *, baudrate=1000000, tx=18, rx=19, echo=False, timeout_us=3000):
        FakeCBus.made.append((port, baudrate, tx, rx, echo, timeout_us))


def load_device(monkeypatch, with_c):
    monkeypatch.setitem(sys.modules, "machine", types.SimpleNamespace(UART=FakeUART))
    if with_c:
        monkeypatch.setitem(sys.modules, "stbus", types.SimpleNamespace(Bus=FakeCBus))
    else:
        monkeypatch.setitem(sys.modules, "stbus", None)  # import stbus -> ImportError
    monkeypatch.delitem(sys.modules, "esp32motor.hw.device", raising=False)
    return importlib.import_module("esp32motor.hw.device")


@pytest.fixture(autouse=True)
def forget_device_module():
    yield
    sys.modules.pop("esp32motor.hw.device", None)


def test_stock_micropython_gets_the_python_twin_on_uart2(monkeypatch):
    dev = load_device(monkeypatch, with_c=False)
    cfg = BoardConfig("two_motor", st_echo=False)
    bus, impl = dev.Board().st_bus(cfg)
    assert impl == "python"
    assert FakeUART.made[-1] == (2, 1000000, 18, 19, 0, 512)

    from esp32motor.st3215.driver import Driver

    drv = Driver(bus, log=lambda *a: None)
    assert asyncio.run(drv.scan(1, 4)) == [1, 2]


def test_firmware_with_the_c_module_uses_it(monkeypatch):
    dev = load_device(monkeypatch, with_c=True)
    cfg = BoardConfig("four_motor", st_echo=True, st_tx=26, st_rx=27, st_uart=1)
    bus, impl = dev.Board().st_bus(cfg)
    assert impl == "c" and isinstance(bus, FakeCBus)
    assert FakeCBus.made[-1] == (1, 1000000, 26, 27, True, 3000)
