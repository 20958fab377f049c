"""The fake board: the simulated trailer as exactly the bytes a real board sends.

:class:`FakeBoard` turns a simulated run (``hal.sim.simulate``: (n, 7) samples t, f_xyz
m/s^2, w_xyz rad/s, and the true stop/go moments) into frames through the *inverse*
of a calibration (so decode + calibrate gives the samples back to ADC resolution),
puts the stop/go button on the board's digital input 0 (a 0.2 s press at each mark,
for a toggle push button) or as GPIO edge events, and serves them

- as binary v1 or ASCII lines on a pseudo-terminal (:meth:`serve_pty`),
- as CAN frames on a python-can bus, e.g. ``virtual`` (:meth:`serve_can`), or through
  an SLCAN adapter on a pty (:meth:`serve_slcan`),

paced in real time or as fast as the reader takes them, with faults on request.
:class:`FakeSource` (``kind = "fake"``) wires a board to the real decoder.
"""

from __future__ import annotations

import itertools
import math
import os
import shutil
import tempfile
import threading
import time

import numpy as np

from hal.calibration import Calibration
from hal.config import FakeSourceConfig, FaultConfig
from hal.frames import DEFAULT_RATE_HZ, FrameBlock
from hal.protocol_ascii import encode_lines
from hal.protocol_binary import encode_frames
from hal.pty import PtyPair
from hal.source import DelegatingSource, Source, make_source

PRESS_S = 0.2  # how long the fake operator holds the push button
_ids = itertools.count()


