"""Configurations that used to give a traceback, or start a daemon that could not work:
each refused by ``insd run --check`` and at start, exit 2, one line naming the field."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.test_daq_e2e import free_port

ROOT = Path(__file__).resolve().parents[1]
SERIAL = '[source]\nkind = "serial"\nport = "/dev/serial/by-id/usb-insd_ADC6-if00-port0"\n'
CAL = ROOT / "hal" / "data" / "calibration.toml"
LATIN1 = "# \u00e9t\u00e9\n".encode("latin-1")


def nan_calibration() -> str:
    text = CAL.read_text()
    head, rest = text.split("[accel]", 1)
    return (
        "[calibration]\n"
        + head
        + "[calibration.accel]"
        + rest.replace("[gyro]", "[calibration.gyro]").replace(
            "sensitivity = [5.0,", "sensitivity = [nan,", 1
        )
    )


# (name, config text or a callable making the file's bytes from tmp, field, reason)
CASES = [
    (
        "calibration not TOML",
        lambda tmp: f'calibration = "{w(tmp / "c.toml", "a = = b [")}"\n',
        "calibration",
        "not valid TOML",
    ),
    (
        "calibration a directory",
        lambda tmp: f'calibration = "{d(tmp / "cal")}"\n',
        "calibration",
        "a directory, not a TOML file",
    ),
    (
        "calibration not UTF-8",
        lambda tmp: f'calibration = "{w(tmp / "c.toml", LATIN1)}"\n',
        "calibration",
        "not UTF-8",
    ),
    (
        "calibration with nan",
        lambda tmp: nan_calibration(),
        "calibration.accel.sensitivity.0",
        "finite number",
    ),
    (
        "fake board's calibration missing",
        lambda tmp: f'[source]\nkind = "fake"\ncalibration = "{tmp / "nope.toml"}"\n',
        "source.calibration",
        "nope.toml: no such file",
    ),
    (
        "unknown source kind",
        '[source]\nkind = "serail"\nport = "/dev/ttyUSB0"\n',
        "source.kind",
        "unknown source kind 'serail'; known: can, fake, replay, serial, serial-ascii",
    ),
    ("a huge ring", "[daemon]\nring_seconds = 1e9\n", "daemon.ring_seconds", "less than"),
    (
        "a ring of too many frames",
        SERIAL + "rate_hz = 10000\n[daemon]\nring_seconds = 600\n",
        "daemon.ring_seconds",
        "6e+06 frames; at most 1,000,000",
    ),
    ("heading inf", "[navigation]\nheading = inf\n", "navigation.heading", "360"),
    ("height nan", "[navigation.origin]\nheight = nan\n", "navigation.origin.height", "finite"),
    ("height moved", "[navigation]\nheight = 40\n", "navigation.height", "moved"),
    (
        "a rate of 1e-9 Hz",
        '[source]\nkind = "fake"\nrate_hz = 1e-9\n',
        "source.rate_hz",
        "greater than or equal to 1",
    ),
    (
        "a rate of 1 MHz",
        SERIAL + "rate_hz = 1e6\n",
        "source.rate_hz",
        "less than or equal to 10000",
    ),
    (
        "a rate whose samples are all gaps",
        SERIAL + "rate_hz = 50\n",
        "navigation.max_gap",
        "at least 0.03 s",
    ),
    (
        "pos faster than the board",
        SERIAL + "rate_hz = 100\n[stream]\npos_rate_hz = 200\n",
        "stream.pos_rate_hz",
        "more than the board's 100 Hz",
    ),
    (
        "negative backoff",
        "[daemon]\nreopen_backoff = [-1, -2]\n",
        "daemon.reopen_backoff",
        "0.01 <= first <= longest <= 600",
    ),
    ("zero backoff", "[daemon]\nreopen_backoff = [0, 1]\n", "daemon.reopen_backoff", "0.01"),
    ("backoff backwards", "[daemon]\nreopen_backoff = [5, 1]\n", "daemon.reopen_backoff", "600"),
    ("reconnect at once", SERIAL + "reconnect_s = 0\n", "source.reconnect_s", "0.01"),
    ("status all the time", "[daemon]\nstatus_interval = 1e-9\n", "daemon.status_interval", "0.05"),
    ("debounce forever", "[button]\ndebounce_ms = inf\n", "button.debounce_ms", "finite"),
    (
        "recordings under a file",
        lambda tmp: f'[recording]\ndirectory = "{w(tmp / "f", "x")}/r"\n',
        "recording.directory",
        "is not a directory",
    ),
    (
        "3 channels for a 6-channel calibration",
        SERIAL + "nch = 3\n",
        "source.nch",
        "3 channels a frame, but the calibration reads channels [0, 1, 2, 3, 4, 5]",
    ),
    ("3 channels on the fake board", '[source]\nkind = "fake"\nnch = 3\n', "source.nch", "3"),
    (
        "laps on a serial board",
        SERIAL + "[daemon]\nlaps = 2\n",
        "daemon.laps",
        "only for the fake board",
    ),
    (
        "lap surveys on a serial board",
        SERIAL + "[daemon]\nlap_surveys = false\n",
        "daemon.lap_surveys",
        "only for the fake board",
    ),
    ("an empty port", '[source]\nkind = "serial"\nport = ""\n', "source.port", "empty"),
    ("a blank port", '[source]\nkind = "serial"\nport = "  "\n', "source.port", "empty"),
]


def w(path: Path, content) -> Path:
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return path


def d(path: Path) -> Path:
    path.mkdir()
    return path


def config(tmp: Path, text: str, recording: bool = True) -> Path:
    """``text`` with sockets of its own (the daemon must refuse before binding them)."""
    extra = (
        f'\n[stream]\nendpoints = ["tcp://127.0.0.1:{free_port()}"]\nipc = false\n'
        f'[control]\nendpoint = "tcp://127.0.0.1:{free_port()}"\n'
    )
    if recording and "[recording]" not in text:
        extra += f'[recording]\ndirectory = "{tmp / "rec"}"\n'
    if "[stream]" in text:
        text, extra = text.replace("[stream]\n", "[stream]\nipc = false\n"), ""
    if "[web]" not in text:  # the live page on a port of its own too
        extra += f"[web]\nport = {free_port()}\n"
    return w(tmp / "insd.toml", text + extra)


def insd(*args, cwd=ROOT) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    for k in ("NOTIFY_SOCKET", "STATE_DIRECTORY", "RUNTIME_DIRECTORY"):
        env.pop(k, None)
    return subprocess.Popen(
        [sys.executable, "-m", "daq.cli", "run", *args, "--no-status-line"],
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def refused(p: subprocess.Popen, field: str, reason: str) -> str:
    try:
        out, err = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        raise AssertionError(f"still running: it started instead of refusing\n{err}") from None
    assert p.returncode == 2, err
    assert "Traceback" not in err and "insd: invalid configuration" in err, err
    line = [ln.strip() for ln in err.splitlines() if ln.strip().startswith(field + ":")]
    assert line and reason in line[0], err
    assert "INFO" not in err, err  # nothing started
    return line[0]


@pytest.mark.parametrize("name,text,field,reason", CASES, ids=[c[0] for c in CASES])
def test_refused_by_check_and_at_start_naming_the_field(tmp_path, name, text, field, reason):
    text = text(tmp_path) if callable(text) else text
    cfg = config(tmp_path, text)
    procs = [insd("--check", "-c", str(cfg)), insd("-c", str(cfg))]  # both at once
    for p in procs:
        refused(p, field, reason)


def test_a_config_that_is_a_directory_or_not_utf8(tmp_path):
    (tmp_path / "cfg.toml").mkdir()
    w(tmp_path / "latin1.toml", "# caf\u00e9\n[stream]\npos_rate_hz = 50\n".encode("latin-1"))
    for path, says in (
        (tmp_path / "cfg.toml", "a directory, not a TOML file"),
        (tmp_path / "latin1.toml", "not UTF-8 (byte 5)"),
    ):
        for args in (("--check",), ()):
            p = insd(*args, "-c", str(path))
            _, err = p.communicate(timeout=60)
            assert p.returncode == 2 and says in err and "Traceback" not in err, err


def test_an_immutable_recording_directory_is_refused(tmp_path):
    """Unwritable even for root: an immutable directory (skipped where chattr cannot)."""
    rec = tmp_path / "rec"
    rec.mkdir()
    if shutil.which("chattr") is None or subprocess.run(["chattr", "+i", str(rec)]).returncode:
        pytest.skip("chattr +i is not possible here")
    try:
        cfg = config(tmp_path, f'[recording]\ndirectory = "{rec}"\n', recording=False)
        for p in (insd("--check", "-c", str(cfg)), insd("-c", str(cfg))):
            line = refused(p, "recording.directory", f"cannot write in {rec}")
            assert "not permitted" in line
    finally:
        subprocess.run(["chattr", "-i", str(rec)])
    assert list(rec.iterdir()) == []  # the check leaves nothing behind


def test_the_check_of_a_directory_to_be_made_leaves_nothing(tmp_path):
    cfg = config(tmp_path, f'[recording]\ndirectory = "{tmp_path / "a" / "b" / "rec"}"\n')
    p = insd("--check", "-c", str(cfg))
    _, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert not (tmp_path / "a").exists()


@pytest.mark.parametrize("example", ["can.toml", "gpio-nonstop.toml"])
def test_the_shipped_examples_pass_the_check_from_anywhere(tmp_path, example):
    """No /etc/insd needed: the nominal calibration from the package; run from another
    directory, with the recordings in a fresh state directory."""
    env_home = tmp_path / "home"
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "daq.cli",
            "run",
            "--check",
            "-c",
            str(ROOT / "config" / "examples" / example),
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=dict(
            os.environ,
            PYTHONPATH=str(ROOT),
            HOME=str(env_home),
            XDG_STATE_HOME=str(env_home / "state"),
        ),
    )
    out, err = p.communicate(timeout=60)
    assert p.returncode == 0, err


def test_a_snapshot_of_a_valid_config_is_valid():
    """A recording keeps model_dump() of the config, every field in it: it must validate
    again (replay does), whatever the source."""
    from daq.config import DaemonConfig, parse_config

    for text in ({"source": {"kind": "serial", "port": "/dev/ttyUSB0"}}, {}):
        cfg = parse_config(text)
        assert DaemonConfig.model_validate(cfg.model_dump(mode="json")) == cfg
