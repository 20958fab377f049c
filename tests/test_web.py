"""The live page's server: the [web] section, the survey it keeps from the stream, and
its JSON API over real HTTP against a real control socket answered by daq.daemon.control."""

from __future__ import annotations

import json
import math
import shutil
import socket
import subprocess
import sys
import time

import httpx
import pytest

from daq.config import ConfigError, parse_config
from daq.daemon import control
from daq.web.config import WebConfig, WebSetup
from daq.web.launcher import WebError, bind_socket, connect_endpoint
from daq.web.live import QUEUE, Live, is_problem
from daq.web.surveys import SurveyNotFound, list_surveys, survey_dir
from tests.test_daq_e2e import ROOT, free_port
from tests.web_helpers import FakeDaemon, Served, StubDaemon, pos_msg, setup_for

# -- the [web] section ---------------------------------------------------------------


def test_web_is_on_by_default_on_loopback_8080_without_a_token():
    cfg = parse_config({})
    assert cfg.web.enabled and (cfg.web.address, cfg.web.port) == ("127.0.0.1", 8080)
    assert cfg.web.loopback and cfg.web.resolved_token() == (None, False)


@pytest.mark.parametrize(
    "section, message",
    [
        ({"address": "192.168.1.300"}, "web.address: '192.168.1.300' is not an IP address"),
        ({"port": 70000}, "web.port: Input should be less than or equal to 65535"),
        ({"token": "short"}, "web.token: at least 12 characters"),
        ({"token": "has spaces in it!"}, "web.token: at least 12 characters, only letters"),
        ({"update_hz": 1}, "web.update_hz: Input should be greater than or equal to 5"),
        ({"adress": "0.0.0.0"}, "web.adress: unknown key"),
    ],
)
def test_a_bad_web_section_names_the_field(section, message):
    with pytest.raises(ConfigError) as e:
        parse_config({"web": section})
    assert message in str(e.value)


def test_beyond_loopback_a_token_is_generated_unless_one_is_set():
    wide = WebConfig(address="0.0.0.0")
    assert not wide.loopback
    t1, gen1 = wide.resolved_token()
    t2, _ = wide.resolved_token()
    assert gen1 and len(t1) >= 12 and t1 != t2
    assert WebConfig(address="0.0.0.0", token="a-token-of-ours").resolved_token() == (
        "a-token-of-ours",
        False,
    )
    # a token set on loopback is required too
    assert WebConfig(token="a-token-of-ours").resolved_token()[0] == "a-token-of-ours"
    assert WebConfig(address="localhost").address == "127.0.0.1"


def test_a_port_in_use_is_an_error_naming_web_port():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        with pytest.raises(WebError, match=f"web.port: 127.0.0.1:{port} is in use"):
            bind_socket(WebConfig(port=port))
    with pytest.raises(WebError, match="web.address: 192.0.2.1 is not an address of this"):
        bind_socket(WebConfig(address="192.0.2.1", port=0))


def test_the_page_process_follows_the_stream_on_a_local_endpoint():
    assert connect_endpoint(["tcp://0.0.0.0:5557"]) == "tcp://127.0.0.1:5557"
    assert (
        connect_endpoint(["tcp://127.0.0.1:5557", "ipc:///run/insd/stream.sock"])
        == "ipc:///run/insd/stream.sock"
    )
    assert connect_endpoint(["tcp://[::]:5557"]) == "tcp://[::1]:5557"


def test_the_setup_carries_the_known_points_on_the_plan_and_survives_json(tmp_path):
    from daq.config import load_config

    cfg = load_config(ROOT / "config" / "examples" / "fake-smoother.toml")
    s = WebSetup.from_config(
        cfg, "tcp://127.0.0.1:1", "tcp://127.0.0.1:2", None, cfg.known_points_table(), "9.9"
    )
    assert s.known_points["BM1"] == {"north": 12.3, "west": -4.1, "up": 0.85, "sigma": 0.005}
    assert s.origin == [35.7, 139.7, 40.0] and s.true_north and s.takes_known_points
    assert WebSetup.from_dict(json.loads(json.dumps(s.to_dict()))) == s


# -- the survey so far (daq.web.live) ---------------------------------------------------


