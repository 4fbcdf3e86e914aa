# Power loss: the simulator is killed with SIGKILL at random moments during
# 200 settings writes over its console pipe; every restart must load either
# the last confirmed value or the one in flight, never a mix or defaults.
import random
import string
import time

from support.sim_proc import Sim

WRITES = 200


def test_sigkill_during_settings_writes(tmp_path, runtime):
    rng = random.Random(2026)
    acked = "esp32-motor"       # the default: nothing written yet
    in_flight = None
    written = restarts = 0
    got_new = 0  # restarts that found the write in flight completed
    while written < WRITES:
        sim = Sim(tmp_path, runtime=runtime)
        try:
            loaded = sim.say("get hostname")
            assert loaded in ("hostname = " + acked, "hostname = %s" % in_flight), (loaded, acked, in_flight)
            got_new += loaded == "hostname = %s" % in_flight
            acked = loaded.split(" = ", 1)[1]
            if restarts:  # the other settings are intact too
                assert sim.say("get motor_timeout_ms") == "motor_timeout_ms = 1234"
            else:
                assert sim.say("set motor_timeout_ms 1234") == "settings: motor_timeout_ms = 1234"
            for _ in range(rng.randint(3, 15)):
                name = "h" + "".join(rng.choice(string.ascii_lowercase + "0123456789-")
                                     for _ in range(rng.randint(0, 30))) + "z"
                answer = sim.say("set hostname " + name)
                assert answer == "settings: hostname = %s (takes effect after reboot)" % name, answer
                acked = name
                written += 1
            # The last write of this round: SIGKILL lands before, during or after it.
            in_flight = "k%dz" % written
            sim.p.stdin.write(("set hostname %s\n" % in_flight).encode())
            sim.p.stdin.flush()
            written += 1
            time.sleep(rng.random() * 0.05)  # before, while or after the console handles it
        finally:
            sim.kill()
        restarts += 1
    sim = Sim(tmp_path, runtime=runtime)
    try:
        last = sim.say("get hostname")
        assert last in ("hostname = " + acked, "hostname = " + in_flight), last
    finally:
        sim.stop()
    print("power loss: %d writes, %d SIGKILLs; every restart loaded the old (%d) or the new (%d) settings"
          % (written, restarts, restarts - got_new, got_new))
