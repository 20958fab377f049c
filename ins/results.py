"""What the navigator hands out: per-sample states and the corrected segments.

Fixed frame Σ(XYZ): X magnetic north, Y west, Z up, metres from the start point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .attitude import euler_from_quat
from .marks import Phase


@dataclass
class StateBlock:
    """Per-sample states of one batch. Arrays are views into the navigator's
    buffers, valid until its next call: copy what you keep."""

    t: np.ndarray  # (n,) s
    pos: np.ndarray  # (n, 3) m, fixed frame (X north, Y west, Z up)
    vel: np.ndarray  # (n, 3) m/s, fixed frame
    quat: np.ndarray  # (n, 4) body to fixed
    segment: np.ndarray  # (n,) int32: 0 while aligning, n in segment n and its stay
    phase: np.ndarray  # (n,) uint8: Phase.ALIGN, MOVING, STOPPED
    valid: np.ndarray  # (n,) bool: False after a gap while moving, until the next stop
    flags: np.ndarray  # (n,) uint8: strapdown.FLAG_* bits
    sigma_h: np.ndarray | None = None  # (n,) m, 1-sigma horizontal (sqrt of the XY variances)
    sigma_v: np.ndarray | None = None  # (n,) m, 1-sigma vertical; NaN: no covariance

    def __post_init__(self) -> None:
        if self.sigma_h is None:
            self.sigma_h = np.full(self.t.shape[0], np.nan)
        if self.sigma_v is None:
            self.sigma_v = np.full(self.t.shape[0], np.nan)

    def __len__(self) -> int:
        return self.t.shape[0]

    @property
    def moving(self) -> np.ndarray:
        return self.phase == Phase.MOVING

    def euler(self) -> np.ndarray:
        """(n, 3) roll, pitch, yaw in rad (see ins.attitude for the convention)."""
        return euler_from_quat(self.quat)

    def copy(self) -> StateBlock:
        return StateBlock(*(np.array(getattr(self, f)) for f in self.__dataclass_fields__))

    @staticmethod
    def empty(n: int, like: StateBlock) -> StateBlock:
        """``n`` rows of the fields of ``like`` (their dtypes and widths), uninitialised."""
        return StateBlock(
            *(
                np.empty((n, *getattr(like, f).shape[1:]), getattr(like, f).dtype)
                for f in StateBlock.__dataclass_fields__
            )
        )

    def put(self, i: int, block: StateBlock) -> None:
        """Copy ``block``'s rows into rows ``i ..`` of this one."""
        for f in StateBlock.__dataclass_fields__:
            getattr(self, f)[i : i + len(block)] = getattr(block, f)

    @staticmethod
    def concat(blocks: list[StateBlock]) -> StateBlock:
        return StateBlock(
            *(
                np.concatenate([getattr(b, f) for b in blocks])
                for f in StateBlock.__dataclass_fields__
            )
        )


@dataclass
class Segment:
    """One segment [t_go, t_stop] after its correction: positions and velocities
    (fixed frame, m and m/s), and the velocity drift v_n that was removed (m/s)."""

    index: int
    t_go: float
    t_stop: float
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    v_drift: np.ndarray
    bias: np.ndarray = field(default_factory=lambda: np.zeros(6))
    valid: bool = True
    sigma_h: np.ndarray | None = None  # (m,) m, smoothed 1-sigma horizontal ("smoother")
    sigma_v: np.ndarray | None = None  # (m,) m, smoothed 1-sigma vertical
    cov: np.ndarray | None = None  # (m, 3, 3) m^2, smoothed position covariance
