"""Replay a recorded frame file or a raw wire-byte log through the normal source face.

- ``.npz`` frame files (:func:`save_frames`): counter, host_time, counts, din exactly
  as they were read, so a replay hands the navigator bit-identical frames.
- wire logs (``format = "binary"`` / ``"ascii"``, or ``.bin`` / ``.txt``): the bytes a
  board sent, fed through the real decoder, as gpsd's regression tests replay
  device logs; host times are then the nominal sample times.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from hal.config import ReplaySourceConfig
from hal.frames import FrameBlock
from hal.source import Source


def save_frames(path: str | Path, block: FrameBlock) -> None:
    """Write a FrameBlock to ``path`` (.npz) losslessly."""
    np.savez(
        path, counter=block.counter, host_time=block.host_time, counts=block.counts, din=block.din
    )


def load_frames(path: str | Path) -> FrameBlock:
    with np.load(path) as z:
        return FrameBlock(z["counter"], z["host_time"], z["counts"], z["din"])


class ReplaySource(Source):
    """``kind = "replay"``: opening it reads the file."""

    kind = "replay"
    Config = ReplaySourceConfig
    open_errors = (OSError, KeyError, ValueError)

    def __init__(self, config: ReplaySourceConfig):
        super().__init__(config)
        self._pos = 0
        self._t0 = 0.0

    def _cannot_open(self, e: BaseException) -> str:
        self.last_error = f"cannot replay {Path(self.config.path)}: {e}"
        return self.last_error

    def _connect(self) -> FrameBlock:
        c, p = self.config, Path(self.config.path)
        fmt = c.format
        if fmt == "auto":
            fmt = {".npz": "frames", ".bin": "binary", ".txt": "ascii", ".log": "ascii"}.get(
                p.suffix, "binary"
            )
        if fmt == "frames":
            blk = load_frames(p)
        else:
            from hal.protocol_ascii import AsciiDecoder
            from hal.protocol_binary import BinaryDecoder

            dec = (BinaryDecoder if fmt == "binary" else AsciiDecoder)(self.nch, self._health)
            blk = dec.feed(p.read_bytes(), 0.0)
            blk.host_time[:] = (blk.counter - (blk.counter[0] if len(blk) else 0)) / self.rate_hz
        if fmt == "frames":
            self._health.frames = 0
        self._t0 = time.monotonic()
        return blk

    def _receive(self, timeout: float) -> FrameBlock:
        blk = self._device
        if self._pos >= len(blk):
            time.sleep(min(timeout, 0.01))
            return FrameBlock.empty(0, self.nch)
        end = len(blk)
        if self.config.pace == "realtime":
            due = (time.monotonic() - self._t0) * self.rate_hz
            end = min(end, max(self._pos, int(due)))
            if end == self._pos:
                time.sleep(min(timeout, 1.0 / self.rate_hz))
                return FrameBlock.empty(0, self.nch)
        out = blk[self._pos : end].copy()
        self._pos = end
        if self.config.format in ("auto", "frames") and Path(self.config.path).suffix == ".npz":
            self._health.frames += len(out)
        return out

    @property
    def finished(self) -> bool:
        return self._device is not None and self._pos >= len(self._device)