def _live(**kw) -> Live:
    return Live(WebSetup(stream="", control="", **kw), clock=lambda: 0.0)


def test_the_track_keeps_a_point_every_quarter_metre_and_on_every_change():
    live = _live()
    for i in range(201):  # 2 m in 1 cm steps
        live.on_message("pos", pos_msg(i * 0.02, i * 0.01))
    xs = [p[2] for p in live.points]  # north = X with no declination
    assert (
        len(xs) == 9
        and xs[0] == 0.0
        and all(abs(b - a - 0.25) < 0.011 for a, b in zip(xs, xs[1:], strict=False))
    )
    live.on_message("pos", pos_msg(4.1, 2.001, valid=False))  # validity changes: kept
    assert live.points[-1][4] == 0 and len(live.points) == 10


def test_true_north_turns_the_plan_by_the_declination():
    live = _live(declination=10.0, true_north=True)
    live.on_message("pos", pos_msg(1.0, 10.0))  # 10 m along magnetic north
    p = live.pos
    assert math.isclose(p["e"], 10 * math.sin(math.radians(10)), abs_tol=1e-3)
    assert math.isclose(p["n"], 10 * math.cos(math.radians(10)), abs_tol=1e-3)
    magnetic = _live(declination=10.0, true_north=False)
    magnetic.on_message("pos", pos_msg(1.0, 10.0, y=2.0))  # Y is west: east = -Y
    assert (magnetic.pos["n"], magnetic.pos["e"]) == (10.0, -2.0)


def test_a_corrected_segment_replaces_its_span_and_holds_the_stay_at_its_end():
    live = _live()
    client = live.add_client()
    for i in range(11):  # real time: 0..10 m, 0.5 m off to the west
        live.on_message("pos", pos_msg(i * 1.0, i * 1.0, y=0.5))
    live.tick()
    for i in range(11, 14):  # the stay (segment 1, stopped)
        live.on_message("pos", pos_msg(i * 1.0, 10.0, y=0.5, phase="stopped"))
    seg = {
        "survey": "S1",
        "index": 1,
        "t_go": 0.0,
        "t_stop": 10.0,
        "valid": True,
        "t": [float(i) for i in range(11)],
        "pos": [[i, 0.0, 0.0] for i in range(11)],
        "end": [10.0, 0.0, 0.0],
    }
    live.on_message("seg", seg)
    live.on_message("pos", pos_msg(14.0, 10.0, y=0.5, phase="stopped"))
    assert all(p[1] == 0.0 for p in live.points)  # east: the corrected line, the stay too
    assert live.stops == {1: [10.0, 0.0, 10.0, 0.0]}
    live.tick()
    sent = []
    while not client.queue.empty():
        sent.append(client.queue.get_nowait().decode())
    track = [json.loads(s.split("data: ", 1)[1]) for s in sent if s.startswith("event: track")]
    assert track[0]["from_t"] is None and len(track[0]["points"]) == 11
    assert track[-1]["from_t"] == 0.0 and track[-1]["points"] == live.points
    assert any(s.startswith("event: stops") for s in sent)


def test_a_new_survey_starts_a_new_track_and_sends_every_page_a_snapshot():
    live = _live()
    for i in range(5):
        live.on_message("pos", pos_msg(i, i * 1.0))
    client = live.add_client()
    client.drain()
    live.on_message(
        "event",
        {
            "kind": "survey-start",
            "survey": "S2",
            "t": None,
            "source": "daemon",
            "accepted": True,
            "detail": "",
        },
    )
    assert live.survey == "S2" and live.points == []
    first = client.queue.get_nowait().decode()
    assert first.startswith("event: snapshot") and '"survey":"S2"' in first


def test_a_page_that_does_not_read_loses_updates_and_costs_the_others_nothing():
    live = _live()
    stalled, reading = live.add_client(), live.add_client()
    for i in range(QUEUE + 50):
        live.on_message("pos", pos_msg(i * 0.1, i * 1.0))
        live.tick()
        while not reading.queue.empty():
            reading.queue.get_nowait()
    assert stalled.lagged and stalled.dropped > 0 and stalled.queue.full()
    assert not reading.lagged and reading.dropped == 0
    live.resync(stalled)
    assert stalled.queue.qsize() == 1 and not stalled.lagged
    assert stalled.queue.get_nowait().startswith(b"event: snapshot")