class FakeBoard:
    """Frames of a simulated run; ``counter``, ``din``, ``counts`` are the truth."""

    def __init__(
        self,
        samples: np.ndarray,
        marks: list[tuple[str, float]] = (),
        calibration: Calibration | None = None,
        rate_hz: float = DEFAULT_RATE_HZ,
        button: str = "din",
        faults: FaultConfig = FaultConfig(),  # noqa: B008 - frozen model
        counter_start: int = 0,
    ):
        self.samples = np.asarray(samples, dtype=np.float64)
        self.marks = list(marks)
        self.cal = calibration or Calibration.load()
        self.rate_hz = rate_hz
        self.button = button
        self.faults = faults
        n = len(self.samples)
        self.counter = counter_start + np.arange(n, dtype=np.int64)
        self.counts = self.cal.to_counts(self.samples[:, 1:7])
        self.din = np.zeros(n, dtype=np.uint16)
        t0 = self.samples[0, 0] if n else 0.0
        self.mark_index = []  # sample on which each mark's press begins
        for _, t in self.marks:
            i = int(math.ceil((t - t0) * rate_hz - 1e-9))
            self.mark_index.append(i)
            if button == "din":
                self.din[i : i + int(PRESS_S * rate_hz)] |= 1
        if faults.counter_jump_at is not None:
            self.counter[faults.counter_jump_at :] += faults.counter_jump
        self._rng = np.random.default_rng(faults.seed)
        self.stop = threading.Event()
        self.go = threading.Event()  # set = sending (see ``start``)
        self.sent = 0  # frames handed to the transport
        self.started: float | None = None  # CLOCK_MONOTONIC when frame 0 was due (paced)

    @classmethod
    def from_sim(cls, calibration: Calibration | None = None, scenario=None, **board_kw):
        """Simulate ``scenario`` (``hal.sim.Scenario``, default the default one) and wrap
        it; ``board_kw`` (button, faults) go to the board. Its rate is the scenario's."""
        from hal.sim import Scenario, simulate_scenario

        scenario = scenario or Scenario()
        run = simulate_scenario(scenario)
        return cls(run.samples, run.marks, calibration, scenario.rate_hz, **board_kw)

    def gpio_events(self, t0_ns: int = 0, bounce: bool = True):
        """The button as ``gpiod.EdgeEvent`` objects (line 17), with contact bounce."""
        from gpiod import EdgeEvent

        R, F = EdgeEvent.Type.RISING_EDGE.value, EdgeEvent.Type.FALLING_EDGE.value
        evs, seq = [], 0
        for _, t in self.marks if self.button != "off" else ():
            ts = t0_ns + int(t * 1e9)
            edges = [(R, ts)] + ([(F, ts + 300_000), (R, ts + 900_000)] if bounce else [])
            edges.append((F, ts + int(PRESS_S * 1e9)))
            for kind, when in edges:
                seq += 1
                evs.append(EdgeEvent(kind, when, 17, seq, seq))
        return evs

    # -- wire bytes with faults -------------------------------------------------------

    def _keep(self, a: int, b: int) -> np.ndarray:
        keep = np.ones(b - a, dtype=bool)
        if self.faults.drop_prob:
            keep &= self._rng.random(b - a) >= self.faults.drop_prob
        return keep

    def wire(self, a: int, b: int, protocol: str = "binary") -> bytes:
        """Bytes of frames a..b-1 as the board would send them (faults applied)."""
        keep = self._keep(a, b)
        sl = np.arange(a, b)[keep]
        enc = encode_frames if protocol == "binary" else encode_lines
        f = self.faults
        if not (f.garbage_prob or f.bitflip_prob):
            return enc(self.counter[sl], self.din[sl], self.counts[sl])
        out = []
        for i in sl:
            fr = bytearray(
                enc(self.counter[i : i + 1], self.din[i : i + 1], self.counts[i : i + 1])
            )
            if self._rng.random() < f.bitflip_prob:
                fr[self._rng.integers(len(fr))] ^= 1 << int(self._rng.integers(8))
            if self._rng.random() < f.garbage_prob:
                out.append(
                    self._rng.integers(0, 256, self._rng.integers(1, 33)).astype(np.uint8).tobytes()
                )
            out.append(bytes(fr))
        return b"".join(out)

    def start(self) -> None:
        """Begin sending (boards served with ``start=False`` wait for the reader to open:
        pyserial flushes what arrived before it opened the port)."""
        self.go.set()

    def _paced(self, pace: str, chunk: int, emit, vanish=None) -> None:
        while not self.go.wait(0.05):
            if self.stop.is_set():
                return
        n = len(self.counter)
        start = self.started = time.monotonic()
        f = self.faults
        vanish_i = int(f.vanish_at * self.rate_hz) if f.vanish_at is not None else None
        a = 0
        while a < n and not self.stop.is_set():
            b = min(n, a + chunk)
            if vanish_i is not None and a <= vanish_i < b:
                b = max(vanish_i, a + 1)
            if pace == "realtime":
                delay = start + b / self.rate_hz - time.monotonic()
                if delay > 0:
                    self.stop.wait(delay)
            emit(a, b)
            self.sent = b
            if vanish_i is not None and b >= vanish_i and vanish is not None:
                vanish()
                vanish_i = None
                if f.vanish_keeps_sampling:  # what it sampled meanwhile is lost
                    b = min(n, b + int(round(f.vanish_for * self.rate_hz)))
                else:  # it resumes where it left off
                    start += f.vanish_for
            a = b

    def serve_pty(
        self,
        protocol: str = "binary",
        pace: str = "realtime",
        link: str | None = None,
        start: bool = True,
    ) -> PtyPair:
        """Start sending on a new pty; returns it (open ``.path`` with pyserial)."""
        pty = PtyPair(link=link)

        def emit(a, b):
            if pty.master_fd >= 0:
                pty.write(self.wire(a, b, protocol), timeout=5.0)

        def vanish():
            pty.vanish()
            self.stop.wait(self.faults.vanish_for)
            pty.reappear()

        chunk = 5 if pace == "realtime" else 256
        if start:
            self.go.set()
        threading.Thread(
            target=self._paced, args=(pace, chunk, emit, vanish), daemon=True, name="fake-board"
        ).start()
        return pty

    def serve_can(self, bus, pace: str = "realtime", start: bool = True) -> threading.Thread:
        """Start sending the CAN layout on a python-can ``bus`` (e.g. ``virtual``)."""
        import can

        from hal.can_source import encode_can

        def emit(a, b):
            keep = self._keep(a, b)
            sl = np.arange(a, b)[keep]
            for fid, data in encode_can(self.counter[sl] % 4096, self.din[sl], self.counts[sl]):
                bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))

        if start:
            self.go.set()
        th = threading.Thread(
            target=self._paced, args=(pace, 5, emit), daemon=True, name="fake-can-board"
        )
        th.start()
        return th

    def serve_slcan(self, pace: str = "realtime", start: bool = True):
        """Start sending the CAN layout through an SLCAN adapter on a new pty: the
        host opens ``pty.path`` with python-can's ``slcan`` interface. Like a real
        adapter it forwards nothing while the host has the channel closed (those
        frames are lost; the host counts them by the counter). Returns (pty, adapter)."""
        from hal.can_source import encode_can
        from hal.slcan import SlcanAdapter

        pty = PtyPair()
        adapter = SlcanAdapter(pty)

        def emit(a, b):
            if not adapter.is_open.is_set():
                return
            keep = self._keep(a, b)
            sl = np.arange(a, b)[keep]
            adapter.send(
                encode_can(self.counter[sl] % 4096, self.din[sl], self.counts[sl]), timeout=5.0
            )

        if start:
            self.go.set()
        threading.Thread(
            target=self._paced, args=(pace, 5, emit), daemon=True, name="fake-slcan-board"
        ).start()
        return pty, adapter

    def block(self) -> FrameBlock:
        """All frames as a FrameBlock (host time = nominal sample time)."""
        return FrameBlock(
            self.counter.copy(), self.samples[:, 0].copy(), self.counts.copy(), self.din.copy()
        )


