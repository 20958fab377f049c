"""The face between the navigator and its strategies (ins.strategies.base): no strategy
reaches a private member of the navigator, and a strategy written against the face
alone navigates, whatever the batches."""

import ast
from pathlib import Path

import numpy as np
import pytest

from ins.config import NavConfig
from ins.config import Strategy as StrategyName
from ins.earth import Earth
from ins.marks import Phase
from ins.navigator import Navigator
from ins.state import V
from ins.strategies import STRATEGIES, Strategy
from tests.test_navigator import stop_and_go_data

ROOT = Path(__file__).resolve().parents[1]


def test_no_strategy_reaches_a_private_member_of_the_navigator():
    bad = []
    for path in sorted((ROOT / "ins" / "strategies").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Attribute)
                and node.attr.startswith("_")
                and not node.attr.startswith("__")
            ):
                owner = ast.unparse(node.value)
                if owner == "nav" or owner.endswith(".nav"):
                    bad.append(f"{path.name}:{node.lineno}: {owner}.{node.attr}")
    assert bad == []


def test_every_strategy_is_named_by_its_config_name():
    assert {cls.name for cls in STRATEGIES.values()} == set(StrategyName)
    assert all(cls.name is name for name, cls in STRATEGIES.items())


class Holding(Strategy):
    """Integrates each segment and holds each stay, through the face alone, and keeps
    what each run was shown."""

    name = StrategyName.NONSTOP
    holds_at_rest = True

    def __init__(self, nav) -> None:
        super().__init__(nav)
        self.seen = []

    def go(self, rest, t_go) -> None:
        self.begin(rest, t_go)  # the integrator starts again from rest at each go

    def stop(self, t_stop) -> None:
        self.nav.state[V] = 0.0

    def run(self, rows) -> None:
        self.seen.append(
            (rows.i, rows.j, rows.after, rows.samples.copy(), rows.t.copy(), rows.batch)
        )
        if self.nav.phase == Phase.MOVING:
            self.nav.integrate(rows)
        else:
            self.nav.hold(rows)

    def rerun(self, samples) -> None:
        self.nav.integrate_samples(samples)


def _navigate(samples, marks, earth, split):
    nav = Navigator(NavConfig(strategy="nonstop"), earth)
    nav.strategy = Holding(nav)
    for kind, t in marks:
        nav.mark(kind, t)
    blocks, i = [], 0
    for n in split:
        blocks.append(nav.process(samples[i : i + n]).copy())
        i += n
    return nav, blocks


@pytest.mark.parametrize("split", [None, [1, 2, 7, 50, 333, 4000] * 4])
def test_a_strategy_on_the_face_alone_navigates_whatever_the_batches(split):
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    split = split or [len(samples)]
    split = [*split, len(samples) - sum(split)] if sum(split) < len(samples) else split
    nav, blocks = _navigate(samples, marks, earth, split)
    # run is shown rows i:j of the batch it is in, and how many come after them
    for i, j, after, rows, t, batch in nav.strategy.seen:
        assert 0 <= i < j <= len(batch) and after == len(batch) - j
        assert np.array_equal(rows, batch[i:j]) and np.array_equal(t, batch[i:j, 0])
    pos = np.vstack([b.pos for b in blocks])
    phase = np.concatenate([b.phase for b in blocks])
    segment = np.concatenate([b.segment for b in blocks])
    # the navigator wrote each row's phase and segment; the strategy wrote none
    assert phase[0] == Phase.ALIGN and phase[-1] == Phase.STOPPED
    assert set(segment[phase == Phase.MOVING]) == {1, 2}
    stays = [(phase == Phase.STOPPED) & (segment == k) for k in (1, 2)]
    for stay, end in zip(stays, ([100.0, 0, 0], [200.0, 0, 0]), strict=True):
        # held: the stay stands where its segment ended, 100 m on
        assert np.abs(pos[stay] - pos[stay][0]).max() == 0.0
        assert pos[stay][0] == pytest.approx(end, abs=0.05)
    whole = _navigate(samples, marks, earth, [len(samples)])[1][0]
    assert pos.tobytes() == whole.pos.tobytes()
    assert phase.tobytes() == whole.phase.tobytes()
