"""The smoother study: strategy "smoother" against the paper's stop-and-go ZUPT on
the simulated trailer (fog gyros, 1.4 m/s, paper route), median over seeds.

Measured per run: eps_h and eps_v at the final stop of the corrected trajectory
(the published segments, stitched), and the horizontal NEES of that end point
with the smoother's predicted position covariance (expectation 2).
Tables: eps_h against stop interval for both methods; button marks jittered
uniform +-``jitter`` s (refined by the detector) against exact marks; NEES; the
smoother with the non-holonomic constraint (``NavConfig.nhc``) off and on (the
simulated trailer follows its path exactly, with no side-slip, and its vibration is
not kinematic: the simulator favours the constraint). Both methods are scored the
same way: eps at the final stop (exact marks) of ``SurveyResult.corrected``.
"""

from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from ins import metrics
from ins.config import NavConfig, Strategy
from ins.survey import run_survey

INTERVALS = (10.0, 20.0, 30.0, 50.0)
# "fixed": the presets' scale-factor and misalignment values, one instrument surveyed
# again and again (seeds redraw only noise and wander); "drawn": those residuals drawn
# per seed within their bounds, a Monte Carlo over instruments of the kind
RESIDUALS = ("fixed", "drawn")
RESIDUAL_TITLES = {
    "fixed": "Sensor residuals fixed (one instrument: the presets' scale factors and "
    "misalignments; seeds redraw noise and wander)",
    "drawn": "Sensor residuals drawn per seed within their bounds (a Monte Carlo over "
    "instruments of the kind)",
}


def one_run(
    interval: float,
    seed: int,
    strategy: str,
    jitter: float = 0.0,
    refine: bool = True,
    speed: float = 1.4,
    gyro: str = "fog",
    nhc: bool | None = None,
    residuals: str = "fixed",
) -> dict:
    from hal.sim import simulate
    from hal.sim.sensors import imu_spec

    sim = simulate(interval=interval, seed=seed, speed=speed, gyro=gyro, residuals=residuals)
    marks = list(sim.marks)
    if jitter:
        rng = np.random.default_rng([seed, 77])
        t_end = sim.samples[-1, 0]
        marks = [
            (k, float(min(max(t + rng.uniform(-jitter, jitter), 0.0), t_end))) for k, t in marks
        ]
    kw = {} if nhc is None else {"nhc": nhc}
    cfg = NavConfig(strategy=strategy, imu=imu_spec("ja5v", gyro), refine_marks=refine, **kw)
    t0 = time.perf_counter()
    r = run_survey(sim.samples, marks, cfg, sim.earth)
    elapsed = time.perf_counter() - t0
    k = r.end_index(sim.marks)
    est, true = r.corrected[k], sim.truth.r[k]
    out = {
        "interval": interval,
        "seed": seed,
        "strategy": strategy,
        "jitter": jitter,
        "eps_h": metrics.eps_h(est, true),
        "eps_v": metrics.eps_v(est, true),
        "samples": len(sim.samples),
        "seconds": elapsed,
        "nees_h": math.nan,
        "sigma_h": math.nan,
        "nhc": cfg.nhc if strategy == Strategy.SMOOTHER else None,
        "residuals": residuals,
    }
    if strategy == Strategy.SMOOTHER:
        seg = next(
            (s for s in reversed(r.segments) if s.t[0] <= sim.samples[k, 0] <= s.t[-1]), None
        )
        if seg is not None and seg.cov is not None:
            j = int(np.searchsorted(seg.t, sim.samples[k, 0] - 1e-9))
            c = seg.cov[j, :2, :2]
            e = (est - true)[:2]
            out["nees_h"] = float(e @ np.linalg.solve(c, e))
            out["sigma_h"] = float(seg.sigma_h[j])
    return out


