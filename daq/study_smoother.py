"""The smoother study: strategy "smoother" against the paper's stop-and-go ZUPT on
the simulated trailer (fog gyros, 1.4 m/s, paper route), median over seeds.

Measured per run: eps_h and eps_v at the final stop of the corrected trajectory
(the published segments, stitched), and the horizontal NEES of that end point
with the smoother's predicted position covariance (expectation 2).
Tables: eps_h against stop interval for both methods; button marks jittered
uniform +-``jitter`` s (refined by the detector) against exact marks; NEES.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ins import metrics
from ins.imunoise import ImuNoise
from ins.navigator import NavConfig
from ins.survey import run_survey

INTERVALS = (10.0, 20.0, 30.0, 50.0)


def one_run(interval: float, seed: int, strategy: str, jitter: float = 0.0,
            refine: bool = True, speed: float = 1.4, gyro: str = "fog") -> dict:  # fmt: skip
    from hal.sim import simulate

    sim = simulate(interval=interval, seed=seed, speed=speed, gyro=gyro)
    marks = list(sim.marks)
    if jitter:
        rng = np.random.default_rng([seed, 77])
        t_end = sim.samples[-1, 0]
        marks = [(k, float(min(max(t + rng.uniform(-jitter, jitter), 0.0), t_end)))
                 for k, t in marks]  # fmt: skip
    cfg = NavConfig(strategy=strategy, noise=ImuNoise.from_models(sim.accel, sim.gyro),
                    refine_marks=refine)  # fmt: skip
    t0 = time.perf_counter()
    r = run_survey(sim.samples, marks, cfg, sim.earth)
    elapsed = time.perf_counter() - t0
    k = r.end_index(sim.marks)
    est, true = r.corrected[k], sim.truth.r[k]
    out = {
        "interval": interval, "seed": seed, "strategy": strategy, "jitter": jitter,
        "eps_h": metrics.eps_h(est, true), "eps_v": metrics.eps_v(est, true),
        "samples": len(sim.samples), "seconds": elapsed, "nees_h": math.nan,
        "sigma_h": math.nan,
    }  # fmt: skip
    if strategy == "smoother":
        seg = next((s for s in reversed(r.segments)
                    if s.t[0] <= sim.samples[k, 0] <= s.t[-1]), None)  # fmt: skip
        if seg is not None and seg.cov is not None:
            j = int(np.searchsorted(seg.t, sim.samples[k, 0] - 1e-9))
            c = seg.cov[j, :2, :2]
            e = (est - true)[:2]
            out["nees_h"] = float(e @ np.linalg.solve(c, e))
            out["sigma_h"] = float(seg.sigma_h[j])
    return out


def run_study(seeds: int = 10, intervals=INTERVALS, jitter: float = 0.3, progress=None):
    rows = []
    jobs = [(iv, s, st, 0.0) for iv in intervals for st in ("stop-and-go", "smoother")
            for s in range(1, seeds + 1)]  # fmt: skip
    jobs += [(10.0, s, "smoother", jitter) for s in range(1, seeds + 1)]
    for n, (iv, s, st, jt) in enumerate(jobs):
        rows.append(one_run(iv, s, st, jt))
        if progress:
            progress(n + 1, len(jobs))
    return rows


def summarize(rows) -> dict:
    def med(strategy, interval, jitter=0.0, key="eps_h"):
        v = [r[key] for r in rows if r["strategy"] == strategy and r["interval"] == interval
             and r["jitter"] == jitter]  # fmt: skip
        return float(np.median(v)) if v else math.nan

    intervals = sorted({r["interval"] for r in rows})
    table = {iv: {"paper": med("stop-and-go", iv), "smoother": med("smoother", iv),
                  "paper_v": med("stop-and-go", iv, key="eps_v"),
                  "smoother_v": med("smoother", iv, key="eps_v")} for iv in intervals}  # fmt: skip
    nees = [r["nees_h"] for r in rows if r["strategy"] == "smoother" and r["jitter"] == 0.0]
    jit = [r for r in rows if r["jitter"] > 0]
    s = {"table": table, "nees_h_mean": float(np.nanmean(nees)) if nees else math.nan,
         "nees_h_expected": 2.0}  # fmt: skip
    if 10.0 in table:
        p10, s10 = table[10.0]["paper"], table[10.0]["smoother"]
        s["ratio_paper10_smoother10"] = p10 / s10
        if 50.0 in table:
            s["smoother50_over_paper10"] = table[50.0]["smoother"] / p10
        if jit:
            s["jitter"] = jit[0]["jitter"]
            s["smoother10_jittered"] = med("smoother", 10.0, jit[0]["jitter"])
            s["jitter_over_exact"] = s["smoother10_jittered"] / s10
    sm = [r for r in rows if r["strategy"] == "smoother"]
    if sm:
        s["smoother_samples_per_s"] = sum(r["samples"] for r in sm) / sum(r["seconds"] for r in sm)
    return s


def report(s: dict) -> str:
    lines = ["| stop interval (m) | paper eps_h (m) | smoother eps_h (m) | paper eps_v (m) "
             "| smoother eps_v (m) |", "|---|---|---|---|---|"]  # fmt: skip
    for iv, row in s["table"].items():
        lines.append(f"| {iv:g} | {row['paper']:.3f} | {row['smoother']:.3f} | "
                     f"{row['paper_v']:.3f} | {row['smoother_v']:.3f} |")  # fmt: skip
    for key in ("ratio_paper10_smoother10", "smoother50_over_paper10", "smoother10_jittered",
                "jitter_over_exact", "nees_h_mean", "smoother_samples_per_s"):  # fmt: skip
        if key in s:
            lines.append(f"- {key}: {s[key]:.3f}")
    return "\n".join(lines)


def figure(s: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    iv = list(s["table"])
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.plot(iv, [s["table"][i]["paper"] for i in iv], "o-", label="paper (stop-and-go ZUPT)")
    ax.plot(iv, [s["table"][i]["smoother"] for i in iv], "s-", label="ESKF + RTS smoother")
    ax.set_yscale("log")
    ax.set_xlabel("stop interval (m)")
    ax.set_ylabel("median eps_h (m)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
