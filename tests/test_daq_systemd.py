"""Operation under systemd: the unit verifies and is locked down; the daemon speaks the
notify protocol (READY, STATUS, WATCHDOG, STOPPING) over $NOTIFY_SOCKET; a bad config
stops it before anything starts, naming the field."""

from __future__ import annotations

import os
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from daq.daemon.sdnotify import Notifier

ROOT = Path(__file__).resolve().parents[1]
UNIT = ROOT / "systemd" / "insd.service"
needs_systemd = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed"
)


@needs_systemd
def test_the_unit_verifies_silently():
    r = subprocess.run(
        ["systemd-analyze", "verify", "--man=no", str(UNIT)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0 and r.stdout == "" and r.stderr == "", r.stdout + r.stderr


@needs_systemd
def test_the_unit_scores_1_6_or_lower_in_the_security_audit():
    """The figure docs/daemon.md states; a change to the unit that raises it fails here."""
    r = subprocess.run(
        ["systemd-analyze", "security", "--offline=yes", str(UNIT)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    m = re.search(r"Overall exposure level for insd\.service: (\d+\.\d+)", r.stdout)
    assert m, r.stdout + r.stderr
    assert float(m.group(1)) <= 1.6
    doc = (ROOT / "docs" / "daemon.md").read_text()
    assert f"exposure level {m.group(1)}" in doc, "docs/daemon.md must state the figure"


def test_the_unit_asks_for_what_the_issue_asks():
    text = UNIT.read_text()
    for line in (
        "Type=notify",
        "Restart=on-failure",
        "StateDirectory=insd",
        "RuntimeDirectory=insd",
        "WatchdogSec=",
        "DevicePolicy=closed",
    ):
        assert re.search(rf"^{re.escape(line)}", text, re.M), line


def listen(tmp_path):
    path = str(tmp_path / "notify.sock")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    s.settimeout(0.2)
    return s, path


def test_notifier_sends_datagrams_and_is_silent_outside_systemd(tmp_path):
    s, path = listen(tmp_path)
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "4000000"})
    assert n.watchdog_interval == 2.0
    assert n.ready("up") and n.watchdog()
    assert s.recv(100) == b"READY=1\nSTATUS=up" and s.recv(100) == b"WATCHDOG=1"
    assert not Notifier({}).ready() and Notifier({}).watchdog_interval is None
    s.close()


def test_the_daemon_notifies_ready_status_watchdog_and_stopping(tmp_path):
    s, path = listen(tmp_path)
    from tests.test_daq_e2e import free_port

    cfg = tmp_path / "c.toml"
    cfg.write_text(
        f'[stream]\nendpoints = ["tcp://127.0.0.1:{free_port()}"]\nipc = true\n'
        f'[control]\nendpoint = "tcp://127.0.0.1:{free_port()}"\n'
        f'[nmea]\nendpoint = "tcp://127.0.0.1:{free_port()}"\n'
        f'[recording]\ndirectory = "{tmp_path / "rec"}"\n'
        f"[web]\nport = {free_port()}\n"
    )
    env = dict(
        os.environ,
        PYTHONPATH=str(ROOT),
        NOTIFY_SOCKET=path,
        WATCHDOG_USEC="1000000",
        RUNTIME_DIRECTORY=str(tmp_path),
        STATE_DIRECTORY=str(tmp_path),
    )
    env.pop("WATCHDOG_PID", None)
    p = subprocess.Popen(
        [sys.executable, "-m", "daq.cli", "run", "--config", str(cfg)],
        cwd=ROOT,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    got: list[str] = []
    ipc_seen = False
    try:
        end = time.monotonic() + 30
        while time.monotonic() < end and sum("WATCHDOG=1" in g for g in got) < 2:
            try:
                got.append(s.recv(4096).decode())
                ipc_seen = ipc_seen or (tmp_path / "stream.sock").exists()
            except TimeoutError:
                assert p.poll() is None, p.stderr.read()
        p.terminate()
        p.wait(5)
        while True:
            try:
                got.append(s.recv(4096).decode())
            except TimeoutError:
                break
    finally:
        if p.poll() is None:
            p.kill()
        s.close()
    assert got[0].startswith("READY=1")
    assert any(g.startswith("STATUS=") and "Hz" in g for g in got)
    assert sum("WATCHDOG=1" in g for g in got) >= 2
    assert got[-1] == "STOPPING=1" and p.returncode == 0
    assert ipc_seen  # ipc://$RUNTIME_DIRECTORY/stream.sock besides tcp
    err = p.stderr.read()  # under systemd: plain log lines, no \r status line
    assert "\r" not in err and "INFO" in err


def test_a_bad_config_exits_non_zero_naming_the_field_and_starts_nothing(tmp_path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[stream]\npos_rate_hz = 900\nendpont = "x"\n[source]\nkind = "serial"\n')
    r = subprocess.run(
        [sys.executable, "-m", "daq.cli", "run", "--config", str(cfg)],
        cwd=ROOT,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert "stream.pos_rate_hz: Input should be less than or equal to 500" in r.stderr
    assert "stream.endpont: unknown key" in r.stderr
    assert "source.port: Field required" in r.stderr
    assert "INFO" not in r.stderr  # nothing started


def test_the_unit_s_documentation_is_where_the_install_puts_it():
    """Every Documentation= file is one the documented install copies there."""
    import re
    import shlex

    unit = (ROOT / "systemd" / "insd.service").read_text()
    docs = re.search(r"^Documentation=(.*)$", unit, re.M).group(1).split()
    steps = (ROOT / "docs" / "daemon.md").read_text()
    block = steps[steps.index("## Installing on the trailer's computer") :]
    block = block[block.index("```") + 3 : block.index("```", block.index("```") + 3)]
    installed = set()
    for command in block.replace("&&", "\n").splitlines():
        words = shlex.split(command.split("#")[0])
        if words[:2] == ["sudo", "install"] and "-d" not in words:
            *sources, dest = [w for w in words[2:] if not w.startswith("-") and w != "644"]
            for pattern in sources:
                for f in ROOT.glob(pattern):
                    installed.add(f"{dest.rstrip('/')}/{f.name}")
    assert docs
    for d in docs:
        path = d.removeprefix("file://")
        assert path in installed, f"{d}: the install steps never put it there"


def test_the_unit_runs_the_daemon_real_time_and_nothing_in_it_can_raise_itself():
    """CPUSchedulingPolicy=fifo at daq.daemon.realtime's priority (docs/daemon.md, "Real-time
    scheduling"); RestrictRealtime=yes kept: systemd sets the policy before its seccomp
    filter, which then refuses any further real-time request from the service."""
    from daq.daemon.realtime import DEFAULT_PRIORITY

    text = UNIT.read_text()
    for line in (
        "CPUSchedulingPolicy=fifo",
        f"CPUSchedulingPriority={DEFAULT_PRIORITY}",
        "RestrictRealtime=yes",
    ):
        assert re.search(rf"^{re.escape(line)}$", text, re.M), line
    assert not re.search(r"^CPUSchedulingResetOnFork=yes", text, re.M)  # threads inherit it


def test_the_unit_limits_open_files_and_tasks_to_what_the_service_needs():
    """LimitNOFILE covers NMEA's most clients in the daemon and, in the page's process,
    its connections with their reserve (daq.web.connections reads the limit at start);
    TasksMax is there, far above the service's 15 or so tasks."""
    from daq.outputs.nmea import NmeaConfig
    from daq.web.connections import FD_RESERVE, MAX_CONNECTIONS

    text = UNIT.read_text()
    nofile = re.search(r"^LimitNOFILE=(\d+)$", text, re.M)
    tasks = re.search(r"^TasksMax=(\d+)$", text, re.M)
    assert nofile and tasks
    most_nmea = next(
        m.le for m in NmeaConfig.model_fields["max_clients"].metadata if hasattr(m, "le")
    )
    assert int(nofile.group(1)) >= most_nmea + 256
    assert int(nofile.group(1)) - FD_RESERVE >= MAX_CONNECTIONS
    assert 64 <= int(tasks.group(1)) <= 1024
