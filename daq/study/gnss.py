"""GNSS where the sky is open, in simulation (``insd experiment gnss``): the filter
bridging an outage, and the heading the fixes give.

The trailer at 1.4 m/s, fixes at 1 Hz before and after one outage, the antenna 0.3 m
ahead of and 1.2 m above the IMU; medians over seeds of:

- ``fog``: the default instruments (JA-5V and FOG) with a stop every 10 m, an outage of
  100 m of travel 40 m into the paper route: the largest horizontal error in the outage
  live (the real-time states) and after smoothing, RTK-grade and code-grade fixes;
- ``mems``: the ``mems`` preset rolling through with no stop, outages of 10, 30, 60 and
  120 s, 40 m into a 400 m route of its own (written beside the results): the same two
  figures against the outage's length;
- ``heading``: the heading's 1-sigma (the filter's) and its error against the truth after
  the first 30 m of travel, unaided (today's: the hand alignment's prior) and aided with
  RTK fixes, from the hand alignment and from one 3 deg off with a 5 deg prior.

Each survey's re-smoothing after the outage reaches back over it (``max_history`` 400 s).
"""

from __future__ import annotations

import math
import statistics
import time
from pathlib import Path

import numpy as np

from ins.attitude import euler_from_quat

SPEED = 1.4
LEVER_ARM = (0.3, 0.0, 1.2)
OUTAGE_START_M = 40.0
FOG_OUTAGE_M = 100.0
MEMS_OUTAGES_S = (10.0, 30.0, 60.0, 120.0)
HEADING_AT_M = 30.0
MAX_HISTORY = 400.0
#: a 400 m route for the rolling cart: north, east, north again, with two bends
ROUTE_TOML = """name = "gnss-study"
description = "400 m for the GNSS outage study: three legs, two bends, +2 m"
bend_radius = 15.0
vertical_curve = 12.0

[[waypoint]]
x = 0.0
y = 0.0
z = 0.0

[[waypoint]]
x = 150.0
y = 0.0
z = 1.0

[[waypoint]]
x = 150.0
y = -100.0
z = 2.0

[[waypoint]]
x = 300.0
y = -100.0
z = 2.0
"""


class _Track:
    """A sink of ``navigate_chunks``: every sample's time, live and final horizontal
    position, and the truth's (every ``step``-th sample)."""

    def __init__(self, step: int = 2) -> None:
        self.step = step
        self.parts: list[np.ndarray] = []

    def rows(self, done, truth) -> None:
        st = done.states
        s = slice(0, len(st), self.step)
        self.parts.append(np.column_stack([st.t[s], st.pos[s, :2], done.pos[s, :2], truth[s, :2]]))

    def view(self) -> np.ndarray:
        return np.concatenate(self.parts) if self.parts else np.zeros((0, 7))


def _probe(out: dict):
    def look(nav) -> None:
        P = getattr(nav.strategy, "P", None)
        out["t"] = nav.t_last
        out["yaw"] = float(euler_from_quat(nav.state[0:4])[2])
        out["sigma"] = math.sqrt(P[8, 8]) if P is not None else math.nan

    return look


