"""The stop/go button: marks with their time on the board's timebase.

Two places a button can be wired, three ways to operate it:

- the board's digital input (:class:`DinButton`): the mark is the first sample on
  which the input has changed, exact to the sample (no host clock involved);
- a Linux GPIO line via libgpiod v2 (:class:`GpioButton`): edge events carry kernel
  CLOCK_MONOTONIC timestamps; bounces are removed in user space keeping the first
  edge's time, and line sequence gaps (events the kernel dropped) are counted.
  :mod:`hal.clocksync` puts the time on the board's sample counter.

Modes (:class:`ButtonLogic`): ``toggle`` a push button that alternates stop and go;
``level`` a switch, closed (pressed) = stopped; ``two-button`` one for stop, one for go.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hal.clocksync import ClockSync
from hal.config import ButtonConfig
from hal.frames import FrameBlock

DEFAULT = ButtonConfig()


@dataclass(frozen=True)
class Mark:
    """A stop or go: ``counter`` is the board sample (float for GPIO, whole for din),
    ``host_time`` s CLOCK_MONOTONIC when known, ``source`` din | gpio | control."""

    kind: str  # "stop" | "go"
    counter: float | None
    host_time: float | None
    source: str


class ButtonLogic:
    """Turns presses/releases into stop/go according to the mode (no time involved)."""

    def __init__(self, mode: str = "toggle", initial: str = "stopped"):
        if mode not in ("toggle", "level", "two-button"):
            raise ValueError(f"button mode {mode!r} is not toggle, level or two-button")
        self.mode = mode
        self.stopped = initial == "stopped"

    def event(self, button: str, pressed: bool) -> str | None:
        """``button`` is "main" or "go"; returns "stop", "go" or None."""
        if self.mode == "toggle":
            want = None if not pressed or button != "main" else (not self.stopped)
        elif self.mode == "level":
            want = pressed if button == "main" else None
        else:  # two-button
            want = None if not pressed else (button == "main")
        if want is None or want == self.stopped:
            return None
        self.stopped = want
        return "stop" if want else "go"


class DinButton:
    """Marks from the board's digital inputs, exact to the sample. ``state``: where a
    survey before left it (``state()``), so a toggle's next press means the same across
    a survey boundary (``insd survey new``); None: the config's ``initial``."""

    def __init__(self, config: ButtonConfig = DEFAULT, state: dict | None = None):
        self.config = config
        self.logic = ButtonLogic(config.mode, config.initial)
        self._last: int | None = None  # last din word seen (the button bits, active high)
        self._last_raw: int | None = None  # the last din word as read
        if state is not None:
            self.logic.stopped = bool(state["stopped"])
            self._last = None if state.get("din") is None else int(state["din"])

    def state(self) -> dict:
        """What the next survey's button carries on from: ``stopped`` (the toggle's
        phase) and ``din`` (the last button bits seen, active high; None before any)."""
        return {"stopped": self.logic.stopped, "din": self._last}

    def process(self, block: FrameBlock) -> list[Mark]:
        """Marks for the samples of ``block`` on which a button input changed."""
        if len(block) == 0:
            return []
        raw = block.din
        if self._last_raw is not None and not (raw != self._last_raw).any():
            return []  # the usual read: no input changed (a few us, not 60 live)
        self._last_raw = int(raw[-1])
        cfg = self.config
        bits = [("main", cfg.din_bit)] + (
            [("go", cfg.din_bit_go)] if cfg.mode == "two-button" else []
        )
        mask = sum(1 << b for _, b in bits)
        din = block.din.astype(np.int64) & mask
        if cfg.din_active_low:
            din ^= mask
        prev = np.concatenate(([din[0] if self._last is None else self._last], din[:-1]))
        self._last = int(din[-1])
        marks: list[Mark] = []
        for i in np.nonzero(din != prev)[0]:
            for name, b in bits:
                if (din[i] ^ prev[i]) >> b & 1:
                    kind = self.logic.event(name, bool(din[i] >> b & 1))
                    if kind:
                        marks.append(
                            Mark(kind, int(block.counter[i]), float(block.host_time[i]), "din")
                        )
        return marks


