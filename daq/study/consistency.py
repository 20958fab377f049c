"""The consistency study: whether each IMU preset's end-point sigma is honest on the
simulator, as ``insd simulate --imu PRESET --seed S --json`` reports it.

Per preset and seed the survey of ``insd simulate`` (the paper route, stops every 10 m,
the default strategy), the simulator drawing the sensors of the description the
navigator is told; per run the end point's normalised errors squared, ``nees_h`` =
eps_h^2 / sigma_h^2 (sigma_h^2 the sum of the two horizontal variances) and ``nees_v``
= eps_v^2 / sigma_v^2, each of expectation 1 when the sigma is honest (median 0.45 for
``nees_v``, a chi-square of one degree of freedom, and 0.45 to 0.69 for ``nees_h`` as
the error ellipse is long or round). Over n seeds the mean of a chi-square of one
degree of freedom falls within chi2(n)/n's 95 % interval (for 5 seeds 0.17 to 2.6), so
the 0.5-2x band is a target for many seeds, not for five.
"""

from __future__ import annotations

import json
import math
import os
import statistics

from daq.study.instruments import INSTRUMENTS, imu_name

EXPECTED = 1.0  # nees_h and nees_v as simulate defines them
BAND = (0.5, 2.0)


def run(seeds: int = 5, interval: float = 10.0, instruments=None, progress=None) -> list[dict]:
    """One row per instrument (``instruments``: names as ``--imu`` gives them; default
    all of ``INSTRUMENTS``) and seed 1..``seeds``: the figures of ``insd simulate --imu
    NAME --seed S --interval INTERVAL --json``."""
    from daq.post.simulation import stream_survey
    from hal.imufile import resolve_imu
    from hal.sim import Scenario
    from ins.config import NavConfig

    chosen = [imu_name(a, g) for _, a, g in INSTRUMENTS]
    chosen = [n for n in chosen if instruments is None or n in instruments]
    jobs = [(name, s) for name in chosen for s in range(1, seeds + 1)]
    rows = []
    for i, (name, seed) in enumerate(jobs):
        nav = NavConfig(imu=resolve_imu(name))
        _, _, out = stream_survey(nav, Scenario(seed=seed, interval=interval))
        rows.append(
            {
                "imu": name,
                "seed": seed,
                "interval": interval,
                **{k: out[k] for k in ("eps_h", "eps_v", "sigma_h", "sigma_v", "nees_h", "nees_v")},
            }
        )
        if progress:
            progress(i + 1, len(jobs))
    return rows


def _chi2_interval(n: int) -> tuple[float, float]:
    """The 95 % interval of the mean of n chi-squares of one degree of freedom
    (Wilson-Hilferty)."""
    h = 2.0 / (9.0 * n)
    return tuple(max(0.0, (1.0 - h + z * math.sqrt(h)) ** 3) for z in (-1.96, 1.96))


def summarize(rows: list[dict]) -> list[dict]:
    """Per instrument: median and mean nees_h and nees_v over its seeds, whether each
    mean is within BAND of its expectation, and the command of one run."""
    out = []
    for name in dict.fromkeys(r["imu"] for r in rows):
        mine = [r for r in rows if r["imu"] == name]
        s = {"imu": name, "seeds": len(mine), "interval": mine[0]["interval"]}
        for k in ("nees_h", "nees_v"):
            v = [r[k] for r in mine if r[k] is not None and math.isfinite(r[k])]
            s[f"{k}_median"] = statistics.median(v) if v else math.nan
            s[f"{k}_mean"] = statistics.fmean(v) if v else math.nan
            s[f"{k}_within"] = bool(v) and BAND[0] <= s[f"{k}_mean"] / EXPECTED <= BAND[1]
        s["eps_v_median"] = statistics.median(r["eps_v"] for r in mine)
        s["sigma_v_median"] = statistics.median(r["sigma_v"] for r in mine)
        s["command"] = (
            f"insd simulate --imu {name} --seed 1..{len(mine)} --interval {s['interval']:g} --json"
        )
        out.append(s)
    return out


def report(summary: list[dict], command: str) -> str:
    """The table as Markdown."""
    n = summary[0]["seeds"] if summary else 0
    lo, hi = _chi2_interval(n) if n else (math.nan, math.nan)
    lines = [
        "| imu | seeds | nees_h median | nees_h mean | nees_v median | nees_v mean | "
        "eps_v median m | sigma_v median m | in 0.5-2x (h, v) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for s in summary:
        ok = ", ".join("yes" if s[f"{k}_within"] else "no" for k in ("nees_h", "nees_v"))
        lines.append(
            f"| {s['imu']} | {s['seeds']} | {s['nees_h_median']:.3g} | "
            f"{s['nees_h_mean']:.3g} | {s['nees_v_median']:.3g} | "
            f"{s['nees_v_mean']:.3g} | {s['eps_v_median']:.3g} | "
            f"{s['sigma_v_median']:.3g} | {ok} |"
        )
    lines += [
        "",
        f"Expectation 1 each (nees_v's median 0.45); the mean of {n} honest "
        f"nees_v falls within {lo:.2f}-{hi:.2f} (95 %).",
        "",
        f"Each row: insd simulate --imu NAME --seed S --interval "
        f"{summary[0]['interval'] if summary else 10:g} --json, S = 1..{n}.",
        "",
        "Made by",
        "",
        f"    {command}",
    ]
    return "\n".join(lines) + "\n"


def write_outputs(out_dir: str, rows: list[dict], summary: list[dict], command: str) -> str:
    """rows.json, consistency.md into ``out_dir``; the Markdown's path."""
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "rows.json"), "w") as f:
        json.dump({"rows": rows, "summary": summary, "command": command}, f, indent=1)
    path = os.path.join(out_dir, "consistency.md")
    with open(path, "w") as f:
        f.write(report(summary, command))
    return path
