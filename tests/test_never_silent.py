"""Never a silently wrong position: a short alignment, no stop found, marks kept in
order, strict JSON, absurd samples."""


import numpy as np
import pytest

from daq.cli import main
from ins.config import NavConfig
from ins.earth import Earth
from ins.marks import Phase
from ins.navigator import Navigator
from tests import motion
from tests.test_stays import leg


def short_alignment(earth, align=0.4):
    blocks = [motion.rest(align, earth), leg(earth, 0.0, 0.0),
              motion.rest(2.0, earth, at=(100.0, 0, 0))]  # fmt: skip
    samples = motion.chain(*blocks)
    n = np.cumsum([b.shape[0] for b in blocks])
    t = samples[:, 0]
    return samples, [("go", t[n[0]]), ("stop", t[n[1] - 1])]


@pytest.mark.parametrize("strategy", ["stop-and-go", "smoother", "nonstop"])
def test_a_too_short_alignment_fails_with_invalid_positions(strategy):
    earth = Earth()
    samples, marks = short_alignment(earth)
    nav = Navigator(NavConfig(strategy=strategy), earth)
    for m in marks:
        nav.mark(*m)
    st = nav.process(samples)
    nav.finish()
    assert nav.problems[0] == (
        f"alignment: 0.40 s of standstill (201 samples) before the go at t={marks[0][1]:.3f}"
        " s, under align_min (1 s): positions invalid")  # fmt: skip
    after = st.phase != Phase.ALIGN
    assert after.any() and not st.valid[after].any()
    assert all(not s.valid for s in nav.pop_segments())


def test_an_alignment_long_enough_is_valid():
    earth = Earth()
    samples, marks = short_alignment(earth, align=1.2)
    nav = Navigator(NavConfig(strategy="stop-and-go"), earth)
    for m in marks:
        nav.mark(*m)
    st = nav.process(samples)
    assert not nav.problems and st.valid.all()


def write_samples(path, samples, marks=()):
    mark = np.full(samples.shape[0], "", dtype=object)
    for kind, t in marks:
        mark[int(np.searchsorted(samples[:, 0], t - 1e-9))] = kind
    with open(path, "w") as f:
        f.write("t,ax,ay,az,gx,gy,gz,mark\n")
        for row, m in zip(samples, mark, strict=True):
            f.write(",".join(repr(float(v)) for v in row) + f",{m}\n")


def test_replay_of_a_too_short_alignment_is_exit_2_naming_the_time(tmp_path, capsys):
    earth = Earth()
    samples, marks = short_alignment(earth)
    write_samples(tmp_path / "s.csv", samples, marks)
    assert main(["replay", str(tmp_path / "s.csv"), "--json"]) == 2
    err = capsys.readouterr().err
    assert err == ("insd replay: alignment: 0.40 s of standstill (201 samples) before the go "
                   f"at t={marks[0][1]:.3f} s, under align_min (1 s): positions invalid\n")
    assert main(["replay", str(tmp_path / "s.csv"), "--align-min", "0.3"]) == 0