class GpioButton:
    """Marks from libgpiod v2 edge events (``gpiod.EdgeEvent``).

    Lines are requested with ``active_low`` from the config, so a RISING edge always
    means "pressed". An edge within ``debounce_ms`` of the last accepted edge on that
    line is bounce; the accepted edge keeps its (first) timestamp. ``seq_gaps`` counts
    events the kernel lost (``line_seqno`` jumps)."""

    def __init__(self, config: ButtonConfig = DEFAULT, clock: ClockSync | None = None):
        self.config = config
        self.clock = clock
        self.logic = ButtonLogic(config.mode, config.initial)
        self.debounce_ns = int(config.debounce_ms * 1e6)
        self.seq_gaps = 0
        self.bounces = 0
        self._line_name: dict[int, str] = {}
        self._last_ns: dict[int, int] = {}
        self._level: dict[int, bool] = {}
        self._seq: dict[int, int] = {}
        self._request = None

    def bind_offsets(self, main: int, go: int | None = None) -> None:
        """Which line offsets are the main and go buttons."""
        self._line_name = {main: "main"} | ({go: "go"} if go is not None else {})

    def process(self, events) -> list[Mark]:
        """Marks from a batch of ``gpiod.EdgeEvent`` (in the order the kernel gave them)."""
        import gpiod

        rising = gpiod.EdgeEvent.Type.RISING_EDGE
        marks: list[Mark] = []
        for ev in events:
            line = ev.line_offset
            last_seq = self._seq.get(line)
            if last_seq is not None and ev.line_seqno > last_seq + 1:
                self.seq_gaps += ev.line_seqno - last_seq - 1
            self._seq[line] = ev.line_seqno
            pressed = ev.event_type == rising
            t_ns = ev.timestamp_ns
            last = self._last_ns.get(line)
            if last is not None and t_ns - last < self.debounce_ns:
                self.bounces += 1
                continue
            if self._level.get(line) == pressed:
                continue  # a lost opposite edge; the state did not change
            self._last_ns[line] = t_ns
            self._level[line] = pressed
            kind = self.logic.event(self._line_name.get(line, "main"), pressed)
            if kind:
                t = t_ns * 1e-9
                c = (
                    float(self.clock.host_to_counter(t))
                    if self.clock and self.clock.updates
                    else None
                )
                marks.append(Mark(kind, c, t, "gpio"))
        return marks

    # -- a real chip ---------------------------------------------------------------

    def open(self) -> None:
        """Request the line(s) with edge detection on both edges, monotonic clock."""
        import gpiod
        from gpiod.line import Bias, Clock, Edge

        g = self.config.gpio
        bias = {
            "as-is": Bias.AS_IS,
            "pull-up": Bias.PULL_UP,
            "pull-down": Bias.PULL_DOWN,
            "disabled": Bias.DISABLED,
        }[g.bias]
        settings = gpiod.LineSettings(
            edge_detection=Edge.BOTH,
            bias=bias,
            active_low=g.active_low,
            event_clock=Clock.MONOTONIC,
        )
        lines = [g.line] + ([g.line_go] if g.line_go is not None else [])
        self._request = gpiod.request_lines(
            g.chip, consumer="insd", config={tuple(lines): settings}
        )
        offs = self._request.offsets
        self.bind_offsets(offs[0], offs[1] if len(offs) > 1 else None)

    def poll(self, timeout: float = 0.1) -> list[Mark]:
        """Wait up to ``timeout`` s for edges on the requested lines."""
        if self._request is None:
            raise RuntimeError("GpioButton.open() first")
        if not self._request.wait_edge_events(timeout):
            return []
        return self.process(self._request.read_edge_events())

    def close(self) -> None:
        if self._request is not None:
            self._request.release()
            self._request = None
