"""Interim fake board for the daemon: the simulated trailer as wire bytes on a pty.

Until ``hal/fake.py`` (the hal's fake backend) is in, ``insd run`` with the fake
source uses this: ``hal.sim.simulate`` gives the SI samples of a lap, the inverse
calibration turns them into counts, the stop/go button is a 100 ms press on
``din`` bit 0 at each of the simulation's marks, and the frames are encoded with
hal's binary (or ASCII) protocol and written to the master side of a
:class:`hal.pty.PtyPair`. The daemon reads the slave side with hal's serial source,
the same decoder a real board goes through. Lap after lap, the counter runs on.

Pace: ``realtime`` writes at 500 Hz; ``fast`` at ``FAST_FACTOR`` times that.
Faults: ``vanish_at`` (simulated time in the first lap) unplugs the pty for
``vanish_for`` s (wall clock) while the board keeps counting.
"""

from __future__ import annotations

import os
import tempfile
import threading
import time

import numpy as np

from hal.calibration import Calibration
from hal.config import FakeSourceConfig
from hal.protocol_ascii import encode_lines
from hal.protocol_binary import encode_frames
from hal.pty import PtyPair

FAST_FACTOR = 50.0
PRESS_S = 0.1


class FakeBoard:
    """Writes laps of the simulated survey to a pty; ``path`` is the host side."""

    def __init__(
        self,
        config: FakeSourceConfig,
        calibration: Calibration | None = None,
        link: str | None = None,
    ):
        from hal.sim import simulate

        if config.transport not in ("serial", "serial-ascii"):
            raise ValueError(
                f"source.transport: {config.transport!r} needs hal/fake.py (serial only here)"
            )
        self.config = config
        self.cal = calibration or Calibration.load(config.calibration)
        run = simulate(route=config.route, speed=config.speed, interval=config.interval,
                       stay=config.stay, gyro=config.gyro, seed=config.seed,
                       rate=config.rate_hz)  # fmt: skip
        self.rate = config.rate_hz
        self.counts = self.cal.to_counts(run.samples[:, 1:7], config.nch)
        self.lap_samples = run.samples.shape[0]
        self.marks = list(run.marks)
        self.din = np.zeros(self.lap_samples, np.uint16)
        press = int(round(PRESS_S * self.rate))
        for _kind, t in run.marks:
            i = int(np.ceil(t * self.rate - 1e-9))
            self.din[i : i + press] |= 1
        self.encode = encode_frames if config.transport == "serial" else encode_lines
        self._dir = None if link else tempfile.mkdtemp(prefix="insd-fake-")
        self.pty = PtyPair(link=link or os.path.join(self._dir, "ttyFAKE0"))
        self.path = self.pty.path
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-board", daemon=True)
        self.pace = FAST_FACTOR if config.pace == "fast" else 1.0

    def start(self) -> FakeBoard:
        self._thread.start()
        return self

    def frames(self, c0: int, c1: int):
        """Counter, din and counts of samples ``c0..c1-1`` (laps repeat)."""
        c = np.arange(c0, c1)
        i = c % self.lap_samples
        return c, self.din[i], self.counts[i]

    def _lap_bytes(self, lap: int) -> tuple[bytes, np.ndarray]:
        """The wire bytes of lap ``lap`` and the byte offset of each frame (encoded once
        per lap, so the 500 Hz writer only slices)."""
        c0 = lap * self.lap_samples
        if self.encode is encode_frames:
            data = self.encode(*self.frames(c0, c0 + self.lap_samples))
            L = len(data) // self.lap_samples
            offs = np.arange(self.lap_samples + 1) * L
        else:
            parts = [self.encode(*self.frames(c, c + 1)) for c in range(c0, c0 + self.lap_samples)]
            offs = np.concatenate(([0], np.cumsum([len(p) for p in parts])))
            data = b"".join(parts)
        return data, offs

    def _run(self) -> None:
        f = self.config.faults
        vanish_at = None if f.vanish_at is None else int(f.vanish_at * self.rate)
        n = self.lap_samples
        lap, (data, offs) = 0, self._lap_bytes(0)
        view = memoryview(data)
        t0 = time.monotonic()
        c = 0
        while not self._stop.is_set():
            due = int((time.monotonic() - t0) * self.rate * self.pace)
            if vanish_at is not None and due >= vanish_at:
                self.pty.vanish()
                self._stop.wait(f.vanish_for)
                self.pty.reappear()
                c = int((time.monotonic() - t0) * self.rate * self.pace)  # frames lost
                vanish_at = None
                continue
            if due > c:
                due = min(due, c + 2000)
                while c < due:
                    if c // n != lap:
                        lap = c // n
                        data, offs = self._lap_bytes(lap)
                        view = memoryview(data)
                    hi = min(due, (lap + 1) * n)
                    self.pty.write(view[offs[c - lap * n] : offs[hi - lap * n]], timeout=0.5)
                    self.sent += hi - c
                    c = hi
            self._stop.wait(0.004 if self.pace == 1.0 else 0.002)

    def wait(self) -> None:
        while self._thread.is_alive():
            self._thread.join(0.5)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        self.pty.close()
        if self._dir:
            try:
                os.rmdir(self._dir)
            except OSError:
                pass


def main(argv=None) -> int:
    """``python -m daq.fakeboard --link PATH [--fast]``: serve the fake board on a pty
    behind the symlink PATH until SIGTERM (a board in its own process, for benchmarks
    and for pointing a ``kind = "serial"`` config at)."""
    import argparse
    import signal

    ap = argparse.ArgumentParser(prog="python -m daq.fakeboard")
    ap.add_argument("--link", required=True, help="symlink to the pty's host side")
    ap.add_argument("--fast", action="store_true")
    ap.add_argument("--ascii", action="store_true", help="the $IMU line protocol")
    a = ap.parse_args(argv)
    cfg = FakeSourceConfig(pace="fast" if a.fast else "realtime",
                           transport="serial-ascii" if a.ascii else "serial")  # fmt: skip
    board = FakeBoard(cfg, link=a.link)
    signal.signal(signal.SIGTERM, lambda *_: board._stop.set())
    board.start()
    try:
        board.wait()
    except KeyboardInterrupt:
        pass
    board.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
