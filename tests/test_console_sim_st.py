# The console's `st` commands through the simulator's stdin, on the
# in-process virtual servos, read back over HTTP.
from test_console_sim import get, sim  # noqa: F401  (sim is a fixture)


def test_piped_st_commands(sim):  # noqa: F811
    s = sim()
    for line, want in (
        ("st list", "st: ids 1 2 3"),
        ("st 1 pos 1000 speed 500", "st 1: moving to 1000 (speed 500, acc 50)"),
        ("st all 1=100 9=5", "error: ST3215 id 9 is not discovered (scan first)"),
        ("st 2 ping", "st 2: ok"),
        ("st 9 ping", "error: ST3215 id 9: no reply"),
        ("st torque 0", "st: torque off for ids 1 2 3"),
        ("st 3 setid 5", "st 3: id is now 5; ids 1 2 5"),
    ):
        assert s.ask(line) == [want], line
    assert get(s.port, "/st") == {"ids": [1, 2, 5]}
    status = s.ask("status", 9)
    assert "  st3215: ids 1 2 5, bus Python" in status
    assert s.stop() == 0
