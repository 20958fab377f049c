"""A board on a pseudo-terminal that keeps sampling in real time and takes faults on demand.

``ChaosBoard`` serves the fake board's frames (hal.fake.FakeBoard: the simulated trailer,
the exact wire bytes of a real board) behind a stable symlink, like a USB adapter under
/dev/serial/by-id, at the board's rate. Unlike ``FakeBoard.serve_pty`` the board's own
clock never pauses: what cannot be sent (the link away, the board rebooting) is lost, as
on a real trailer. Faults are injected by another thread with :meth:`inject` and applied
by the writer at its next chunk; :attr:`log` records each with the sample index it hit.

Faults (``kind``, ``arg``):

- ``garbage``: ``arg`` random bytes between two frames (with the first frames sent once
  the board is back, if it is down);
- ``bitflip``: one bit of one frame flipped (the CRC drops it: one frame lost);
- ``drop``: the next ``arg`` frames never sent (a counter gap);
- ``jump``: the raw counter jumps forward by ``arg`` (a gap of that many samples);
- ``restart``: the board is down ``arg`` s, then counts from 0 again;
- ``vanish``: the device is unplugged for ``arg`` s (the pty and its link go away, the
  frames of that time are lost) and plugged back in on a new pty behind the same link.

``t_daemon(i)`` is where board sample ``i`` lands on the daemon's timebase (s): the
widened counter moves with jumps and keeps a restart's downtime (by host time).
"""

from __future__ import annotations

import queue
import threading
import time

import numpy as np

from hal.fake import FakeBoard
from hal.protocol_binary import encode_frames
from hal.pty import PtyPair

M32 = 1 << 32


class ChaosBoard:
    def __init__(self, link: str, scenario=None, seed: int = 0, chunk_s: float = 0.01):
        from hal.sim import Scenario

        self.board = FakeBoard.from_sim(scenario=scenario or Scenario())
        self.rate = self.board.rate_hz
        self.n = len(self.board.counter)
        self.link = link
        self.pty = PtyPair(link=link)
        self.rng = np.random.default_rng(seed)
        self.chunk_s = chunk_s
        self.i = 0  # next board sample (the board's own clock)
        self.raw_offset = 0  # raw counter = counter[i] + raw_offset (mod 2^32)
        self.daemon_offset = 0  # the daemon's widened counter = counter[i] + this
        self.log: list[dict] = []  # every fault applied: kind, arg, i (board sample)
        self._faults: queue.SimpleQueue = queue.SimpleQueue()
        self._reboot_until = 0.0  # the board is down (restarting) until then
        self._unplug_until = 0.0  # the link is away until then
        self._rebooted = False
        self._drop = 0
        self._up_since: float | None = None  # monotonic time the link last came up
        self._pre = b""  # bytes due before the next frames sent (garbage while down waits)
        self.stop = threading.Event()
        self.started = threading.Event()
        self.thread = threading.Thread(target=self._run, name="chaos-board", daemon=True)

    # ---------------------------------------------------------------- control
    def start(self) -> ChaosBoard:
        self.thread.start()
        return self

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.pty.close()

    def inject(self, kind: str, arg=None) -> None:
        if kind in ("restart", "vanish"):
            self._up_since = None  # down from now on for the injector (up_for), not later
        self._faults.put((kind, arg))

    @property
    def done(self) -> bool:
        return self.i >= self.n

    @property
    def up_for(self) -> float:
        """How long the board has been up and its link plugged in, s (0 while down)."""
        return 0.0 if self._up_since is None else time.monotonic() - self._up_since

    def t_daemon(self, i: int, offset: int | None = None) -> float:
        return (
            int(self.board.counter[min(i, self.n - 1)])
            + (self.daemon_offset if offset is None else offset)
        ) / self.rate

    def marks(self) -> list[tuple[str, int]]:
        """The board's button presses: (kind, board sample index)."""
        return [(k, i) for (k, _), i in zip(self.board.marks, self.board.mark_index, strict=True)]

    # ---------------------------------------------------------------- the writer
    def _apply(self, kind: str, arg, now: float) -> bytes:
        """Start fault ``kind``; returns bytes to send before the next frames."""
        entry = {"kind": kind, "arg": arg, "i": self.i, "daemon_offset": self.daemon_offset}
        self.log.append(entry)
        if kind == "garbage":
            return self.rng.integers(0, 256, int(arg or 32)).astype(np.uint8).tobytes()
        if kind == "drop":
            self._drop += int(arg or 10)
        elif kind == "jump":
            self.raw_offset += int(arg)
            self.daemon_offset += int(arg)
        elif kind == "restart":
            self._reboot_until = max(self._reboot_until, now + float(arg))
        elif kind == "vanish":
            if not self._unplug_until:
                self.pty.vanish()
            self._unplug_until = max(self._unplug_until, now + float(arg))
        elif kind != "bitflip":
            raise ValueError(f"unknown fault {kind!r}")
        return b""

    def _run(self) -> None:
        b = self.board
        t0 = self._up_since = time.monotonic()
        self.started.set()
        flip = False
        while not self.stop.is_set() and self.i < self.n:
            now = time.monotonic()
            due = min(self.n, int((now - t0) * self.rate))
            if due <= self.i:
                self.stop.wait(self.chunk_s)
                continue
            while not self._faults.empty():
                kind, arg = self._faults.get()
                self._pre += self._apply(kind, arg, now)
                flip |= kind == "bitflip"
            a, self.i = self.i, due
            if self._reboot_until and now >= self._reboot_until:
                self._reboot_until, self._rebooted = 0.0, True
            if self._unplug_until and now >= self._unplug_until:
                self._unplug_until = 0.0
                self.pty.reappear()
            if self._reboot_until or self._unplug_until:
                self._up_since = None
                continue  # down or unplugged: these samples are lost
            if self._up_since is None:
                self._up_since = now
            if self._rebooted:  # the board boots again and counts from 0
                self.raw_offset, self._rebooted = -int(b.counter[a]), False
            if self._drop:
                k = min(self._drop, due - a)
                self._drop -= k
                a += k
                if a >= due:
                    continue
            raw = (b.counter[a:due] + self.raw_offset) % M32
            data = bytearray(encode_frames(raw, b.din[a:due], b.counts[a:due]))
            if flip:
                flip = False
                data[int(self.rng.integers(len(data)))] ^= 1 << int(self.rng.integers(8))
            pre, self._pre = self._pre, b""
            self.pty.write(pre + bytes(data), timeout=0.05)
