"""The live page in a real browser: headless Chromium through chromedriver (selenium),
the daemon on the fake board in its own process. Skipped, with the reason, where no
browser can be had (.ci/run installs Debian's chromium and chromium-driver).

Screenshots at a phone's size (360 x 740) and a laptop's (1280 x 800) go to the test's
temporary directory, and to $INSD_WEB_SCREENSHOTS when it names a directory: the docs'
pictures are made with ``INSD_WEB_SCREENSHOTS=docs/img pytest tests/test_web_browser.py``
(a test run does not rewrite the repository's files unless asked)."""

from __future__ import annotations

import json
import os
import shutil
import time
from pathlib import Path

import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = shutil.which("chromedriver")
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
pytestmark = pytest.mark.skipif(
    not (CHROMIUM and DRIVER),
    reason="no Chromium and chromedriver here (Debian: apt-get install chromium chromium-driver)",
)

# the fake board surveys quickly: a stop every 5 m, 3 s stays, 5 s to align; the board's
# input is the button (the simulated crew presses it at each stop and go); two control
# points for the Known point button
QUICK = """
[source]
kind = "fake"
pace = "realtime"
interval = 5.0
stay = 3.0
align = 5.0
[button]
source = "din"
[navigation]
strategy = "smoother"
known_points = "{points}"
"""
POINTS = """
[points.START]
north = 0.0
west = 0.0
up = 0.0
sigma = 0.002
[points.BM1]
north = 12.30
west = -4.10
up = 0.85
"""
PHONE, LAPTOP = (360, 740), (1280, 800)
TRACK_RGB = (11, 92, 173)  # the track's colour in app.js


def browser(size, mobile):
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    opts = Options()
    opts.binary_location = CHROMIUM
    for a in (
        "--headless=new",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--hide-scrollbars",
        "--no-first-run",
        f"--window-size={size[0]},{size[1]}",
    ):
        opts.add_argument(a)
    try:
        d = webdriver.Chrome(service=Service(DRIVER), options=opts)
    except Exception as e:  # a browser that will not start here is a skip, said so
        pytest.skip(f"Chromium would not start: {str(e).splitlines()[0]}")
    d.execute_cdp_cmd(
        "Emulation.setDeviceMetricsOverride",
        {"width": size[0], "height": size[1], "deviceScaleFactor": 1, "mobile": mobile},
    )
    return d


