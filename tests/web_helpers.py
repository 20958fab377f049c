"""Shared by the web tests: the page's app served for real (uvicorn in a thread, real
HTTP), a stand-in daemon behind a real control socket (answered by ``daq.daemon.control``'s
own handlers) and a real PUB socket to play the stream."""

from __future__ import annotations

import json
import threading
import time

import uvicorn
import zmq

from daq.daemon import control
from daq.web.app import make_app
from daq.web.config import WebConfig, WebSetup
from daq.web.launcher import bind_socket
from daq.web.server import uvicorn_config
from tests.test_daq_e2e import free_port


class StubPipeline:
    """Enough of daq.daemon.pipeline.Pipeline for the control handlers: marks alternate."""

    def __init__(self):
        self.phase = "align"
        self.state = {"phase": "align", "t": 12.5, "pos": [0.0, 0.0, 0.0], "sigma_h": 0.1}

    def software_mark(self, kind, t, source):
        """(accepted, why not), as daq.daemon.pipeline.Pipeline.software_mark."""
        ok = (kind == "go") == (self.phase != "moving")
        if ok:
            self.phase = "moving" if kind == "go" else "stopped"
        return ok, "" if ok else f"a {kind} while {self.phase}"

    def relevel(self):
        return (
            self.phase != "moving",
            "re-levelled"
            if self.phase != "moving"
            else "not re-levelled: moving: re-level at rest (aligning, or stopped)",
        )

    def known_point(self, name, r, sigma):
        if self.phase != "stopped":
            return False, f"the trailer is {self.phase}: send it while stopped on it"
        return True, f"{name}: N {r[0]:.3f} W {r[1]:.3f} Z {r[2]:.3f} m"

    def same_as(self, stop):
        if self.phase != "stopped":
            return False, f"the trailer is {self.phase}: send it while stopped"
        return True, f"same place as stop {stop}"


class StubDaemon:
    """Enough of daq.daemon.service.Daemon for daq.daemon.control's handlers."""

    def __init__(self, known_points=None):
        self.pipeline = StubPipeline()
        self.survey = "S1"
        self.known_points = known_points or {}
        self.new_survey = 0

    def board_time_now(self):
        return 12.5

    def status_dict(self):
        return {
            "survey": self.survey,
            "device": "streaming",
            "sample_rate": 500.0,
            "phase": self.pipeline.phase,
            "marks": 0,
        }

    def request_new_survey(self):
        self.new_survey += 1


class FakeDaemon:
    """A real REP socket answered by ``daq.daemon.control.handle`` on a StubDaemon, and a real
    PUB socket for the stream."""

    def __init__(self, stub: StubDaemon | None = None):
        self.stub = stub or StubDaemon()
        self.control = f"tcp://127.0.0.1:{free_port()}"
        self.stream = f"tcp://127.0.0.1:{free_port()}"
        self.ctx = zmq.Context()
        self.pub = self.ctx.socket(zmq.PUB)
        self.pub.bind(self.stream)
        self._stop = threading.Event()
        self._rep_ready = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()
        self._rep_ready.wait(5)

    def _serve(self):
        rep = self.ctx.socket(zmq.REP)
        rep.bind(self.control)
        self._rep_ready.set()
        while not self._stop.is_set():
            if rep.poll(50):
                rep.send_json(control.handle(self.stub, rep.recv()))
        rep.close(0)

    def send(self, topic: str, msg: dict) -> None:
        self.pub.send_multipart([topic.encode(), json.dumps(msg).encode()])

    def close(self):
        self._stop.set()
        self.thread.join(2)
        self.pub.close(0)
        self.ctx.term()


