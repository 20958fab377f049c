"""Why a device does not open, said at open and at every failed reopen (``last_error``).

Real parts: pseudo-terminals, another process holding the port's lock, a child that
drops root to open a device it may not, SLCAN adapters on a pty that vanish."""

from __future__ import annotations

import fcntl
import os
import subprocess
import sys
import termios
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from hal.can_source import encode_can
from hal.frames import FrameBlock
from hal.protocol_binary import encode_frames
from hal.pty import PtyPair
from hal.slcan import SlcanAdapter
from hal.source import SourceError, make_source, open_source

HERE = str(Path(__file__).resolve().parents[1])
NOBODY = 65534


def open_error(cfg) -> tuple[str, str]:
    """The SourceError of opening ``cfg``, and the source's last_error after it."""
    src = make_source(cfg)
    with pytest.raises(SourceError) as e:
        src.open()
    return str(e.value), src.last_error


def locker(path) -> subprocess.Popen:
    """Another process holding ``path`` open with an exclusive flock (as a second insd,
    or any program opening the port with pyserial's exclusive=True, does)."""
    code = """
        import fcntl, os, sys
        fd = os.open(sys.argv[1], os.O_RDWR | os.O_NOCTTY)
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        print("locked", flush=True)
        sys.stdin.readline()
    """
    p = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code), str(path)],
        cwd=HERE,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    assert p.stdout.readline().strip() == "locked"
    return p