def test_a_page_counts_the_stay_and_the_daemon_falling_silent():
    now = [0.0]
    live = Live(WebSetup(stream="", control=""), clock=lambda: now[0])
    live.on_message("pos", pos_msg(10.0, 1.0, phase="moving"))
    live.on_message("pos", pos_msg(11.0, 1.0, phase="stopped"))
    live.on_message("pos", pos_msg(18.5, 1.0, phase="stopped"))
    assert live.pos["phase_s"] == 7.5
    assert live.link == "ok"
    now[0] = 5.0
    live.tick()
    assert live.link == "silent"


def test_problems_are_the_events_the_crew_must_see():
    assert is_problem({"kind": "gap", "accepted": True})
    assert is_problem({"kind": "stop", "accepted": False, "detail": "already stopped"})
    assert is_problem({"kind": "device", "detail": "streaming -> lost"})
    assert not is_problem({"kind": "device", "detail": "lost -> streaming"})
    assert not is_problem({"kind": "go", "accepted": True})


# -- the API over real HTTP ------------------------------------------------------------------


@pytest.fixture
def fake():
    f = FakeDaemon()
    yield f
    f.close()


@pytest.fixture
def served(fake, tmp_path):
    s = Served(setup_for(fake, recordings=str(tmp_path / "rec")))
    yield s
    s.close()


def test_marks_get_the_control_sockets_validation_and_replies_word_for_word(fake, served):
    twin = StubDaemon()  # the same requests straight to daq.daemon.control's handlers
    asked = [
        {"kind": "go"},
        {"kind": "go"},
        {"kind": "sideways"},
        {},
        {"kind": "stop"},
        {"kind": "stop", "t": 3.25},
    ]
    with httpx.Client(base_url=served.url) as c:
        for body in asked:
            r = c.post("/api/mark", json=body)
            want = control.handle(twin, json.dumps({**body, "cmd": "mark"}).encode())
            assert r.json() == want
            assert r.status_code == (200 if want["ok"] else 400)
        for body in ({"stop": 1}, {"stop": "1"}, {}):
            r = c.post("/api/same-as", json=body)
            want = control.handle(twin, json.dumps({**body, "cmd": "same-as"}).encode())
            assert r.json() == want and r.status_code == (200 if want["ok"] else 400)
        assert "the number of an earlier stop" in want["error"]
        assert c.post("/api/mark", json={"kind": "go"}).json()["accepted"]
        r = c.post("/api/known-point", json={"name": "NOPE"})
        assert r.status_code == 400 and r.json() == control.handle(
            twin, b'{"cmd": "known-point", "name": "NOPE"}'
        )
        st = c.get("/api/status")
        assert st.status_code == 200 and st.json() == {"ok": True, **fake.stub.status_dict()}
        assert c.post("/api/new-survey", json={}).json()["ok"] and fake.stub.new_survey == 1


def test_a_post_must_be_a_json_object_sent_as_json(served):
    with httpx.Client(base_url=served.url) as c:
        r = c.post(
            "/api/mark",
            content=b"kind=stop",
            headers={"Content-Type": "application/x-www-form-urlencoded"},
        )
        assert r.status_code == 415  # what a form of another site could send
        r = c.post("/api/mark", content=b"{not json", headers={"Content-Type": "application/json"})
        assert r.status_code == 400 and r.json() == {"ok": False, "error": "not JSON"}
        r = c.post("/api/mark", json=["stop"])
        assert r.status_code == 400 and "a JSON object" in r.json()["error"]
        assert c.get("/api/mark").status_code == 405


def test_a_daemon_that_does_not_answer_is_a_503(tmp_path):
    dead = f"tcp://127.0.0.1:{free_port()}"
    s = Served(WebSetup(stream=dead, control=dead), follow_stream=False)
    try:
        # the link's timeout is 3 s
        r = httpx.post(f"{s.url}/api/mark", json={"kind": "stop"}, timeout=10)
        assert r.status_code == 503 and "did not answer" in r.json()["error"]
    finally:
        s.close()