class Served:
    """``make_app(setup)`` on a real socket, uvicorn in a thread, configured as the page's
    process configures it (``daq.web.server.uvicorn_config``)."""

    def __init__(self, setup: WebSetup, follow_stream: bool = True):
        sock = bind_socket(WebConfig(port=0))
        self.port = sock.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}"
        self.app = make_app(setup, follow_stream=follow_stream)
        self.live = self.app.state.live
        self.server = uvicorn.Server(uvicorn_config(self.app))  # the page's own settings
        self.thread = threading.Thread(
            target=self.server.run, kwargs={"sockets": [sock]}, daemon=True
        )
        self.thread.start()
        end = time.monotonic() + 10
        while not self.server.started and time.monotonic() < end:
            time.sleep(0.02)
        assert self.server.started

    def close(self):
        self.server.should_exit = True
        self.thread.join(5)


def setup_for(fake: FakeDaemon, **kw) -> WebSetup:
    """The page's setup for ``fake``; ``kw`` fields of WebSetup or of its [web] section."""
    web = {k: kw.pop(k) for k in list(kw) if k in WebConfig.model_fields}
    return WebSetup(stream=fake.stream, control=fake.control, web=WebConfig(**web), **kw)


def pos_msg(
    t: float,
    x: float,
    y: float = 0.0,
    z: float = 0.0,
    survey: str = "S1",
    phase: str = "moving",
    segment: int = 1,
    valid: bool = True,
    seq: int = 0,
) -> dict:
    """A pos message as daq.payloads.PosMsg makes it (the fields the page reads)."""
    return {
        "schema": "insd.pos/2",
        "seq": seq,
        "survey": survey,
        "t": t,
        "x": x,
        "y": y,
        "z": z,
        "vx": 1.0,
        "vy": 0.0,
        "vz": 0.0,
        "heading": 0.0,
        "segment": segment,
        "phase": phase,
        "valid": valid,
        "sigma_h": 0.05,
        "sigma_v": 0.01,
        "utc": 1e9 + t,
        "lat": None,
        "lon": None,
        "h": None,
    }


class PageProcess:
    """The page's process as the daemon runs it (``python -m daq.web.server`` on a socket
    bound here, as ``daq.web.launcher`` does), its stderr in a file; ``nofile``: its open
    files limit (systemd's default soft limit is 1024)."""

    def __init__(self, setup: WebSetup, tmp_path, nofile: int = 1024, port: int = 0):
        import os
        import resource
        import subprocess
        import sys

        from tests.test_daq_e2e import ROOT

        self.sock = bind_socket(setup.web.model_copy(update={"port": port}))
        self.port = self.sock.getsockname()[1]
        self.host = setup.web.address
        self.url = f"http://{self.host}:{self.port}"
        self.setup_path = tmp_path / f"setup-{self.port}.json"
        self.setup_path.write_text(json.dumps(setup.to_dict()))
        self.log_path = tmp_path / f"page-{self.port}.log"
        self.log = open(self.log_path, "wb")  # noqa: SIM115

        def limit():
            resource.setrlimit(resource.RLIMIT_NOFILE, (nofile, nofile))

        fd = self.sock.fileno()
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "daq.web.server",
                "--setup",
                str(self.setup_path),
                "--fd",
                str(fd),
            ],
            cwd=ROOT,
            env=dict(os.environ, PYTHONPATH=str(ROOT)),
            stdin=subprocess.PIPE,
            stderr=self.log,
            pass_fds=(fd,),
            preexec_fn=limit,
        )
        end = time.monotonic() + 20
        while time.monotonic() < end:
            assert self.proc.poll() is None, self.log_path.read_text()
            if self._answers():
                return
            time.sleep(0.1)
        raise AssertionError(f"the page never answered: {self.log_path.read_text()}")

    def _answers(self) -> bool:
        import httpx

        try:
            httpx.get(f"{self.url}/static/app.css", timeout=1.0)
            return True
        except httpx.HTTPError:
            return False

    def cpu_s(self) -> float:
        """CPU seconds the process has used (user + system)."""
        import os

        f = open(f"/proc/{self.proc.pid}/stat").read().rsplit(")", 1)[1].split()
        return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")

    def rss_mb(self) -> float:
        for line in open(f"/proc/{self.proc.pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
        return 0.0

    def close(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except Exception:
                self.proc.kill()
                self.proc.wait()
        self.proc.stdin.close()
        self.sock.close()
        self.log.close()