def run_case(
    imu: str,
    interval: float | None,
    quality: str | None,
    outage_m: float,
    seed: int,
    route: str = "paper",
    heading: float = 0.0,
    heading_sigma: float | None = None,
) -> dict:
    """One survey: the largest horizontal error in the outage, live and smoothed (m), the
    end's, and the heading's 1-sigma and error (deg) after ``HEADING_AT_M`` m."""
    from daq.post.simulation import stream_survey
    from hal.scenario import Scenario
    from ins.config import NavConfig

    sc = Scenario(
        route=route,
        speed=SPEED,
        interval=interval,
        seed=seed,
        gyro="fog" if imu == "fog" else imu,
        accel="ja5v" if imu == "fog" else imu,
    )
    nav = {"max_history": MAX_HISTORY, "heading": heading}
    if heading_sigma is not None:
        nav["heading_sigma"] = heading_sigma
    cfg = NavConfig(**nav)
    gnss = None
    if quality is not None:
        gnss = {
            "quality": quality,
            "rate_hz": 1.0,
            "lever_arm": LEVER_ARM,
            "outages": [(OUTAGE_START_M, outage_m)],
        }
    track = _Track()
    probe: dict = {}
    # the heading probe: the first sample at HEADING_AT_M m along the route (the
    # alignment's 10 s standstill, then the ramp to speed)
    t30 = _time_at(sc, HEADING_AT_M)
    _, _, fig = stream_survey(cfg, sc, gnss=gnss, sinks=[track], probes=[(t30, _probe(probe))])
    a = track.view()
    epochs = fig.pop("_gnss", None)
    if epochs is not None and (~epochs.ok).any():
        t0, t1 = float(epochs.t[~epochs.ok].min()), float(epochs.t[~epochs.ok].max())
    else:
        t0, t1 = _time_at(sc, OUTAGE_START_M), _time_at(sc, OUTAGE_START_M + outage_m)
    inside = (a[:, 0] >= t0) & (a[:, 0] <= t1)
    err_live = np.hypot(a[:, 1] - a[:, 5], a[:, 2] - a[:, 6])
    err_final = np.hypot(a[:, 3] - a[:, 5], a[:, 4] - a[:, 6])
    yaw_true = _true_yaw(sc, probe.get("t", t30))
    dyaw = math.degrees(math.remainder(probe.get("yaw", math.nan) - yaw_true, math.tau))
    return {
        "imu": imu,
        "interval": interval,
        "quality": quality,
        "outage_m": outage_m,
        "seed": seed,
        "outage_s": t1 - t0,
        "live_max": float(err_live[inside].max()) if inside.any() else math.nan,
        "final_max": float(err_final[inside].max()) if inside.any() else math.nan,
        "end": float(err_final[-1]),
        "used": (fig.get("gnss") or {}).get("used", 0),
        "gated": (fig.get("gnss") or {}).get("gated", 0),
        "heading_sigma": math.degrees(probe.get("sigma", math.nan)),
        "heading_error": dyaw,
        "problems": fig.get("problems", []),
    }


def _time_at(sc, s_m: float) -> float:
    """The truth's first time at ``s_m`` m along the route (s)."""
    prof = _sim(sc).profile
    t = np.arange(0.0, prof.duration, 0.01)
    s = prof.evaluate(t).s
    return float(t[min(int(np.searchsorted(s, s_m)), len(t) - 1)])


def _true_yaw(sc, t: float) -> float:
    from hal.sim.truth import compute_truth

    sim = _sim(sc)
    tr = compute_truth(sim.route, sim.profile, sim.earth, np.array([t]))
    return float(euler_from_quat(tr.q)[0, 2])


def _sim(sc):
    from hal.sim import simulate_scenario_chunks

    return simulate_scenario_chunks(sc)