def run_study(
    seeds: int = 10,
    intervals=INTERVALS,
    jitter: float = 0.3,
    progress=None,
    residuals=RESIDUALS,
    jobs: int = 1,
    dask: str | None = None,
):
    """Rows, for each sensor-residual set (``hal.sim.simulate(residuals=)``): the
    paper's stop-and-go and the smoother at every interval and the smoother with
    jittered marks at 10 m; with the fixed residuals also the smoother with the
    non-holonomic constraint off and on."""
    tasks = []
    for res in residuals:
        variants = (
            (Strategy.STOP_AND_GO, None),
            (Strategy.SMOOTHER, False),
            (Strategy.SMOOTHER, True),
        )
        if res != "fixed":
            variants = ((Strategy.STOP_AND_GO, None), (Strategy.SMOOTHER, None))
        tasks += [
            (iv, s, st, 0.0, nhc, res)
            for iv in intervals
            for st, nhc in variants
            for s in range(1, seeds + 1)
        ]
        tasks += [(10.0, s, Strategy.SMOOTHER, jitter, None, res) for s in range(1, seeds + 1)]
    from concurrent.futures import as_completed

    from .pool import executor

    runs = [((iv, s, st, jt), {"nhc": nhc, "residuals": res}) for iv, s, st, jt, nhc, res in tasks]
    rows = [None] * len(runs)
    with executor(jobs, dask) as pool:
        if pool is None:
            for n, (a, kw) in enumerate(runs):
                rows[n] = one_run(*a, **kw)
                if progress:
                    progress(n + 1, len(runs))
        else:
            futures = {pool.submit(one_run, *a, **kw): n for n, (a, kw) in enumerate(runs)}
            for done, fut in enumerate(as_completed(futures)):
                rows[futures[fut]] = fut.result()
                if progress:
                    progress(done + 1, len(runs))
    return rows


def summarize(rows) -> dict:
    """``{residual set: summary}`` for each set in ``rows`` (see ``summarize_set``)."""
    sets = [r for r in RESIDUALS if any(x.get("residuals", "fixed") == r for x in rows)]
    return {r: summarize_set([x for x in rows if x.get("residuals", "fixed") == r]) for r in sets}


def summarize_set(rows) -> dict:
    """Medians per interval; "smoother" is the default configuration
    (``NavConfig().nhc``), "smoother_nhc_off"/"smoother_nhc_on" the two settings
    (NaN where not run)."""
    default_nhc = NavConfig().nhc

    def pick(strategy, interval=None, jitter=0.0, nhc=None):
        return [
            r
            for r in rows
            if r["strategy"] == strategy
            and r["jitter"] == jitter
            and (interval is None or r["interval"] == interval)
            and (nhc is None or r.get("nhc", False) == nhc)
        ]

    def med(strategy, interval, jitter=0.0, key="eps_h", nhc=None):
        v = [r[key] for r in pick(strategy, interval, jitter, nhc)]
        return float(np.median(v)) if v else math.nan

    def nees(nhc, interval=None):
        v = [r["nees_h"] for r in pick(Strategy.SMOOTHER, interval, nhc=nhc)]
        return float(np.nanmean(v)) if v else math.nan

    intervals = sorted({r["interval"] for r in rows if r["jitter"] == 0.0})
    table = {
        iv: {
            "paper": med(Strategy.STOP_AND_GO, iv),
            Strategy.SMOOTHER: med(Strategy.SMOOTHER, iv, nhc=default_nhc),
            "smoother_nhc_off": med(Strategy.SMOOTHER, iv, nhc=False),
            "smoother_nhc_on": med(Strategy.SMOOTHER, iv, nhc=True),
            "paper_v": med(Strategy.STOP_AND_GO, iv, key="eps_v"),
            "smoother_v": med(Strategy.SMOOTHER, iv, key="eps_v", nhc=default_nhc),
            "nees_nhc_off": nees(False, iv),
            "nees_nhc_on": nees(True, iv),
        }
        for iv in intervals
    }
    jit = [r for r in rows if r["jitter"] > 0]
    s = {
        "table": table,
        "default_nhc": default_nhc,
        "nees_h_mean": nees(default_nhc),
        "nees_h_mean_nhc_off": nees(False),
        "nees_h_mean_nhc_on": nees(True),
        "nees_h_expected": 2.0,
    }
    if 10.0 in table:
        p10 = table[10.0]["paper"]
        s10 = table[10.0][Strategy.SMOOTHER]
        s["ratio_paper10_smoother10"] = p10 / s10
        for v in ("nhc_off", "nhc_on"):
            s[f"ratio_paper10_smoother10_{v}"] = p10 / table[10.0][f"smoother_{v}"]
        if 50.0 in table:
            s["smoother50_over_paper10"] = table[50.0][Strategy.SMOOTHER] / p10
            for v in ("nhc_off", "nhc_on"):
                s[f"smoother50_over_paper10_{v}"] = table[50.0][f"smoother_{v}"] / p10
        if jit:
            s["jitter"] = jit[0]["jitter"]
            s["smoother10_jittered"] = med(Strategy.SMOOTHER, 10.0, jit[0]["jitter"])
            s["jitter_over_exact"] = s["smoother10_jittered"] / s10
    for v, flag in (("nhc_off", False), ("nhc_on", True)):
        sm = pick(Strategy.SMOOTHER, nhc=flag)
        if sm:
            s[f"smoother_samples_per_s_{v}"] = sum(r["samples"] for r in sm) / sum(
                r["seconds"] for r in sm
            )
    return s


