"""Who may talk to the daemon: CURVE on the sockets bound beyond loopback (keys from
``insd keys``), a non-loopback bind refused without it, ipc sockets 0660 for a group.
Real daemon processes, real ZeroMQ sockets: a client without the key gets nothing."""

from __future__ import annotations

import grp
import json
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zmq

from daq.client import Control, DaemonUnreachable
from daq.security import is_local, load_keypair, load_public
from tests.test_daq_e2e import free_port

ROOT = Path(__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
for _k in ("NOTIFY_SOCKET", "STATE_DIRECTORY", "RUNTIME_DIRECTORY", "CREDENTIALS_DIRECTORY"):
    ENV.pop(_k, None)


def insd(*args, env=None, **kw):
    return subprocess.run(
        [sys.executable, "-m", "daq.cli", *args],
        cwd=ROOT,
        env=env or ENV,
        capture_output=True,
        text=True,
        timeout=60,
        **kw,
    )


@pytest.fixture
def keys(tmp_path):
    d = tmp_path / "keys"
    r = insd("keys", "--dir", str(d))
    assert r.returncode == 0, r.stderr
    (d / "clients").mkdir()
    r = insd("keys", "tablet", "--client", "--dir", str(d))
    assert r.returncode == 0, r.stderr
    (d / "tablet.key").rename(d / "clients" / "tablet.key")
    return d


def test_insd_keys_writes_a_private_secret_and_prints_the_public_key(tmp_path):
    r = insd("keys", "--dir", str(tmp_path))
    assert r.returncode == 0, r.stderr
    key = r.stdout.strip()
    assert len(key) == 40 and load_public(tmp_path / "server.key") == key.encode()
    sec = tmp_path / "server.key_secret"
    assert stat.S_IMODE(sec.stat().st_mode) == 0o600
    assert stat.S_IMODE((tmp_path / "server.key").stat().st_mode) == 0o644
    assert load_keypair(sec)[0] == key.encode() and "curve_secret" in r.stderr
    again = insd("keys", "--dir", str(tmp_path))
    assert again.returncode == 2 and "exists" in again.stderr
    assert load_public(tmp_path / "server.key") == key.encode()  # untouched
    sec.chmod(0o644)
    forced = insd("keys", "--dir", str(tmp_path), "--force")
    assert forced.returncode == 0 and forced.stdout.strip() != key
    assert stat.S_IMODE(sec.stat().st_mode) == 0o600


def test_loopback_and_ipc_are_local_and_the_rest_is_not():
    local = [
        "tcp://127.0.0.1:5557",
        "tcp://localhost:1",
        "tcp://[::1]:1",
        "tcp://127.0.0.2:1",
        "ipc:///run/insd/stream.sock",
    ]
    wide = [
        "tcp://0.0.0.0:5559",
        "tcp://*:1",
        "tcp://eth0:1",
        "tcp://192.168.1.20:1",
        "tcp://[::]:1",
        "pgm://eth0;239.192.1.1:5555",
    ]
    assert all(map(is_local, local)) and not any(map(is_local, wide))


def check(tmp_path, text) -> subprocess.CompletedProcess:
    cfg = tmp_path / "c.toml"
    cfg.write_text(text + f'\n[recording]\ndirectory = "{tmp_path / "rec"}"\n')
    return insd("run", "--check", "-c", str(cfg))


def test_a_bind_beyond_loopback_needs_curve_or_insecure_written_in(tmp_path, keys):
    wide = '[stream]\nendpoints = ["tcp://0.0.0.0:5559"]\n'
    r = check(tmp_path, wide)
    assert r.returncode == 2
    assert "stream.endpoints: tcp://0.0.0.0:5559 is not on loopback" in r.stderr
    assert "security.curve_secret" in r.stderr and "security.insecure = true" in r.stderr
    assert check(tmp_path, wide + "[security]\ninsecure = true\n").returncode == 0
    sec = f'[security]\ncurve_secret = "{keys / "server.key_secret"}"\n'
    assert check(tmp_path, wide + sec).returncode == 0
    ctl = '[control]\nendpoint = "tcp://0.0.0.0:5560"\n'
    r = check(tmp_path, ctl)
    assert r.returncode == 2
    assert "control.endpoint: tcp://0.0.0.0:5560 is not on localhost" in r.stderr
    r = check(tmp_path, ctl + sec)
    assert r.returncode == 2 and "security.curve_clients" in r.stderr  # marks need a list
    r = check(tmp_path, ctl + sec + f'curve_clients = "{keys / "clients"}"\n')
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize(
    "problem", ["mode", "missing", "public only", "not a key", "no clients", "group"]
)
def test_unusable_keys_are_refused_naming_the_field(tmp_path, keys, problem):
    secret = keys / "server.key_secret"
    clients = keys / "clients"
    group = ""
    if problem == "mode":
        secret.chmod(0o640)
    elif problem == "missing":
        secret = keys / "nope.key_secret"
    elif problem == "public only":
        secret = keys / "server.key"
    elif problem == "not a key":
        secret = keys / "garbage"
        secret.write_text('public-key = "not z85 at all"\n')
        secret.chmod(0o600)
    elif problem == "no clients":
        clients = keys / "empty"
        clients.mkdir()
    else:
        group = 'ipc_group = "no-such-group-insd"\n'
    r = check(
        tmp_path,
        '[stream]\nendpoints = ["tcp://0.0.0.0:5559"]\n'
        f'[security]\ncurve_secret = "{secret}"\ncurve_clients = "{clients}"\n' + group,
    )
    field = {"no clients": "curve_clients", "group": "ipc_group"}.get(problem, "curve_secret")
    says = {
        "mode": "chmod 600",
        "missing": "file not found",
        "public only": "no secret key",
        "not a key": "Z85",
        "no clients": "no client public key",
        "group": "no group 'no-such-group-insd'",
    }[problem]
    assert r.returncode == 2, r.stderr
    line = next(ln for ln in r.stderr.splitlines() if ln.strip().startswith(f"security.{field}:"))
    assert says in line, r.stderr


class Running:
    def __init__(self, tmp_path, text, env=None):
        self.plain = f"tcp://127.0.0.1:{free_port()}"
        self.wide_port, self.ctl_port = free_port(), free_port()
        cfg = tmp_path / "d.toml"
        cfg.write_text(
            text.format(plain=self.plain, wide=self.wide_port, ctl=self.ctl_port)
            + f'\n[recording]\ndirectory = "{tmp_path / "rec"}"\n'
            '[source]\nkind = "fake"\n[button]\nsource = "none"\n'
            + ("" if "[web]" in text else f"[web]\nport = {free_port()}\n")
        )
        # appending: the daemon shares this file's offset, and output()'s seek(0) would
        # otherwise put its next line over the log's first ones
        self.log = open(tmp_path / "daemon.log", "a+")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "daq.cli", "run", "-c", str(cfg), "--no-status-line"],
            cwd=ROOT,
            env=env or ENV,
            stdout=self.log,
            stderr=subprocess.STDOUT,
        )
        self.ctx = zmq.Context()

    def sub(self, endpoint, server_key=None, keypair=None, seconds=4.0) -> list:
        s = self.ctx.socket(zmq.SUB)
        s.setsockopt(zmq.LINGER, 0)
        s.setsockopt(zmq.SUBSCRIBE, b"")
        if server_key is not None:
            from daq.security import connect_curve

            connect_curve(s, server_key, keypair)
        s.connect(endpoint)
        got, end = [], time.monotonic() + seconds
        while time.monotonic() < end and len(got) < 5:
            if s.poll(100):
                got.append(s.recv_multipart())
        s.close()
        return got

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def wait_streaming(self):
        end = time.monotonic() + 60
        while time.monotonic() < end:
            assert self.proc.poll() is None, self.output()
            if self.sub(self.plain, seconds=0.5):
                return
        raise AssertionError(self.output())

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(5)
        self.ctx.term()
        self.log.close()


