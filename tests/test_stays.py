"""Stays: a short one keeps the previous biases and says so; a platform turned at a
stop is followed, by the paper's method and the filter alike."""

import math

import numpy as np
import pytest

from ins.config import NavConfig
from ins.earth import Earth
from ins.navigator import Navigator
from ins.state import BG
from tests import motion


def leg(earth, yaw, s0, length=100.0):
    """Accelerate at 1 m/s^2 then brake, ``length`` m along ``yaw``, from ``s0``."""
    half = math.sqrt(length)  # s at 1 m/s^2 to cover length / 2
    a, _ = motion.straight(half, 1.0, earth, yaw=yaw, s0=s0)
    b, _ = motion.straight(half, -1.0, earth, yaw=yaw, v0=half, t0=half, s0=s0 + length / 2)
    return np.vstack([a, b[1:]])


def turned_at_stop(earth, stay_before=1.0, stay_after=3.0):
    """Align 5 s, 100 m north, stop; turned a quarter by hand in place over 2 s; 100 m
    along the new heading. Returns samples and the stop-and-go marks."""
    blocks = [
        motion.rest(5.0, earth),
        leg(earth, 0.0, 0.0),
        motion.rest(stay_before, earth),
        motion.spin(2.0, math.pi / 2, earth),
        motion.rest(stay_after, earth, yaw=math.pi / 2),
        leg(earth, math.pi / 2, 0.0),
        motion.rest(2.0, earth, yaw=math.pi / 2),
    ]
    samples = motion.chain(*blocks)
    n = np.cumsum([b.shape[0] for b in blocks])
    t = samples[:, 0]
    marks = [("go", t[n[0]]), ("stop", t[n[1] - 1]), ("go", t[n[4]]), ("stop", t[n[5] - 1])]
    return samples, marks


def navigate(cfg, samples, marks, earth):
    nav = Navigator(cfg, earth)
    for m in marks:
        nav.mark(*m)
    nav.process(samples)
    return nav


# the end point in this fixed frame: 100 m north, then 100 m along yaw = +90 deg
END = np.array([100.0, 100.0, 0.0])


@pytest.mark.parametrize("strategy", ["stop-and-go", "smoother"])
def test_a_platform_turned_at_a_stop_is_followed(strategy):
    earth = Earth()
    samples, marks = turned_at_stop(earth)
    nav = navigate(NavConfig(strategy=strategy, nhc=False), samples, marks, earth)
    assert np.linalg.norm(nav.position - END) < 0.5


def test_without_the_turn_test_the_paper_method_holds_the_old_heading():
    # insd 0.1's detector (the window's variance only) does not see a smooth turn:
    # the attitude is held through it and the second leg goes north again
    earth = Earth()
    samples, marks = turned_at_stop(earth)
    cfg = NavConfig(strategy="stop-and-go", detector_turns=False)
    nav = navigate(cfg, samples, marks, earth)
    assert nav.position[0] == pytest.approx(200.0, abs=1.0)
    assert abs(nav.position[1]) < 1.0


def test_without_the_turn_test_the_filter_holds_the_attitude_through_the_turn():
    # its zero-rate update holds the attitude while the cart is turned
    earth = Earth()
    samples, marks = turned_at_stop(earth)
    cfg = NavConfig(strategy="smoother", nhc=False, detector_turns=False)
    nav = navigate(cfg, samples, marks, earth)
    assert np.linalg.norm(nav.position - END) > 50.0


def biased_stop_and_go(earth, stay):
    """Align 5 s, 100 m north, a stay of ``stay`` s, 100 m more; the FOG biases of
    the paper on the gyros, a z accelerometer bias."""
    blocks = [
        motion.rest(5.0, earth),
        leg(earth, 0.0, 0.0),
        motion.rest(stay, earth, at=(100.0, 0, 0)),
        leg(earth, 0.0, 100.0),
        motion.rest(2.0, earth, at=(200.0, 0, 0)),
    ]
    samples = motion.chain(*blocks)
    samples[:, 3] += -0.002
    samples[:, 4:7] += np.radians([0.053, 0.018, 0.004])
    n = np.cumsum([b.shape[0] for b in blocks])
    t = samples[:, 0]
    marks = [("go", t[n[0]]), ("stop", t[n[1] - 1]), ("go", t[n[2]]), ("stop", t[n[3] - 1])]
    return samples, marks


def test_a_short_stay_keeps_the_previous_biases_and_says_so():
    earth = Earth()
    samples, marks = biased_stop_and_go(earth, stay=0.3)
    cfg = NavConfig(strategy="stop-and-go", bias_correction=True)
    nav = navigate(cfg, samples, marks, earth)
    t_stop, t_go = marks[1][1], marks[2][1]
    # the stay's 0.3 s less the detector's first window after the stop's motion
    msgs = [p for p in nav.problems if p.startswith(f"stop at t={t_stop:.3f} s: ")]
    assert len(msgs) == 1
    assert msgs[0].endswith(
        f"still before the go at t={t_go:.3f} s, under bias_window_min "
        "(0.5 s): the previous biases kept"
    )
    # the alignment's biases, carried on: the gyro biases as estimated there
    assert nav.bias[BG] == pytest.approx(np.radians([0.053, 0.018, 0.004]), abs=1e-9)


def test_a_stay_long_enough_estimates_the_biases_silently():
    earth = Earth()
    samples, marks = biased_stop_and_go(earth, stay=2.0)
    nav = navigate(NavConfig(strategy="stop-and-go", bias_correction=True), samples, marks, earth)
    assert not [p for p in nav.problems if "bias_window_min" in p]
    assert np.linalg.norm(nav.position - [200.0, 0.0, 0.0]) < 0.01


def test_bias_window_min_over_the_window_is_refused():
    msg = r"bias_window_min: 2 s is longer than bias_window \(1 s\)"
    with pytest.raises(ValueError, match=msg):
        NavConfig(bias_window=1.0, bias_window_min=2.0)