def test_loopback_without_a_token_answers_only_to_this_computers_names(served):
    assert httpx.get(f"{served.url}/api/track").status_code == 200
    assert httpx.get(f"{served.url}/api/track", headers={"Host": "localhost:1"}).status_code == 200
    r = httpx.get(f"{served.url}/api/track", headers={"Host": "evil.example:8080"})
    assert r.status_code == 421  # a DNS name pointed at 127.0.0.1 by another site


def test_with_a_token_the_page_takes_it_once_then_a_cookie_or_a_bearer_header(fake):
    token = "tok-of-the-trailer-42"
    s = Served(setup_for(fake, token=token, address="0.0.0.0"))
    try:
        with httpx.Client(base_url=s.url) as c:
            r = c.get("/")
            assert r.status_code == 401 and "needs the page's token" in r.text
            assert c.get("/api/status").status_code == 401
            assert c.get("/api/track?token=wrong-token-xx").status_code == 401
            r = c.get(f"/?token={token}")
            assert r.status_code == 303 and r.headers["location"] == "/"
            cookie = r.headers["set-cookie"]
            assert "HttpOnly" in cookie and "SameSite=Lax" in cookie
            # the client keeps the cookie: the page and its API now answer
            assert c.get("/").status_code == 200 and "insd live" in c.get("/").text
            assert c.post("/api/mark", json={"kind": "go"}).json()["accepted"]
        h = {"Authorization": f"Bearer {token}"}
        assert httpx.get(f"{s.url}/api/status", headers=h).status_code == 200
        assert httpx.get(f"{s.url}/api/status?token={token}").status_code == 200
        assert httpx.get(f"{s.url}/static/app.js", headers=h).status_code == 200
        assert httpx.get(f"{s.url}/static/app.js").status_code == 401
    finally:
        s.close()


def test_the_stream_becomes_the_track_and_the_live_events(fake, served):
    with httpx.Client(base_url=served.url, timeout=10) as c, c.stream("GET", "/api/live") as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        lines = r.iter_lines()
        got: dict[str, list] = {}
        end = time.monotonic() + 10
        i = 0
        while time.monotonic() < end and len(got.get("track", [])) < 3:
            fake.send("pos", pos_msg(i * 0.1, i * 0.5, seq=i))
            i += 1
            time.sleep(0.02)
            if i % 5 == 0:
                fake.send(
                    "event",
                    {
                        "kind": "stop",
                        "t": 1.0,
                        "source": "software",
                        "accepted": False,
                        "detail": "already stopped",
                        "survey": "S1",
                    },
                )
            event = None
            for line in lines:
                if line.startswith("event: "):
                    event = line[7:]
                elif line.startswith("data: ") and event:
                    got.setdefault(event, []).append(json.loads(line[6:]))
                    break
    assert "snapshot" in got and got["pos"][-1]["survey"] == "S1"
    assert got["event"][0]["problem"] and got["event"][0]["detail"] == "already stopped"
    tr = httpx.get(f"{served.url}/api/track").json()
    assert tr["survey"] == "S1" and len(tr["points"]) >= 3
    assert tr["points"][-1][2] > tr["points"][0][2]  # it grew northwards


def test_the_page_is_ours_and_asks_nothing_of_the_internet(served):
    page = httpx.get(f"{served.url}/").text
    js = httpx.get(f"{served.url}/static/app.js").text
    css = httpx.get(f"{served.url}/static/app.css").text
    assert "/static/app.js" in page and "/static/app.css" in page
    for text in (page, js, css):
        assert "http://" not in text.replace("http://www.w3.org", "") and "https://" not in text