CURVED = """
[stream]
endpoints = ["{plain}", "tcp://0.0.0.0:{wide}"]
ipc = false
[control]
endpoint = "tcp://0.0.0.0:{ctl}"
[security]
curve_secret = "%s"
curve_clients = "%s"
"""


@pytest.mark.timeout(300)
def test_only_a_client_with_the_keys_gets_the_stream_and_control(tmp_path, keys):
    d = Running(tmp_path, CURVED % (keys / "server.key_secret", keys / "clients"))
    try:
        d.wait_streaming()
        srv = load_public(keys / "server.key")
        tablet = load_keypair(keys / "tablet.key_secret")
        wide = f"tcp://127.0.0.1:{d.wide_port}"
        ctl = f"tcp://127.0.0.1:{d.ctl_port}"
        assert srv.decode() in d.output()  # the public key is logged for the clients
        # the page's server is a local client without keys: not with control beyond
        assert "no web page: the page's server reads the stream" in d.output()
        # with the daemon's public key and a listed keypair: the stream and control
        got = d.sub(wide, srv, tablet)
        assert got and json.loads(got[-1][1])["schema"].startswith("insd.")
        st = Control(ctl, timeout=5, context=d.ctx, server_key=srv, keypair=tablet).status()
        assert st["ok"] and st["device"] == "streaming"
        # without CURVE, with a wrong server key, or as a client not listed: nothing
        stranger = tuple(zmq.curve_keypair())
        wrong = zmq.curve_keypair()[0]
        assert d.sub(wide) == [] and d.sub(wide, srv, stranger) == []
        assert d.sub(wide, wrong, tablet) == []
        for kw in (
            {},
            {"server_key": srv, "keypair": stranger},
            {"server_key": wrong, "keypair": tablet},
        ):
            with pytest.raises(DaemonUnreachable):
                Control(ctl, timeout=2, context=d.ctx, **kw).mark("go")
        assert (
            Control(ctl, timeout=5, context=d.ctx, server_key=srv, keypair=tablet).status()["marks"]
            == 0
        )  # no mark got through
        # the loopback endpoint stays plain for the local tools
        assert d.sub(d.plain)
        # and the command line takes the keys too
        base = ["status", "-e", ctl, "--timeout", "3"]
        r = insd(
            *base,
            "--server-key",
            str(keys / "server.key"),
            "--key",
            str(keys / "tablet.key_secret"),
        )
        assert r.returncode == 0 and "streaming" in r.stdout, r.stderr
        assert insd(*base).returncode == 3
        r = insd(
            "subscribe",
            "-e",
            wide,
            "-n",
            "1",
            "--timeout",
            "5",
            "--server-key",
            srv.decode(),
            "--key",
            str(keys / "tablet.key_secret"),
        )
        assert r.returncode == 0 and json.loads(r.stdout)["topic"], r.stderr
    finally:
        d.stop()


