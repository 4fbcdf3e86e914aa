# The controller page's safety duties in real Chromium on the simulator: it
# asks once for the API token of a board that has one, and its heartbeats
# ask for a 2 s timeout, so motors stop when the page stops talking.
import os
import time

import pytest

from test_http_browser import CHROMIUM, FLAGS, page, until  # noqa: F401 (fixture)
from support.http_sim import Sim

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="needs Debian's chromium (.ci/run installs it)")


def test_page_asks_for_the_token_once_and_keeps_the_motors_alive(tmp_path, page, runtime):  # noqa: F811
    sim = Sim(tmp_path / "state", runtime=runtime)
    try:
        sim.json("/settings?api_token=pg-t0ken")
        asked = []

        def answer(dialog):
            asked.append(dialog.message)
            dialog.accept("pg-t0ken")

        page.on("dialog", answer)
        page.goto(sim.url + "ui")
        page.wait_for_selector("#m-d")
        page.wait_for_function("document.getElementById('conntext').textContent === 'live'", timeout=15000)
        assert asked == ["This board needs its API token:"]
        box = page.locator("#m-a").bounding_box()
        page.mouse.click(box["x"] + box["width"] * 0.9, box["y"] + box["height"] / 2)
        state = "/state?token=pg-t0ken"
        assert until(lambda: sim.json(state)["motors"]["a"] > 50)
        time.sleep(3)  # heartbeats every second keep the page's 2 s timeout from firing
        assert sim.json(state)["motors"]["a"] > 50
        # the page holds control: another client's heartbeat cannot touch its 2 s lease
        assert sim.json("/heartbeat?token=pg-t0ken&timeout_ms=0", 409)["error"].startswith("Another client holds")
        page.reload()  # remembered: no second question
        page.wait_for_function("document.getElementById('conntext').textContent === 'live'", timeout=15000)
        assert len(asked) == 1
    finally:
        sim.stop()
