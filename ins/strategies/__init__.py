"""The navigation strategies, each behind ``ins.strategies.base.Strategy``:

- ``stop-and-go`` (``PaperZupt``): the paper's ZUPT at each stop and bias correction;
- ``nonstop`` (``FreeInertial``): free inertial, the marks only set the phase;
- ``smoother`` (``FilterSmoother``): the error-state filter through every stay and a
  Rauch-Tung-Striebel smoother over each segment.
"""

from __future__ import annotations

from ..config import Strategy as StrategyName
from .base import Strategy
from .free import FreeInertial
from .paper import PaperZupt
from .smoothing import FilterSmoother

STRATEGIES: dict[StrategyName, type[Strategy]] = {
    StrategyName.STOP_AND_GO: PaperZupt,
    StrategyName.NONSTOP: FreeInertial,
    StrategyName.SMOOTHER: FilterSmoother,
}


def strategy_class(name) -> type[Strategy]:
    """The class of strategy ``name`` (a ``config.Strategy`` or its string)."""
    try:
        return STRATEGIES[StrategyName(name)]
    except ValueError:
        raise ValueError(
            f"strategy {name!r} is not one of {', '.join(s.value for s in StrategyName)}"
        ) from None


__all__ = [
    "STRATEGIES",
    "FilterSmoother",
    "FreeInertial",
    "PaperZupt",
    "Strategy",
    "strategy_class",
]