@pytest.mark.timeout(300)
def test_insecure_serves_the_network_plain_and_says_so(tmp_path):
    d = Running(
        tmp_path,
        '[stream]\nendpoints = ["{plain}", "tcp://0.0.0.0:{wide}"]\n'
        'ipc = false\n[control]\nendpoint = "tcp://127.0.0.1:{ctl}"\n'
        "[security]\ninsecure = true\n",
    )
    try:
        d.wait_streaming()
        assert d.sub(f"tcp://127.0.0.1:{d.wide_port}")
        assert "WITHOUT CURVE" in d.output()
    finally:
        d.stop()


@pytest.mark.timeout(300)
def test_ipc_sockets_are_0660_for_the_configured_group(tmp_path):
    other = next((g for g in grp.getgrall() if g.gr_gid != os.getgid()), None)
    if other is None:
        pytest.skip("no second group on this machine")
    run = tmp_path / "run"
    run.mkdir()
    env = dict(ENV, RUNTIME_DIRECTORY=str(run))
    d = Running(
        tmp_path,
        '[stream]\nendpoints = ["{plain}"]\nipc = true\n'
        f'[control]\nendpoint = "ipc://{run}/control.sock"\n'
        f'[security]\nipc_group = "{other.gr_name}"\n',
        env=env,
    )
    try:
        d.wait_streaming()
        for name in ("stream.sock", "control.sock"):
            st = (run / name).stat()
            assert stat.S_ISSOCK(st.st_mode) and stat.S_IMODE(st.st_mode) == 0o660, name
            assert st.st_gid == other.gr_gid, name
        assert d.sub(f"ipc://{run}/stream.sock")
        assert Control(f"ipc://{run}/control.sock", timeout=5, context=d.ctx).status()["ok"]
    finally:
        d.stop()


def test_the_page_asked_for_with_control_beyond_loopback_is_refused(tmp_path, keys):
    text = CURVED % (keys / "server.key_secret", keys / "clients")
    text = text.format(plain="tcp://127.0.0.1:5557", wide=5559, ctl=5558)
    r = check(tmp_path, text + "[web]\nenabled = true\n")
    assert r.returncode == 2, r.stderr
    line = next(ln for ln in r.stderr.splitlines() if ln.strip().startswith("web.enabled:"))
    assert "control.endpoint tcp://0.0.0.0:5558 speaks CURVE" in line, r.stderr
    assert check(tmp_path, text + "[web]\nenabled = false\n").returncode == 0


