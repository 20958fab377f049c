"""The page's process as the daemon runs it: on the fake board, in real processes."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import time
from pathlib import Path

import httpx

from daq.bench.daemon import web_server_pid
from tests.test_daq_e2e import free_port

FAKE = '[source]\nkind = "fake"\npace = "realtime"\n'


page_pid = web_server_pid  # the daemon's child that serves the page, if any


def survey_dirs(root: Path) -> list[Path]:
    """The recordings under ``root`` (not the daemon's lock file)."""
    return [p for p in root.iterdir() if p.is_dir()] if root.exists() else []


def wait_for(fn, timeout=30.0, step=0.1):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        try:
            v = fn()
        except (httpx.HTTPError, OSError):
            v = None
        if v:
            return v
        time.sleep(step)
    raise AssertionError(f"timed out waiting for {fn}")


def test_a_web_port_in_use_stops_the_daemon_before_anything_starts(daemon_factory):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        d = daemon_factory(FAKE + f"[web]\nport = {port}\n")
        assert d.proc.wait(20) == 1
    out = d.output()
    assert f"web.port: 127.0.0.1:{port} is in use" in out, out
    assert not survey_dirs(d.rec)  # nothing recorded


def test_the_page_is_served_restarted_when_it_dies_and_gone_with_the_daemon(daemon_factory):
    d = daemon_factory(FAKE)
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming")
    st = wait_for(lambda: httpx.get(f"{d.web}/api/status").json())
    assert st["ok"] and st["device"] == "streaming"
    assert f"web page on {d.web}/" in d.output()
    pid = wait_for(lambda: page_pid(d.proc.pid))
    assert os.getpriority(os.PRIO_PROCESS, pid) >= 10  # below the daemon
    os.kill(pid, signal.SIGKILL)
    d.pump(seconds=0.5)
    assert "web page's server exited" in wait_for(
        lambda: d.output() if "exited" in d.output() else None
    )
    new = wait_for(lambda: page_pid(d.proc.pid) not in (None, pid) and page_pid(d.proc.pid))
    assert wait_for(lambda: httpx.get(f"{d.web}/api/track").json()["points"])
    d.pump(seconds=1.0)  # the daemon streamed on all along
    assert d.proc.poll() is None
    # the daemon killed outright: the page's process notices (its stdin closes) and goes
    d.proc.kill()
    d.proc.wait()
    wait_for(
        lambda: (
            not Path(f"/proc/{new}").exists()
            or Path(f"/proc/{new}/stat").read_text().split()[2] == "Z"
        ),
        timeout=10,
    )


def test_beyond_loopback_the_token_is_logged_required_and_kept_out_of_recordings(daemon_factory):
    port = free_port()
    d = daemon_factory(FAKE + f'[web]\naddress = "0.0.0.0"\nport = {port}\n')
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming")
    line = wait_for(
        lambda: re.search(
            r"web page on http://THIS-COMPUTER:(\d+)/\?token=(\S+) "
            r"\(token generated",
            d.output(),
        )
    )
    token = line.group(2)
    url = f"http://127.0.0.1:{port}"
    assert httpx.get(f"{url}/api/status").status_code == 401
    r = httpx.get(f"{url}/api/status", headers={"Authorization": f"Bearer {token}"})
    assert r.status_code == 200 and r.json()["ok"]
    (rec,) = survey_dirs(d.rec)
    snap = json.loads((rec / "config.json").read_text())["daemon"]
    assert snap["web"]["address"] == "0.0.0.0" and "token" not in snap["web"]
    assert token not in (rec / "config.json").read_text()
    assert d.terminate() < 2.0 and d.proc.returncode == 0


# the button left to the page and the control socket; on the map, so every export format
# can be written (GeoJSON, GPX and KML are geodetic)
ON_MAP = (
    FAKE + '[button]\nsource = "none"\n[navigation.origin]\nlatitude = 35.0\n'
    "longitude = 139.0\nheight = 40.0\ndeclination = -7.5\n"
)


def post(url: str, body, **kw) -> httpx.Response:
    return httpx.post(url, json=body, timeout=10.0, **kw)


def test_the_api_marks_lists_and_exports_as_the_control_socket_does(daemon_factory):
    d = daemon_factory(ON_MAP)
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "align")
    st = wait_for(lambda: httpx.get(f"{d.web}/api/status").json())
    ctl = d.ctl.status()
    assert st["ok"] and st["survey"] == ctl["survey"] and st["device"] == ctl["device"]
    assert Path(st["recording"]).parent == d.rec
    # a bad kind, no kind, a word for a time: the control socket's replies, word for word
    for bad in ({"kind": "sideways"}, {}, {"kind": "stop", "t": "soon"}):
        r = post(f"{d.web}/api/mark", bad)
        assert r.status_code == 400, (bad, r.text)
        assert r.json() == d.ctl.request("mark", **bad), bad
    r = httpx.post(
        f"{d.web}/api/mark", content=b'{"kind": "go"}', headers={"Content-Type": "text/plain"}
    )  # what a form of another site sends
    assert r.status_code == 415
    assert post(f"{d.web}/api/mark", ["go"]).status_code == 400
    # go, then stop, from the page: accepted, streamed as software marks, at the reply's t
    go = post(f"{d.web}/api/mark", {"kind": "go"})
    assert go.status_code == 200 and go.json()["ok"] and go.json()["accepted"], go.text
    ev = d.pump(until=lambda t, m: t == "event" and m["kind"] == "go")
    assert ev["source"] == "software" and ev["accepted"] and ev["t"] == go.json()["t"]
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "moving" and m["t"] > ev["t"] + 2)
    stop = post(f"{d.web}/api/mark", {"kind": "stop"}).json()
    assert stop["ok"] and stop["accepted"]
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "stopped")
    # an unknown known point, as the control socket words it
    r = post(f"{d.web}/api/known-point", {"name": "NOWHERE"})
    assert r.status_code == 400 and r.json() == d.ctl.request("known-point", name="NOWHERE")
    # the surveys: the one being recorded, by its directory's name, with its downloads
    (rec,) = survey_dirs(d.rec)
    sv = httpx.get(f"{d.web}/api/surveys").json()
    assert sv["ok"] and sv["recording"] == st["survey"] and Path(st["recording"]) == rec
    (s,) = sv["surveys"]
    assert s["id"] == rec.name and s["recording"] and not s["complete"]
    assert set(s["exports"]) == {"geojson", "gpx", "kml", "csv"}
    r = httpx.get(d.web + s["exports"]["geojson"], timeout=120.0)
    assert r.status_code == 200, r.text
    assert "still being recorded" in r.headers["x-insd-partial"]
    assert f'filename="{rec.name}-so-far.geojson"' in r.headers["content-disposition"]
    gj = r.json()
    lines = [f for f in gj["features"] if f["geometry"]["type"] == "LineString"]
    lon, lat = lines[0]["geometry"]["coordinates"][0][:2]
    assert abs(lat - 35.0) < 1e-3 and abs(lon - 139.0) < 1e-3  # starts at the origin
    # a closed survey: new-survey from the page, then the old one downloads whole
    assert post(f"{d.web}/api/new-survey", {}).json()["ok"]
    wait_for(
        lambda: (
            len(httpx.get(f"{d.web}/api/surveys").json()["surveys"]) == 2
            and httpx.get(f"{d.web}/api/surveys").json()["surveys"][1]["complete"]
        )
    )
    r = httpx.get(f"{d.web}/api/surveys/{rec.name}/export?format=csv", timeout=120.0)
    assert r.status_code == 200 and "x-insd-partial" not in r.headers
    assert r.headers["content-type"].startswith("text/csv")
    rows = r.text.strip().splitlines()
    assert rows[0].startswith("t,") and rows[0].endswith(",phase")
    assert {"align", "moving", "stopped"} <= {r.rsplit(",", 1)[1] for r in rows[1:]}
    gpx = httpx.get(f"{d.web}/api/surveys/{rec.name}/export?format=gpx", timeout=120.0)
    assert gpx.status_code == 200 and "<gpx" in gpx.text and "<trkpt" in gpx.text
    # what is not there
    assert httpx.get(f"{d.web}/api/surveys/{rec.name}/export?format=shp").status_code == 400
    assert httpx.get(f"{d.web}/api/surveys/nope/export?format=csv").status_code == 404
    assert httpx.get(f"{d.web}/api/surveys/..%2F{rec.name}/export?format=csv").status_code == 404
    assert d.terminate() < 5.0 and d.proc.returncode == 0