def report(s: dict) -> str:
    """Markdown: a section per residual set."""
    out = []
    for res, one in s.items():
        out += [f"### {RESIDUAL_TITLES.get(res, res)}", "", report_set(one), ""]
    return "\n".join(out).rstrip()


def report_set(s: dict) -> str:
    lines = [
        "| stop interval (m) | paper eps_h (m) | smoother eps_h (m) | paper eps_v (m) "
        "| smoother eps_v (m) |",
        "|---|---|---|---|---|",
    ]
    for iv, row in s["table"].items():
        lines.append(
            f"| {iv:g} | {row['paper']:.3f} | {row['smoother']:.3f} | "
            f"{row['paper_v']:.3f} | {row['smoother_v']:.3f} |"
        )
    both = all(
        not (math.isnan(r["smoother_nhc_off"]) or math.isnan(r["smoother_nhc_on"]))
        for r in s["table"].values()
    )
    if both:
        lines += [
            "",
            f"Non-holonomic constraint (default: {'on' if s.get('default_nhc') else 'off'}):",
            "",
            "| stop interval (m) | eps_h NHC off (m) | eps_h NHC on (m) | NEES_h off | NEES_h on |",
            "|---|---|---|---|---|",
        ]
        for iv, row in s["table"].items():
            lines.append(
                f"| {iv:g} | {row['smoother_nhc_off']:.3f} | "
                f"{row['smoother_nhc_on']:.3f} | {row['nees_nhc_off']:.2f} | "
                f"{row['nees_nhc_on']:.2f} |"
            )
    else:
        lines += ["", "| stop interval (m) | NEES_h (expected 2) |", "|---|---|"]
        key = "nees_nhc_on" if s.get("default_nhc") else "nees_nhc_off"
        for iv, row in s["table"].items():
            lines.append(f"| {iv:g} | {row[key]:.2f} |")
    lines.append("")
    for key in (
        "ratio_paper10_smoother10",
        "ratio_paper10_smoother10_nhc_off",
        "ratio_paper10_smoother10_nhc_on",
        "smoother50_over_paper10",
        "smoother50_over_paper10_nhc_off",
        "smoother50_over_paper10_nhc_on",
        "smoother10_jittered",
        "jitter_over_exact",
        "nees_h_mean",
        "nees_h_mean_nhc_off",
        "nees_h_mean_nhc_on",
        "smoother_samples_per_s_nhc_off",
        "smoother_samples_per_s_nhc_on",
    ):
        if key in s and not math.isnan(s[key]):
            lines.append(f"- {key}: {s[key]:.3f}")
    return "\n".join(lines)


def figure(s: dict, path: str) -> None:
    from daq.extras import need

    matplotlib = need("matplotlib", "drawing the figures")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    style = {"fixed": "-", "drawn": "--"}
    for res, one in s.items():
        iv = list(one["table"])
        tag = f" ({res})"
        ls = style.get(res, ":")
        ax.plot(
            iv,
            [one["table"][i]["paper"] for i in iv],
            "o" + ls,
            color="C0",
            label="paper (stop-and-go ZUPT)" + tag,
        )
        ax.plot(
            iv,
            [one["table"][i][Strategy.SMOOTHER] for i in iv],
            "^" + ls,
            color="C2",
            label="ESKF + RTS smoother" + tag,
        )
        if res == "fixed" and not math.isnan(one["table"][iv[0]]["smoother_nhc_off"]):
            ax.plot(
                iv,
                [one["table"][i]["smoother_nhc_off"] for i in iv],
                "s" + ls,
                color="C1",
                label="smoother, NHC off" + tag,
            )
    ax.set_yscale("log")
    ax.set_xlabel("stop interval (m)")
    ax.set_ylabel("median eps_h (m)")
    ax.legend(fontsize=7)
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_outputs(out_dir: str, rows: list[dict], s: dict) -> None:
    """The study's files in ``out_dir``: rows.json, summary.md (``report``) and eps_h.png
    (``s``: ``summarize(rows)``)."""
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "rows.json"), "w") as f:
        json.dump(rows, f, indent=1)
    with open(os.path.join(out_dir, "summary.md"), "w") as f:
        f.write(report(s) + "\n")
    figure(s, os.path.join(out_dir, "eps_h.png"))
