# The controller page in real Chromium (Debian's package) on the simulator:
# sliders and the drive pad move the simulated motors, hiding the page
# releases them, and the page falls back to the GET endpoints without /ws.
import json
import os
import shutil
import time

import pytest

from support.http_sim import ROOT, Sim

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
ARTIFACTS = os.path.join(ROOT, "tests", "artifacts")

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="needs Debian's chromium (.ci/run installs it)")


@pytest.fixture(scope="module")
def sim(tmp_path_factory, runtime):
    s = Sim(tmp_path_factory.mktemp("sim"), runtime=runtime)
    yield s
    s.stop()


@pytest.fixture
def page(tmp_path):
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            str(tmp_path / "profile"), executable_path=CHROMIUM, headless=True, args=FLAGS,
            viewport={"width": 390, "height": 844}, is_mobile=True, has_touch=True,
        )
        pg = ctx.new_page()
        pg.errors = []
        pg.on("pageerror", lambda e: pg.errors.append(str(e)))
        yield pg
        ctx.close()


def until(fn, timeout=10):
    end = time.monotonic() + timeout
    while True:
        v = fn()
        if v or time.monotonic() > end:
            return v
        time.sleep(0.05)


def motors(sim):
    return sim.json("/state")["motors"]


def click_at(page, selector, fx, fy=0.5):
    box = page.locator(selector).bounding_box()
    page.mouse.click(box["x"] + box["width"] * fx, box["y"] + box["height"] * fy)


def test_slider_pad_and_hide_move_the_simulated_motors(sim, page):
    page.goto(sim.url + "ui")
    page.wait_for_selector("#m-d")  # four_motor: one slider per motor from /config
    assert page.locator("#motors input[type=range]").count() == 4
    page.wait_for_function("document.getElementById('conntext').textContent === 'live'")

    click_at(page, "#m-a", 0.9)  # motor A's slider, near its right end
    assert until(lambda: motors(sim)["a"] > 50), motors(sim)
    assert motors(sim)["b"] == 0
    os.makedirs(ARTIFACTS, exist_ok=True)
    page.screenshot(path=os.path.join(ARTIFACTS, "controller.png"), full_page=True)

    # drive pad: hold straight ahead, A/B (and C/D following) forward; let go: 0
    page.locator("#stopall").click()
    assert until(lambda: not any(motors(sim).values()))
    box = page.locator("#pad").bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] * 0.1)
    page.mouse.down()
    m = until(lambda: (lambda m: m if m["a"] > 50 else None)(motors(sim)))
    assert m and m["a"] == m["b"] == m["c"] == m["d"], m
    page.mouse.up()
    assert until(lambda: not any(motors(sim).values())), motors(sim)

    # a hidden page releases the motors
    click_at(page, "#m-b", 0.1)
    assert until(lambda: motors(sim)["b"] < -50)
    page.evaluate("Object.defineProperty(document, 'hidden', {value: true, configurable: true});"
                  "document.dispatchEvent(new Event('visibilitychange'))")
    assert until(lambda: not any(motors(sim).values())), motors(sim)

    # servo and battery show up
    click_at(page, "#servo", 0.25)
    assert until(lambda: sim.json("/state")["servo"]["angle"] in range(30, 61)), sim.json("/state")["servo"]
    assert "no battery" in page.locator("#batt").text_content()  # four_motor reads zero
    assert page.errors == []


def test_falls_back_to_get_without_websocket(sim, page):
    page.route_web_socket("**/ws", lambda ws: ws.close())
    page.goto(sim.url)  # the browser's Accept header gets the page at /
    page.wait_for_selector("#m-a")
    page.wait_for_function("document.getElementById('conntext').textContent === 'HTTP'")
    click_at(page, "#m-c", 0.95)
    assert until(lambda: motors(sim)["c"] > 50), motors(sim)
    page.locator("#stopall").click()
    assert until(lambda: not any(motors(sim).values()))
    # ST3215 list: scan and move through the GET endpoints
    page.locator("#st-scan").click()
    page.wait_for_function("document.getElementById('msg').textContent === '3 servo(s) found'")
    page.fill("#st-pos-2", "1000")
    page.locator("#stlist .srv").nth(1).locator("button[data-a=move]").click()
    until(lambda: "1000" in page.locator("#st-info-2").text_content())
    assert "moving to 1000" in page.locator("#st-info-2").text_content(), page.locator("#msg").text_content()
    assert page.errors == []


def test_two_motor_page_battery_and_switch_to_ble(tmp_path, page, runtime):
    s = Sim(tmp_path / "sim2", "--motors", "two", runtime=runtime)
    try:
        page.goto(s.url + "ui")
        page.wait_for_selector("#m-b")
        assert page.locator("#motors input[type=range]").count() == 2  # only A and B
        page.wait_for_function("document.getElementById('batt').textContent === '11.72 V 57%'")
        answers = []

        def answer(d):
            answers.append(d.message)
            d.accept() if len(answers) > 1 else d.dismiss()

        page.on("dialog", answer)
        page.locator("#toble").click()  # asked, and declined: nothing happens
        time.sleep(0.5)
        assert s.json("/state")["radio"]["mode"] == "wifi"
        assert len(answers) == 1 and "BLE" in answers[0]
        page.locator("#toble").click()
        page.wait_for_function("document.getElementById('msg').textContent.indexOf('rebooting') === 0")
        s.wait_for("rebooting: radio mode ble")
        assert page.errors == []
    finally:
        s.stop()


def test_page_with_an_api_token(tmp_path, page, runtime):
    s = Sim(tmp_path / "sim3", "--motors", "two", runtime=runtime)
    try:
        assert s.json("/settings?api_token=page-secret")["api_token"] != "page-secret"  # masked
        assert s.get("/ui")[0] == 200  # the page holds no data: it loads, then needs the token
        assert s.get("/state")[0] == 401
        page.goto(s.url + "ui?token=page-secret")
        page.wait_for_selector("#m-b")
        page.wait_for_function("document.getElementById('conntext').textContent === 'live'")
        click_at(page, "#m-a", 0.9)

        def power_a():
            return json.loads(s.get("/state", headers={"Authorization": "Bearer page-secret"})[2])["motors"]["a"]

        assert until(lambda: power_a() > 50), power_a()
        assert page.errors == []
    finally:
        s.stop()


def test_page_shows_version_real_servo_positions_and_the_servo_angle(tmp_path, page, runtime):
    s = Sim(tmp_path / "sim4", runtime=runtime)
    try:
        page.goto(s.url + "ui")
        page.wait_for_function("document.getElementById('conntext').textContent === 'live'")
        page.wait_for_function("document.getElementById('ver').textContent === 'v%s'" % s.json("/state")["version"])
        assert page.locator("#servo-out").text_content() == "off"  # released at boot: no pulse
        s.json("/servo/45")  # another client moves it: the page follows
        page.wait_for_function("document.getElementById('servo-out').textContent === '45'")
        assert page.locator("#servo").input_value() == "45"
        # Bus servos: the positions the telemetry reads, not a fixed 2048.
        s.json("/st/2/pos/1000?speed=4000&acc=0")
        assert until(lambda: s.json("/state")["st"]["telemetry"]["2"]["position"] == 1000, 15)
        page.wait_for_function("document.getElementById('st-now-2').textContent === 'at 1000'", timeout=15000)
        assert page.locator("#st-pos-2").input_value() == "1000"
        tele = s.json("/state")["st"]["telemetry"]
        assert page.locator("#st-now-1").text_content() == "at %d" % tele["1"]["position"]
        assert page.errors == []
    finally:
        s.stop()