# -- surveys and downloads --------------------------------------------------------------------


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """One lap of the fake board recorded by insd run (fast pace), page off."""
    tmp = tmp_path_factory.mktemp("web-rec")
    cfg = tmp / "c.toml"
    cfg.write_text(
        '[source]\nkind = "fake"\npace = "fast"\n[daemon]\nlaps = 1\n'
        f'[recording]\ndirectory = "{tmp / "rec"}"\n'
        f'[stream]\nendpoints = ["tcp://127.0.0.1:{free_port()}"]\nipc = false\n'
        f'[control]\nendpoint = "tcp://127.0.0.1:{free_port()}"\n'
        f'[nmea]\nendpoint = "tcp://127.0.0.1:{free_port()}"\n[web]\nenabled = false\n'
    )
    subprocess.run(
        [sys.executable, "-m", "daq.cli", "run", "--config", str(cfg), "--no-status-line"],
        cwd=ROOT,
        check=True,
        timeout=300,
        capture_output=True,
    )
    (survey,) = [p for p in (tmp / "rec").iterdir() if p.is_dir()]  # not the lock file
    return survey


def test_surveys_are_listed_and_ids_cannot_leave_the_recording_directory(recorded, tmp_path):
    root = recorded.parent
    (sv,) = list_surveys(root)
    assert sv["id"] == recorded.name and sv["complete"] and sv["segments"] >= 5
    assert 100 < sv["duration_s"] < 400 and not sv["recording"]
    assert survey_dir(root, recorded.name) == recorded
    outside = tmp_path / "outside"
    shutil.copytree(recorded, outside)
    (root / "escape").symlink_to(outside)
    try:
        for bad in (
            "..",
            "../outside",
            f"{recorded.name}/..",
            ".hidden",
            "a/b",
            "",
            "escape",
            "nope",
            "x" * 200,
        ):
            with pytest.raises(SurveyNotFound):
                survey_dir(root, bad)
    finally:
        (root / "escape").unlink()


