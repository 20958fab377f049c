"""The instruments study: each IMU preset surveyed by each strategy on one simulated
survey, the simulator drawing the sensors from the same description the navigator is
given (``ins.imupresets.preset_spec``).

The survey is the issue's hand cart by default: the paper route at 1 m/s, stops every
``interval`` m with 2 s stays. Scored per run: eps_h and eps_v at the final stop of the
corrected trajectory (``SurveyResult.corrected``), median over seeds.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time

import numpy as np

from ins import metrics
from ins.config import NavConfig, Strategy
from ins.survey import run_survey

# (label, accelerometer preset, gyro preset)
INSTRUMENTS = (
    ("ja5v+fog (paper)", "ja5v", "fog"),
    ("ja5v+vibration", "ja5v", "vibration"),
    ("tactical", "tactical", "tactical"),
    ("mems", "mems", "mems"),
    ("perfect", "perfect", "perfect"),
)
# (label, NavConfig fields)
METHODS = (
    ("paper, bias corr.", {"strategy": Strategy.STOP_AND_GO, "bias_correction": True}),
    ("paper, no bias corr.", {"strategy": Strategy.STOP_AND_GO, "bias_correction": False}),
    (Strategy.SMOOTHER, {"strategy": Strategy.SMOOTHER}),
    ("smoother, marks as pressed", {"strategy": Strategy.SMOOTHER, "refine_marks": False}),
    ("nonstop (free inertial)", {"strategy": Strategy.NONSTOP}),
)
HANDCART = {"route": "paper", "speed": 1.0, "stay": 2.0}


def imu_name(accel: str, gyro: str) -> str:
    """The instrument as ``--imu`` names it: ``ja5v+fog``, or ``mems`` for a pair of one name."""
    return accel if accel == gyro else f"{accel}+{gyro}"


def run(
    seeds: int = 2, intervals=(10.0, 3.0), survey=None, progress=None, instruments=None
) -> list[dict]:
    """One row per instrument (``instruments``: labels, preset pairs ``ACCEL+GYRO`` as
    ``--imu`` names them, or gyro presets of ``INSTRUMENTS``; default all), method,
    interval and seed."""
    from hal.sim import simulate
    from ins.imupresets import preset_spec

    survey = survey or HANDCART
    rows = []
    chosen = [
        i
        for i in INSTRUMENTS
        if instruments is None
        or i[0] in instruments
        or imu_name(i[1], i[2]) in instruments
        or i[2] in instruments
    ]
    jobs = [(iv, inst, s) for iv in intervals for inst in chosen for s in range(1, seeds + 1)]
    for n, (iv, (label, acc, gyr), seed) in enumerate(jobs):
        sim = simulate(interval=iv, seed=seed, accel=acc, gyro=gyr, **survey)
        spec = preset_spec(acc, gyr)
        k = None
        for method, fields in METHODS:
            cfg = NavConfig(imu=spec, **fields)
            t0 = time.perf_counter()
            r = run_survey(sim.samples, list(sim.marks), cfg, sim.earth)
            k = r.end_index(sim.marks)
            est, true = r.corrected[k], sim.truth.r[k]
            rows.append(
                {
                    "instrument": label,
                    "method": method,
                    "interval": iv,
                    "seed": seed,
                    "eps_h": metrics.eps_h(est, true),
                    "eps_v": metrics.eps_v(est, true),
                    "seconds": time.perf_counter() - t0,
                    "problems": len(r.problems),
                }
            )
        if progress:
            progress(n + 1, len(jobs))
    return rows


def table(rows) -> list[dict]:
    """Medians over seeds per interval, instrument and method."""
    out = []
    keys = []
    for r in rows:
        key = (r["interval"], r["instrument"], r["method"])
        if key not in keys:
            keys.append(key)
    for iv, inst, meth in keys:
        sel = [r for r in rows if (r["interval"], r["instrument"], r["method"]) == (iv, inst, meth)]
        out.append(
            {
                "interval_m": iv,
                "instrument": inst,
                "method": meth,
                "seeds": len(sel),
                "eps_h_median_m": float(np.median([r["eps_h"] for r in sel])),
                "eps_v_median_m": float(np.median([r["eps_v"] for r in sel])),
                "eps_h_max_m": float(np.max([r["eps_h"] for r in sel])),
            }
        )
    return out


def write_csv(tab, path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(tab[0]))
        w.writeheader()
        w.writerows(tab)


def markdown(tab, command: str = "") -> str:
    """The table as markdown: per interval, instruments down, methods across (median
    eps_h, m)."""
    lines = []
    methods = [m for m, _ in METHODS]
    for iv in sorted({t["interval_m"] for t in tab}, reverse=True):
        sub = [t for t in tab if t["interval_m"] == iv]
        seeds = sub[0]["seeds"]
        lines += [
            f"### Stops every {iv:g} m: median eps_h over {seeds} seeds (m)",
            "",
            "| instrument | " + " | ".join(methods) + " |",
            "|---|" + "---:|" * len(methods),
        ]
        for inst in [i for i, *_ in INSTRUMENTS if any(t["instrument"] == i for t in sub)]:
            cells = []
            for m in methods:
                v = next(
                    (
                        t["eps_h_median_m"]
                        for t in sub
                        if t["instrument"] == inst and t["method"] == m
                    ),
                    math.nan,
                )
                cells.append(f"{v:.3g}")
            lines.append(f"| {inst} | " + " | ".join(cells) + " |")
        lines.append("")
    if command:
        lines += [f"Made by `{command}`."]
    return "\n".join(lines) + "\n"


def figure(tab, path: str, survey=None) -> None:
    """Grouped bars, log scale: one panel per stop interval, instruments along x, one
    colour and hatch per method."""
    from daq.extras import need

    matplotlib = need("matplotlib", "drawing the figures")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    survey = survey or HANDCART
    ivs = sorted({t["interval_m"] for t in tab}, reverse=True)
    insts = [i for i, *_ in INSTRUMENTS if any(t["instrument"] == i for t in tab)]
    methods = [m for m, _ in METHODS]
    hatches = ["", "//", "", "..", "xx"]
    fig, axes = plt.subplots(len(ivs), 1, figsize=(9.0, 3.6 * len(ivs)), squeeze=False)
    width = 0.8 / len(methods)
    for ax, iv in zip(axes[:, 0], ivs, strict=True):
        for j, m in enumerate(methods):
            v = [
                next(
                    (
                        t["eps_h_median_m"]
                        for t in tab
                        if t["interval_m"] == iv and t["instrument"] == i and t["method"] == m
                    ),
                    math.nan,
                )
                for i in insts
            ]
            x = np.arange(len(insts)) + (j - (len(methods) - 1) / 2) * width
            ax.bar(
                x,
                np.maximum(v, 1e-4),
                width,
                label=m,
                color=f"C{j}",
                hatch=hatches[j],
                edgecolor="black",
                linewidth=0.4,
            )
        ax.set_yscale("log")
        ax.set_xticks(np.arange(len(insts)), insts)
        ax.set_xlabel("IMU preset (accelerometers+gyros, or one name for both)")
        ax.set_ylabel("median horizontal end error\neps_h (m, log scale)")
        seeds = next(t["seeds"] for t in tab if t["interval_m"] == iv)
        ax.set_title(
            f"Stops every {iv:g} m, {survey['stay']:g} s stays, "
            f"{survey['speed']:g} m/s, {survey['route']} route "
            f"(median of {seeds} seeds)",
            fontsize=10,
        )
        ax.grid(True, axis="y", which="major", alpha=0.4)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(
        handles,
        labels,
        fontsize=8,
        ncol=len(methods),
        loc="upper center",
        title="method",
        bbox_to_anchor=(0.5, 1.0),
    )
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.5 / (3.6 * len(ivs))))  # room for the legend
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(out_dir: str, rows: list[dict], command: str, survey=None) -> str:
    """The study's files in ``out_dir``: rows.json, instruments.csv, instruments.md (its
    text returned) and instruments.png."""
    tab = table(rows)
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "rows.json"), "w") as f:
        json.dump(rows, f, indent=1)
    write_csv(tab, os.path.join(out_dir, "instruments.csv"))
    md = markdown(tab, command)
    with open(os.path.join(out_dir, "instruments.md"), "w") as f:
        f.write(md)
    figure(tab, os.path.join(out_dir, "instruments.png"), survey)
    return md
