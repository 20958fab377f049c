"""Strategy "nonstop": free inertial from the first go on, the marks only set the phase."""

from __future__ import annotations

import numpy as np

from ..config import Strategy as StrategyName
from .base import Rows, Strategy


class FreeInertial(Strategy):
    """The integration never pauses and nothing is corrected."""

    name = StrategyName.NONSTOP
    corrects = False  # its samples are final as they come

    def run(self, rows: Rows) -> None:
        self.nav.integrate(rows)

    def rerun(self, samples: np.ndarray) -> None:
        self.nav.integrate_samples(samples)
