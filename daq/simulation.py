"""One simulated survey, navigated and scored: what ``insd simulate`` and the studies
(``daq.study``) share, so both evaluate a run the same way."""

from __future__ import annotations

import numpy as np

from daq.tables import SAMPLE_COLUMNS, write_table
from hal.sim import Scenario, simulate_scenario
from hal.sim.sensors import imu_spec
from ins import metrics
from ins.attitude import euler_from_quat
from ins.config import NavConfig
from ins.survey import run_survey


def simulate_survey(nav: NavConfig, scenario: Scenario | None = None, *, mark_error: float = 0.0,
                    auto_marks: bool = False, **overrides):  # fmt: skip
    """Simulate ``scenario`` (``overrides``: richer values, e.g. SensorModels) and navigate
    it with ``nav``: (sim, the marks used, the survey's result).

    Every mark is shifted by ``mark_error`` s (+ late, - early) and kept inside the
    data; ``auto_marks`` ignores the button and finds the stops in the data. The
    navigator is told the simulated sensors' description (``hal.sim.sensors.imu_spec``):
    their class, not the drawn instrument's values.
    """
    scenario = scenario or Scenario()
    sim = simulate_scenario(scenario, earth=nav.earth(), **overrides)
    nav = nav.replace(imu=imu_spec(overrides.get("accel", scenario.accel),
                                   overrides.get("gyro", scenario.gyro)))  # fmt: skip
    if auto_marks:
        marks = "auto"
    else:
        t_end = sim.samples[-1, 0]
        marks = [(k, min(max(t + mark_error, 0.0), t_end)) for k, t in sim.marks]
    result = run_survey(sim.samples, marks, nav, sim.earth, rate_hz=sim.rate)
    # the marks the survey was given (what a CSV carries as pressed; the smoother's
    # refined ones are in result.marks), or with auto marks the detected ones
    return sim, (result.marks if auto_marks else marks), result


def summary(sim, marks, result) -> dict:
    k = result.end_index(sim.marks)
    # the surveyed trajectory: after each segment's ZUPT or smoothing
    est, true = result.corrected, sim.truth.r
    nav = result.navigator
    return {
        "eps_h": metrics.eps_h(est[k], true[k]),
        "eps_v": metrics.eps_v(est[k], true[k]),
        "max_h": metrics.max_h(est, true),
        "max_h_realtime": metrics.max_h(result.states.pos, true),
        "distance_m": float(sim.route.length),
        "horizontal_m": float(metrics.horizontal_distance(true)[-1]),
        "duration_s": metrics.survey_duration(sim.marks, sim.samples[:, 0]),
        "samples": int(len(sim.samples)),
        "segments": len({s.index for s in result.segments}),
        "end_estimate": [float(v) for v in est[k]],
        "end_true": [float(v) for v in true[k]],
        "rejected": nav.counts["rejected"],
        "gaps": nav.counts["gaps"],
        "problems": result.problems,
    }


def write_csv(path, sim, marks, result) -> None:
    st = result.states
    n = len(st)
    mark_col = np.full(n, "", dtype=object)
    for kind, t in marks:
        mark_col[min(int(np.searchsorted(sim.samples[:, 0], t - 1e-9)), n - 1)] = kind
    cols = {name: sim.samples[:, i] for i, name in enumerate(SAMPLE_COLUMNS)}
    cols["mark"] = mark_col
    for i, c in enumerate("xyz"):
        cols[f"{c}_true"] = sim.truth.r[:, i]
    for i, c in enumerate("xyz"):
        cols[c] = st.pos[:, i]
    for i, c in enumerate("xyz"):
        cols[f"{c}_corrected"] = result.corrected[:, i]
    eul = st.euler()
    true_eul = euler_from_quat(sim.truth.q)
    for i, c in enumerate(("roll", "pitch", "yaw")):
        cols[c] = eul[:, i]
        cols[f"{c}_true"] = true_eul[:, i]
    cols["segment"] = st.segment
    cols["moving"] = st.moving.astype(int)
    cols["valid"] = st.valid.astype(int)
    write_table(path, cols)
