# The board interface is code (esp32motor/hw/interface.py on top of the face's
# Board): the ESP32's Board
# (hw/device.py, imported here with fakes of machine and the C module) and the
# simulated one provide every member of it with the same signatures, the
# ESP32's nothing more, and the application uses no board member it does not
# list. Introspection on the host; the fakes stand in for the port's modules.
import ast
import importlib
import inspect
import os
import sys
import types

import pytest

from esp32motor import hw
from esp32motor.hw.interface import Interface
from simulator.board import SimBoard

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
LIB = os.path.join(ROOT, "lib", "esp32motor")


def interface():
    # {name: the interface's member} (methods and plain attributes alike)
    return {n: getattr(Interface, n) for n in dir(Interface) if not n.startswith("_")}


@pytest.fixture
def device(monkeypatch):
    # hw/device.py as the firmware loads it: machine is the port's module
    # (only the names device.py touches at import), no C module.
    monkeypatch.setitem(sys.modules, "machine", types.SimpleNamespace())
    monkeypatch.setitem(sys.modules, "stbus", None)  # import stbus -> ImportError
    monkeypatch.delitem(sys.modules, "esp32motor.hw.device", raising=False)
    mod = importlib.import_module("esp32motor.hw.device")
    yield mod
    sys.modules.pop("esp32motor.hw.device", None)


def members(board):
    # The public members a board object has: its class's (inherited ones
    # included) and what its __init__ set.
    return {n for n in dir(board) if not n.startswith("_")}


def test_both_boards_provide_every_member_with_its_signature(device, tmp_path):
    dev, sim = device.Board(str(tmp_path / "d")), SimBoard(str(tmp_path / "s"))
    for name, want in interface().items():
        for board in (dev, sim):
            assert hasattr(board, name), (type(board).__name__, name)
            got = getattr(type(board), name, None)
            if callable(want):
                assert callable(got), (type(board).__name__, name)
                assert inspect.signature(got) == inspect.signature(want), (type(board).__name__, name)
                assert inspect.iscoroutinefunction(got) == inspect.iscoroutinefunction(want), name


def test_each_board_implements_every_method_and_inherits_only_attributes(device):
    # Every method of the interface is each board's own (no board loads
    # hw/interface.py); what a board inherits from the face's Board is plain
    # attributes only.
    methods = [n for n, v in interface().items() if callable(v)]
    assert "motor_bank" in methods and "sleep_ms" in methods and "st_codec" in methods
    for cls in (device.Board, SimBoard):
        assert Interface not in cls.__mro__, cls.__name__
        for name in methods:
            assert getattr(cls, name) is not getattr(Interface, name), (cls.__name__, name)
    assert not [n for n, v in vars(hw.Board).items() if callable(v)]


def test_the_device_board_is_the_interface_and_nothing_more(device, tmp_path):
    dev = device.Board(str(tmp_path))
    assert members(dev) == set(interface()), members(dev) ^ set(interface())


def _app_board_members():
    # Every board member the application reads or calls: `board.x`,
    # `<anything>.board.x` and getattr/hasattr(board, "x") in lib/ (hw/ aside).
    found = {}
    for folder, dirs, names in os.walk(LIB):
        dirs[:] = [d for d in dirs if d not in ("hw", "__pycache__")]
        for n in names:
            if not n.endswith(".py"):
                continue
            path = os.path.join(folder, n)
            with open(path) as f:
                tree = ast.parse(f.read())

            def is_board(v):
                return (isinstance(v, ast.Name) and v.id == "board") or (isinstance(v, ast.Attribute) and v.attr == "board")

            for node in ast.walk(tree):
                if isinstance(node, ast.Attribute) and is_board(node.value):
                    found.setdefault(node.attr, os.path.relpath(path, LIB))
                elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                      and node.func.id in ("getattr", "hasattr", "setattr") and len(node.args) >= 2
                      and is_board(node.args[0]) and isinstance(node.args[1], ast.Constant)):
                    found.setdefault(node.args[1].value, os.path.relpath(path, LIB))
    return found


def test_the_application_uses_only_what_the_interface_lists():
    used = _app_board_members()
    assert {"sleep_ms", "http_host", "http_port", "motor_mode", "factory_settings", "leave_hint"} <= set(used)
    missing = {n: where for n, where in used.items() if n not in interface()}
    assert not missing, missing


def test_the_hardware_layer_imports_no_front_end():
    # hw/ imports nothing above it: the BLE binding is handed to the board.
    for n in os.listdir(os.path.join(LIB, "hw")):
        if n.endswith(".py"):
            with open(os.path.join(LIB, "hw", n)) as f:
                tree = ast.parse(f.read())
            for node in ast.walk(tree):
                if isinstance(node, ast.ImportFrom) and node.level > 1:  # level 1: hw itself
                    # the portability shims and the bus transport's Python twin only
                    assert (node.module or "").split(".")[0] in ("compat", "st3215"), (n, node.module)
                elif isinstance(node, (ast.Import, ast.ImportFrom)) and not getattr(node, "level", 0):
                    for a in node.names if isinstance(node, ast.Import) else [node]:
                        name = a.name if isinstance(node, ast.Import) else node.module
                        assert not name.startswith("esp32motor"), (n, name)