def in_child_as_nobody(fn) -> str:
    """Run ``fn()`` (returns a string) in a forked child without root; its result."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: no imports from here on, only what is loaded
        try:
            os.close(r)
            os.setgroups([])
            os.setgid(NOBODY)
            os.setuid(NOBODY)
            out = fn()
        except BaseException as e:  # noqa: BLE001 - report anything to the parent
            out = f"child failed: {type(e).__name__}: {e}"
        os.write(w, out.encode())
        os._exit(0)
    os.close(w)
    chunks = []
    while chunk := os.read(r, 4096):
        chunks.append(chunk)
    os.close(r)
    os.waitpid(pid, 0)
    return b"".join(chunks).decode()


def test_a_missing_port_says_no_such_device(tmp_path):
    path = tmp_path / "usb-insd_ADC6-if00-port0"
    err, last = open_error({"kind": "serial", "port": str(path)})
    assert str(path) in err and "no such device" in err
    assert last == err


def test_a_port_locked_by_another_process_says_busy_and_who(tmp_path):
    with PtyPair() as pty:
        holder = locker(pty.path)
        try:
            err, last = open_error({"kind": "serial", "port": pty.path})
        finally:
            holder.kill()
            holder.wait()
    assert pty.path in err and "busy: used by another process (locked" in err
    assert f"pid {holder.pid}" in err and last == err


def test_a_port_opened_exclusively_by_another_fd_says_busy():
    """TIOCEXCL (what some terminal programs set): a non-root opener gets EBUSY."""
    with PtyPair() as pty:
        os.chmod(pty.slave_name, 0o666)  # so that only the exclusive mode stands in the way
        fd = os.open(pty.path, os.O_RDWR | os.O_NOCTTY)
        fcntl.ioctl(fd, termios.TIOCEXCL)
        try:

            def attempt():
                src = make_source({"kind": "serial", "port": pty.path, "exclusive": False})
                try:
                    src.open()
                    src.close()
                    return "opened"
                except SourceError as e:
                    return str(e)

            err = in_child_as_nobody(attempt) if os.geteuid() == 0 else attempt()
        finally:
            os.close(fd)
    assert pty.path in err and "busy: used by another process" in err, err


def test_permission_denied_names_the_group():
    with PtyPair() as pty:
        os.chmod(pty.slave_name, 0o660)
        if os.geteuid() != 0:
            os.chmod(pty.slave_name, 0o000)

        def attempt():
            try:
                open_source({"kind": "serial", "port": pty.path}).close()
                return "opened"
            except SourceError as e:
                return str(e)

        err = in_child_as_nobody(attempt) if os.geteuid() == 0 else attempt()
    assert pty.path in err and "permission denied: add the user to group" in err, err


def test_a_file_that_is_no_serial_device_says_so(tmp_path):
    f = tmp_path / "ttyUSB0"
    f.write_bytes(b"")
    err, _ = open_error({"kind": "serial", "port": str(f)})
    assert "not a serial device" in err
    err, _ = open_error({"kind": "serial", "port": str(tmp_path)})
    assert "not a serial device" in err


def read_until(src, cond, timeout=5.0):
    got, deadline = [], time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        got.append(src.read(1000, timeout=0.05))
    assert cond(), src.last_error
    return FrameBlock.concat(got)


def test_every_failed_reopen_says_why_and_a_good_one_clears_it(tmp_path):
    link = str(tmp_path / "usb-insd_ADC6_0001-if00-port0")
    pty = PtyPair(link=link)
    src = open_source({"kind": "serial", "port": link, "reconnect_s": 0.05})
    holder = None
    try:
        assert src.last_error == ""
        rng = np.random.default_rng(0)
        x = rng.integers(-(1 << 23), 1 << 23, (40, 6))
        pty.write(encode_frames(np.arange(20), np.zeros(20), x[:20]))
        read_until(src, lambda: src.health()["frames"] == 20)
        pty.vanish()
        read_until(src, lambda: "no such device" in src.last_error)
        assert link in src.last_error
        pty.reappear()
        holder = locker(link)  # back, but somebody else has it
        read_until(src, lambda: "busy" in src.last_error)
        assert f"locked by pid {holder.pid}" in src.last_error
        assert src.health()["reconnects"] == 0
        holder.kill()
        holder.wait()
        read_until(src, lambda: src.health()["reconnects"] == 1)
        assert src.last_error == ""
        pty.write(encode_frames(np.arange(20, 40), np.zeros(20), x[20:]))
        blk = read_until(src, lambda: src.health()["frames"] == 40)
        assert np.array_equal(blk.counts, x[20:])
    finally:
        if holder is not None:
            holder.kill()
            holder.wait()
        src.close()
        pty.close()


def test_can_slcan_missing_adapter_says_no_such_device(tmp_path):
    path = tmp_path / "usb-CANable-if00"
    err, last = open_error({"kind": "can", "interface": "slcan", "channel": str(path)})
    assert f"CAN slcan:{path}" in err and "no such device" in err and last == err


def test_can_slcan_unplugged_is_reopened_with_each_failure_said(tmp_path):
    link = str(tmp_path / "usb-CANable-if00")
    pty = PtyPair(link=link)
    adapter = SlcanAdapter(pty)
    src = open_source({"kind": "can", "interface": "slcan", "channel": link, "bitrate": 500000})
    src.reconnect_s = 0.05
    try:
        rng = np.random.default_rng(1)
        x = rng.integers(-(1 << 15), 1 << 15, (40, 6)) << 8
        assert adapter.is_open.wait(2.0)
        adapter.send(encode_can(np.arange(20), np.zeros(20), x[:20]))
        read_until(src, lambda: src.health()["frames"] == 20)
        pty.vanish()
        read_until(src, lambda: "no such device" in src.last_error)
        h = src.health()
        assert h["read_errors"] >= 3 and h["reconnects"] == 0
        adapter.is_open.clear()
        pty.reappear()
        read_until(src, lambda: src.health()["reconnects"] == 1)
        assert src.last_error == ""
        assert adapter.is_open.wait(2.0)
        adapter.send(encode_can(np.arange(20, 40), np.zeros(20), x[20:]))
        blk = read_until(src, lambda: src.health()["frames"] == 40)
        assert np.array_equal(blk.counts, x[20:]) and np.array_equal(blk.counter, np.arange(20, 40))
    finally:
        src.close()
        adapter.close()
        pty.close()