def test_a_download_is_insd_exports_file_and_a_survey_being_recorded_says_so(
    recorded, tmp_path, fake
):
    import geojson

    from daq.outputs.export import write
    from daq.post.trajectory import track_from_recording

    root = tmp_path / "rec"
    shutil.copytree(recorded, root / recorded.name)
    live_id = recorded.name + "-live"
    live_dir = root / live_id
    shutil.copytree(recorded, live_dir)
    meta = json.loads((live_dir / "meta.json").read_text())
    (live_dir / "meta.json").write_text(json.dumps(meta | {"complete": False}))
    data = (live_dir / "stream.rec").read_bytes()
    (live_dir / "stream.rec").write_bytes(data[: len(data) // 2 + 7])  # cut mid-record
    s = Served(setup_for(fake, recordings=str(root)))
    try:
        with httpx.Client(base_url=s.url, timeout=120) as c:
            listed = c.get("/api/surveys").json()["surveys"]
            assert [x["id"] for x in listed] == [live_id, recorded.name]
            r = c.get(f"/api/surveys/{recorded.name}/export?format=csv")
            assert r.status_code == 200 and "X-Insd-Partial" not in r.headers
            assert f'filename="{recorded.name}.csv"' in r.headers["content-disposition"]
            want = tmp_path / "want.csv"
            write(track_from_recording(recorded, 10.0), "csv", want)
            assert r.content == want.read_bytes()  # what insd export writes, byte for byte
            g = c.get(f"/api/surveys/{recorded.name}/export?format=geojson")
            assert g.headers["content-type"].startswith("application/geo+json")
            assert geojson.loads(g.text).is_valid
            for fmt in ("gpx", "kml"):
                assert c.get(f"/api/surveys/{recorded.name}/export?format={fmt}").status_code == 200
            part = c.get(f"/api/surveys/{live_id}/export?format=csv")
            assert part.status_code == 200 and "recorded so far" in part.headers["x-insd-partial"]
            assert f'filename="{live_id}-so-far.csv"' in part.headers["content-disposition"]
            rows = part.text.count("\n")
            assert 10 < rows < r.text.count("\n")  # what is there, and less than all
            bad = c.get(f"/api/surveys/{recorded.name}/export?format=shp")
            assert bad.status_code == 400 and "geojson, gpx, kml, csv" in bad.json()["error"]
            for sid in ("..", "%2e%2e", "..%2F..%2Fetc", "nope"):
                assert c.get(f"/api/surveys/{sid}/export?format=csv").status_code == 404
    finally:
        s.close()


def test_parquet_and_arrow_download_with_their_media_types(recorded, fake, tmp_path):
    """The API takes every format of insd export: the desk's two as well, the same files
    as insd export's, with IANA's media types (and every format has one before any
    replay starts)."""
    import pyarrow.feather as feather
    import pyarrow.parquet as pq

    from daq.outputs.export import FORMATS, write
    from daq.post.trajectory import track_from_recording
    from daq.web.surveys import MEDIA

    s = Served(setup_for(fake, recordings=str(recorded.parent)))
    try:
        track = track_from_recording(recorded, 10.0)
        with httpx.Client(base_url=s.url, timeout=120) as c:
            for fmt, media, read in (
                ("parquet", "application/vnd.apache.parquet", pq.read_table),
                ("arrow", "application/vnd.apache.arrow.file", feather.read_table),
            ):
                r = c.get(f"/api/surveys/{recorded.name}/export?format={fmt}")
                assert r.status_code == 200, r.text
                assert r.headers["content-type"] == media
                assert f'filename="{recorded.name}.{fmt}"' in r.headers["content-disposition"]
                got, want = tmp_path / f"got.{fmt}", tmp_path / f"want.{fmt}"
                got.write_bytes(r.content)
                write(track, fmt, want)
                assert r.content == want.read_bytes()  # insd export's file, byte for byte
                assert read(got).num_rows == len(track) > 100
    finally:
        s.close()
    assert set(MEDIA) == set(FORMATS)


def test_a_damaged_or_linked_out_recording_is_listed_as_such_and_never_a_500(
    recorded, fake, tmp_path
):
    """The recording directory is input too: a damaged meta.json is listed as damaged
    (the others as ever), a symbolic link loop, or files that are links out of their
    survey's directory, are refused with the reason: never a 500, never a file from
    elsewhere. The page's real process, over HTTP."""
    from tests.web_helpers import PageProcess

    root = tmp_path / "rec"
    root.mkdir()
    good = root / recorded.name
    shutil.copytree(recorded, good)
    meta = json.loads((recorded / "meta.json").read_text())
    for name, text in (("z-list", "[1, 2]"), ("z-fast", json.dumps(meta | {"rate_hz": "fast"}))):
        shutil.copytree(recorded, root / name)
        (root / name / "meta.json").write_text(text)
    (root / "loopy").symlink_to("loopy")
    outside = tmp_path / "outside"
    shutil.copytree(recorded, outside)
    linked = root / "linked"
    linked.mkdir()
    for f in outside.iterdir():
        (linked / f.name).symlink_to(f)
    (root / "escape").symlink_to(outside)
    page = PageProcess(setup_for(fake, recordings=str(root)), tmp_path)
    try:
        with httpx.Client(base_url=page.url, timeout=120) as c:
            r = c.get("/api/surveys")
            assert r.status_code == 200, r.text
            got = {s["id"]: s for s in r.json()["surveys"]}
            assert set(got) == {good.name, "z-list", "z-fast", "linked", "escape"}
            assert got[good.name]["damaged"] is None and got[good.name]["refused"] is None
            assert got[good.name]["frames"] == meta["frames"] and got[good.name]["complete"]
            assert got["z-list"]["damaged"] == "meta.json is not a JSON object"
            fast = got["z-fast"]
            assert fast["damaged"] == 'meta.json: rate_hz is "fast", not a rate in Hz'
            assert fast["frames"] == meta["frames"] and fast["refused"] is None
            for sid, why in (
                ("linked", "is a symbolic link out of the survey's directory"),
                ("escape", "escape is a symbolic link out of the recording directory"),
            ):
                assert why in got[sid]["refused"] and got[sid]["exports"] == {}
            for sid, status, why in (
                ("loopy", 403, "loopy is a loop of symbolic links"),
                ("linked", 403, "stream.rec is a symbolic link out of the survey's"),
                ("escape", 403, "a symbolic link out of the recording directory"),
                ("z-list", 422, "meta.json: not a JSON object"),
                ("nope", 404, "no survey 'nope'"),
            ):
                r = c.get(f"/api/surveys/{sid}/export?format=csv")
                assert r.status_code == status and why in r.json()["error"], (sid, r.text)
        assert b"Traceback" not in page.log_path.read_bytes()
    finally:
        page.close()