def until(d, js, timeout=60.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = d.execute_script(js)
        if v:
            return v
        time.sleep(0.2)
    raise AssertionError(f"the page never made true: {js}")


def track_pixels(d) -> int:
    """Pixels of the plan's canvas in the track's colour."""
    r, g, b = TRACK_RGB
    return d.execute_script(f"""
        const c = document.getElementById('plan'), g = c.getContext('2d');
        const a = g.getImageData(0, 0, c.width, c.height).data;
        let n = 0;
        for (let i = 0; i < a.length; i += 4)
            if (Math.abs(a[i] - {r}) < 8 && Math.abs(a[i+1] - {g}) < 8
                && Math.abs(a[i+2] - {b}) < 8) n++;
        return n;""")


def shoot(d, tmp_path: Path, name: str, docs: bool = False) -> Path:
    """A screenshot into the test's directory (and, ``docs``, into
    $INSD_WEB_SCREENSHOTS when set)."""
    p = tmp_path / f"{name}.png"
    assert d.save_screenshot(str(p)) and p.stat().st_size > 10_000
    out = os.environ.get("INSD_WEB_SCREENSHOTS")
    if docs and out:
        Path(out).mkdir(parents=True, exist_ok=True)
        shutil.copy(p, Path(out) / p.name)
    return p


def test_the_page_draws_the_growing_track_and_its_stop_button_stops(daemon_factory, tmp_path):
    (tmp_path / "points.toml").write_text(POINTS)
    d = daemon_factory(QUICK.format(points=tmp_path / "points.toml"))
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming")
    phone = browser(PHONE, mobile=True)
    laptop = None
    try:
        phone.get(d.web + "/")
        until(
            phone,
            "return document.getElementById('phase').textContent === 'ALIGNING' || "
            "document.getElementById('phase').textContent.startsWith('ALIGNING')",
        )
        assert phone.find_element("id", "btn-kp").text.split() == ["Known", "point", "2", "listed"]
        # the trailer moves off: the track is drawn, in more and more pixels
        until(phone, "return document.getElementById('phase').textContent === 'MOVING'")
        until(phone, "return +document.getElementById('plan').dataset.points >= 12")
        n1, px1 = (
            int(phone.execute_script("return document.getElementById('plan').dataset.points")),
            track_pixels(phone),
        )
        until(phone, "return document.querySelectorAll('#events li[data-kind=stop]').length >= 1")
        until(phone, f"return +document.getElementById('plan').dataset.points > {n1 + 10}")
        n2, px2 = (
            int(phone.execute_script("return document.getElementById('plan').dataset.points")),
            track_pixels(phone),
        )
        assert px1 > 20 and px2 > px1, (px1, px2)
        assert n2 > n1
        # live: at least 5 positions a second reach the page (web.update_hz is 10)
        phone.execute_script(
            "window.__pos = 0; source.addEventListener('pos', () => window.__pos++);"
        )
        time.sleep(3.0)
        rate = phone.execute_script("return window.__pos") / 3.0
        assert rate >= 5.0, rate
        # the numbers carry their units; the survey is listed with its downloads
        assert phone.find_element("id", "v-n").text.endswith(" m")
        assert phone.find_element("id", "v-rate").text.endswith(" Hz")
        until(phone, "return document.querySelectorAll('#surveys .dl a').length === 4")
        laptop = browser(LAPTOP, mobile=False)
        laptop.get(d.web + "/")
        until(laptop, "return +document.getElementById('plan').dataset.points > 3")
        moving = "return document.getElementById('phase').textContent === 'MOVING'"
        until(phone, moving, 30)
        shoot(phone, tmp_path, "field-page-phone", docs=True)
        until(laptop, moving, 30)
        shoot(laptop, tmp_path, "field-page-laptop", docs=True)
        # at a stop the Known point button lists the configured points
        until(
            phone, "return document.getElementById('phase').textContent.startsWith('STOPPED')", 30
        )
        until(
            phone, "return /^STOPPED [1-9]/.test(document.getElementById('phase').textContent)", 5
        )  # the stay's seconds count
        until(phone, "return !document.getElementById('btn-kp').disabled", 5)
        phone.find_element("id", "btn-kp").click()
        names = until(
            phone,
            "return document.getElementById('kp-dialog').open && "
            "[...document.querySelectorAll('#kp-list b')].map(b => b.textContent)"
            ".join(',')",
            5,
        )
        assert names == "BM1,START", names
        # a loop closure offers the earlier stops, nearest first, not the one stood on
        same = phone.execute_script(
            "return [...document.querySelectorAll('#same-list button')]"
            ".map(b => [b.querySelector('b').textContent, b.querySelector('span').textContent])"
        )
        assert same and "m from here" in same[0][1] and "stopped at" in same[0][1], same
        here = phone.execute_script("return S.pos.segment")
        assert 0 < len(same) < here and f"Stop {here}" not in [b for b, _ in same], (here, same)
        shoot(phone, tmp_path, "field-page-phone-known-point")
        phone.find_element("css selector", "#kp-dialog button[value=cancel]").click()
        # Stop, pressed on the page just after the crew's go (the simulated crew presses
        # its own stop seconds later): the daemon takes it, the page shows it
        gos = phone.execute_script(
            "return document.querySelectorAll('#events li[data-kind=go]').length"
        )
        until(
            phone,
            f"return document.querySelectorAll('#events li[data-kind=go]').length > {gos}",
            30,
        )
        phone.find_element("id", "btn-stop").click()
        until(
            phone,
            "return [...document.querySelectorAll('#events li[data-kind=stop]')]"
            ".some(li => li.textContent.includes('page or command'))",
            10,
        )
        until(
            phone, "return document.getElementById('phase').textContent.startsWith('STOPPED')", 10
        )
        assert "Stop at" in phone.find_element("id", "toast").text
        ev = d.pump(
            until=lambda t, m: t == "event" and m["kind"] == "stop" and m["source"] == "software"
        )
        assert ev["accepted"]
        until(
            laptop,
            "return [...document.querySelectorAll('#events li[data-kind=stop]')]"
            ".some(li => li.textContent.includes('page or command'))",
            10,
        )
        # a second Stop while stopped: rejected, shown at once as a problem
        time.sleep(0.7)  # the button's guard against a double tap
        phone.find_element("id", "btn-stop").click()
        banner = until(
            phone,
            "const b = document.getElementById('problem-banner'); "
            "return !b.hidden && b.textContent",
            10,
        )
        assert "stop rejected" in banner, banner
        assert (
            phone.execute_script("return document.querySelector('#events li.problem').dataset.kind")
            == "stop"
        )
        shoot(phone, tmp_path, "field-page-phone-stopped")
        # the page fits a phone: nothing wider than the screen, big buttons
        width = phone.execute_script("return document.documentElement.scrollWidth")
        assert width <= PHONE[0], width
        h = phone.execute_script(
            "return document.getElementById('btn-stop').getBoundingClientRect().height"
        )
        assert h >= 60, h
        logs = [e for e in phone.get_log("browser") if e["level"] == "SEVERE"]
        assert not logs, logs
    finally:
        phone.quit()
        if laptop is not None:
            laptop.quit()


def test_the_page_lists_a_damaged_survey_as_damaged_and_offers_no_linked_out_one(tmp_path):
    """The survey list in the browser: the good survey with its four downloads, the one
    with a damaged meta.json said to be damaged, the one whose files link out of its
    directory said not to be served, without downloads; the text as text."""
    from tests.web_helpers import FakeDaemon, PageProcess, setup_for

    root = tmp_path / "rec"
    meta = {
        "started_utc": 1.7e9,
        "frames": 500 * 600,
        "rate_hz": 500.0,
        "segments": 3,
        "complete": True,
    }
    for name, text in (
        ("S-good", json.dumps(meta)),
        ("S-list", "[1, 2]"),
        ("S-html", json.dumps(meta | {"marks": "<img src=x onerror=alert(1)>"})),
    ):
        (root / name).mkdir(parents=True)
        (root / name / "stream.rec").write_bytes(b"insd")
        (root / name / "meta.json").write_text(text)
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "stream.rec").write_bytes(b"insd")
    (root / "S-linked").mkdir()
    (root / "S-linked" / "stream.rec").symlink_to(tmp_path / "elsewhere" / "stream.rec")
    (root / "S-linked" / "meta.json").write_text(json.dumps(meta))
    fake = FakeDaemon()
    page = PageProcess(setup_for(fake, recordings=str(root)), tmp_path)
    d = browser(LAPTOP, mobile=False)
    try:
        d.get(page.url + "/")
        until(d, "return document.querySelectorAll('#surveys li .sid').length === 4")
        rows = d.execute_script("""return [...document.querySelectorAll('#surveys li')].map(li =>
            [li.querySelector('.sid').textContent, li.querySelectorAll('.dl a').length,
             (li.querySelector('.problem') || {}).textContent || ''])""")
        got = {sid: (links, problem) for sid, links, problem in rows}
        assert got["S-good"] == (4, "")
        assert got["S-list"] == (4, "Damaged: meta.json is not a JSON object")
        assert got["S-linked"] == (
            0,
            "Not served: stream.rec is a symbolic link out of the survey's directory",
        )
        assert got["S-html"][1].startswith('Damaged: meta.json: marks is "<img src=x')
        assert d.execute_script("return document.querySelectorAll('#surveys img').length") == 0
        logs = [e for e in d.get_log("browser") if e["level"] == "SEVERE"]
        assert not logs, logs
    finally:
        d.quit()
        page.close()
        fake.close()