def run_gnss(seeds: int = 3, out=None, progress: bool = True) -> dict:
    """Every case over ``seeds`` seeds; the medians and the table (``summary``)."""
    route = None
    if out is not None:
        Path(out).mkdir(parents=True, exist_ok=True)
        route = Path(out) / "gnss-study.toml"
    else:
        import tempfile

        route = Path(tempfile.mkdtemp(prefix="insd-gnss-")) / "gnss-study.toml"
    route.write_text(ROUTE_TOML)
    cases = []
    for q in ("rtk-fixed", "gps"):
        cases.append(("fog", dict(imu="fog", interval=10.0, quality=q, outage_m=FOG_OUTAGE_M)))
    for sec in MEMS_OUTAGES_S:
        cases.append(
            (
                "mems",
                dict(
                    imu="mems",
                    interval=None,
                    quality="rtk-fixed",
                    outage_m=sec * SPEED,
                    route=str(route),
                ),
            )
        )
    cases.append(
        (
            "mems-unaided",
            dict(imu="mems", interval=None, quality=None, outage_m=60.0 * SPEED, route=str(route)),
        )
    )
    cases.append(("unaided", dict(imu="fog", interval=10.0, quality=None, outage_m=FOG_OUTAGE_M)))
    cases.append(
        (
            "off3",
            dict(
                imu="fog",
                interval=10.0,
                quality="rtk-fixed",
                outage_m=FOG_OUTAGE_M,
                heading=3.0,
                heading_sigma=5.0,
            ),
        )
    )
    rows = []
    t_start = time.monotonic()
    for name, kw in cases:
        for seed in range(1, seeds + 1):
            r = run_case(seed=seed, **kw)
            r["case"] = name
            rows.append(r)
            if progress:
                print(
                    f"  {name} {r['quality']} {r['outage_s']:.0f} s seed {seed}: live "
                    f"{r['live_max']:.3f} m, smoothed {r['final_max']:.3f} m "
                    f"({time.monotonic() - t_start:.0f} s)",
                    flush=True,
                )
    return {"rows": rows, "seeds": seeds, "table": summary(rows, seeds)}


def _med(rows, key) -> float:
    v = [r[key] for r in rows if not math.isnan(r[key])]
    return statistics.median(v) if v else math.nan


def summary(rows: list[dict], seeds: int) -> str:
    """The targets' table (markdown), medians over the seeds."""

    def sel(case, **kw):
        return [r for r in rows if r["case"] == case and all(r[k] == v for k, v in kw.items())]

    out = [
        f"GNSS outage study: trailer at {SPEED} m/s, fixes at 1 Hz, lever arm "
        f"{LEVER_ARM} m; medians over seeds 1-{seeds}",
        "",
        "fog + JA-5V, a stop every 10 m, one outage of 100 m of travel:",
        "",
        "| fixes | outage s | max h error live m | max h error smoothed m | end m |",
        "|---|---|---|---|---|",
    ]
    for q in ("rtk-fixed", "gps"):
        s = sel("fog", quality=q)
        out.append(
            f"| {q} | {_med(s, 'outage_s'):.0f} | {_med(s, 'live_max'):.3f} | "
            f"{_med(s, 'final_max'):.3f} | {_med(s, 'end'):.3f} |"
        )
    out += [
        "",
        "mems preset, no stop, RTK fixes, against the outage's length:",
        "",
        "| outage s | outage m | max h error live m | max h error smoothed m |",
        "|---|---|---|---|",
    ]
    for sec in MEMS_OUTAGES_S:
        s = sel("mems", outage_m=sec * SPEED)
        out.append(
            f"| {sec:.0f} | {sec * SPEED:.0f} | {_med(s, 'live_max'):.3f} | "
            f"{_med(s, 'final_max'):.3f} |"
        )
    s = sel("mems-unaided")
    out.append(
        f"| (no GNSS at all, the 60 s stretch) | {60 * SPEED:.0f} | "
        f"{_med(s, 'live_max'):.3f} | {_med(s, 'final_max'):.3f} |"
    )
    out += [
        "",
        f"heading after the first {HEADING_AT_M:.0f} m (fog, stops every 10 m):",
        "",
        "| | 1-sigma deg | abs error deg |",
        "|---|---|---|",
    ]
    for case, label in (
        ("unaided", "unaided (the hand alignment's 0.05 deg prior)"),
        ("fog", "RTK fixes, the same prior"),
        ("off3", "RTK fixes, started 3 deg off with a 5 deg prior"),
    ):
        s = sel(case, quality="rtk-fixed") if case == "fog" else sel(case)
        err = statistics.median(abs(r["heading_error"]) for r in s) if s else math.nan
        out.append(f"| {label} | {_med(s, 'heading_sigma'):.4f} | {err:.4f} |")
    return "\n".join(out)