@pytest.mark.timeout(300)
def test_with_curve_beyond_loopback_the_page_reads_the_plain_endpoint(tmp_path, keys):
    import httpx

    web = free_port()
    d = Running(
        tmp_path,
        CURVED.replace('"tcp://0.0.0.0:{ctl}"', '"tcp://127.0.0.1:{ctl}"')
        % (keys / "server.key_secret", keys / "clients")
        + f"[web]\nport = {web}\n",
    )
    try:
        d.wait_streaming()
        end = time.monotonic() + 30
        while time.monotonic() < end:
            try:
                if httpx.get(f"http://127.0.0.1:{web}/api/track").json()["pos"]:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        else:
            raise AssertionError(d.output())
        assert httpx.get(f"http://127.0.0.1:{web}/api/status").json()["ok"]
    finally:
        d.stop()


def test_nmea_beyond_loopback_needs_allow_remote_or_insecure_written_in(tmp_path, caplog):
    """NMEA has no authentication (CURVE is ZeroMQ's): on 0.0.0.0 it passed --check where
    the stream there was refused. Now it is refused the same way unless asked for, and
    a recording made before that replays as it was served."""
    from daq.config import DaemonConfig, parse_config, upgrade
    from daq.daemon.nmeaserver import NmeaServer

    wide = '[nmea]\nendpoint = "tcp://0.0.0.0:10110"\n'
    r = check(tmp_path, wide)
    assert r.returncode == 2, r.stderr
    line = next(ln for ln in r.stderr.splitlines() if "nmea.endpoint:" in ln)
    assert "tcp://0.0.0.0:10110 is not on loopback: NMEA has no authentication" in line
    assert "nmea.allow_remote = true" in line and "security.insecure = true" in line
    assert check(tmp_path, wide + "allow_remote = true\n").returncode == 0
    assert check(tmp_path, wide + "[security]\ninsecure = true\n").returncode == 0
    assert check(tmp_path, wide + "enabled = false\n").returncode == 0  # not served
    assert check(tmp_path, '[nmea]\nendpoint = "tcp://127.0.0.1:10110"\n').returncode == 0
    # a snapshot from before the field: it was served so, it replays so
    old = parse_config({"nmea": {"endpoint": "tcp://0.0.0.0:10110", "allow_remote": True}})
    snap = old.snapshot()
    del snap["nmea"]["allow_remote"]
    assert DaemonConfig.model_validate(upgrade(snap)).nmea.allow_remote
    # and served so, the daemon's log says what it means
    with caplog.at_level("WARNING", logger="insd"), NmeaServer("tcp://0.0.0.0:0"):
        pass
    assert "beyond loopback: it has no authentication" in caplog.text


@pytest.mark.parametrize(
    "section, field",
    [
        ('[stream]\nendpoints = ["tcp://127.0.0.1:99999"]\n', "stream.endpoints"),
        ('[stream]\nendpoints = ["tcp://127.0.0.1:5557", "tcp://127.0.0.1"]\n', "stream.endpoints"),
        ('[control]\nendpoint = "tcp://127.0.0.1:70000"\n', "control.endpoint"),
        ('[control]\nendpoint = "tcp://127.0.0.1:port"\n', "control.endpoint"),
    ],
)
def test_a_port_zeromq_cannot_bind_is_refused_by_check_naming_the_field(tmp_path, section, field):
    """tcp://127.0.0.1:99999 passed --check (exit 0) and stopped the daemon at start
    (exit 1): the port is checked with the config."""
    r = check(tmp_path, section)
    assert r.returncode == 2, r.stderr
    line = next(ln for ln in r.stderr.splitlines() if ln.strip().startswith(f"{field}:"))
    assert "0..65535" in line or "needs its port" in line, r.stderr
    assert (
        check(
            tmp_path,
            '[stream]\nendpoints = ["tcp://127.0.0.1:*", "tcp://[::1]:5557"]\n'
            '[control]\nendpoint = "tcp://127.0.0.1:0"\n',
        ).returncode
        == 0
    )