class FakeSource(DelegatingSource):
    """``kind = "fake"``: a FakeBoard behind the real transport and decoder (the
    ``inner`` source, whose reads, counters and errors are this one's)."""

    kind = "fake"
    Config = FakeSourceConfig

    def __init__(self, config: FakeSourceConfig):
        super().__init__(config)
        self.board: FakeBoard | None = None
        self._bus = None
        self._pty: PtyPair | None = None
        self._adapter = None
        self._dir: str | None = None  # the serial link's directory

    def _make_inner(self) -> Source:
        c = self.config
        cal = Calibration.load(c.calibration)
        # the scenario's fields, the board's rate among them
        self.board = FakeBoard.from_sim(cal, scenario_of(c), button=c.button, faults=c.faults)
        if c.transport in ("serial", "serial-ascii"):
            proto = "binary" if c.transport == "serial" else "ascii"
            # behind a link of its own, as /dev/serial/by-id is: a board that vanishes
            # comes back on a new pty whose number another may have taken meanwhile
            self._dir = tempfile.mkdtemp(prefix="insd-fake-")
            link = os.path.join(self._dir, "board")
            pty = self.board.serve_pty(proto, c.pace, link=link, start=False)
            self._pty = pty
            return make_source({"kind": c.transport, "port": pty.path, "reconnect_s": 0.1})
        if c.transport == "slcan":
            self._pty, self._adapter = self.board.serve_slcan(c.pace, start=False)
            return make_source(
                {"kind": "can", "interface": "slcan", "channel": self._pty.path, "bitrate": 500000}
            )
        import can

        chan = f"insd-fake-{next(_ids)}"
        self._bus = can.Bus(interface="virtual", channel=chan)
        inner = make_source({"kind": "can", "interface": "virtual", "channel": chan})
        inner.open()  # listening before the board sends: a virtual bus keeps nothing
        self.board.serve_can(self._bus, c.pace)
        return inner

    def open(self) -> None:
        if self.inner is None:
            super().open()
            self.board.start()

    def close(self) -> None:
        if self.board is not None:
            self.board.stop.set()
        super().close()
        if self._bus is not None:
            self._bus.shutdown()
            self._bus = None
        if self._adapter is not None:
            self._adapter.close()
            self._adapter = None
        if self._pty is not None:
            self._pty.close()
            self._pty = None
        if self._dir is not None:
            shutil.rmtree(self._dir, ignore_errors=True)
            self._dir = None


def scenario_of(config: FakeSourceConfig):
    """The simulated survey a fake board's config describes (``hal.sim.Scenario``)."""
    from hal.sim import Scenario

    return Scenario(**{k: v for k, v in config if k in Scenario.model_fields})