def test_a_configured_token_beyond_loopback_guards_the_api_and_the_page(daemon_factory):
    port, token = free_port(), "trailer-token-0123"
    d = daemon_factory(FAKE + f'[web]\naddress = "0.0.0.0"\nport = {port}\ntoken = "{token}"\n')
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming")
    url = f"http://127.0.0.1:{port}"
    wait_for(lambda: httpx.get(f"{url}/api/status").status_code == 401)
    assert "?token=..." in d.output() and token not in d.output()
    assert post(f"{url}/api/mark", {"kind": "go"}).status_code == 401
    assert (
        httpx.get(
            f"{url}/api/surveys", headers={"Authorization": "Bearer wrong-token-xx"}
        ).status_code
        == 401
    )
    assert httpx.get(f"{url}/").status_code == 401
    # the address with the token once: a cookie, and the page without the token in its URL
    with httpx.Client(follow_redirects=True) as c:
        r = c.get(f"{url}/?token={token}")
        assert r.status_code == 200 and str(r.url) == f"{url}/" and "<canvas" in r.text
        assert c.get(f"{url}/api/status").json()["ok"]
        assert c.post(f"{url}/api/mark", json={"kind": "stop"}).status_code in (200, 400)
    ok = httpx.get(f"{url}/api/surveys", headers={"Authorization": f"Bearer {token}"})
    assert ok.status_code == 200 and ok.json()["surveys"]
