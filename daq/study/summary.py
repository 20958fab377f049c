"""``results.csv`` and ``summary.md`` of the study: statistics per configuration,
the paper's five conclusions checked against them, the extra tables, and every
assumption the paper does not give."""

from __future__ import annotations

import csv
import inspect
import math
from collections import defaultdict
from dataclasses import fields

import numpy as np

from .configs import GYROS, INTERVALS, SPEEDS, RunConfig, nonstop, stop_strategies, stopgo

CSV_COLUMNS = [f.name for f in fields(RunConfig)] + [
    "studies",
    "seed",
    "eps_h",
    "eps_v",
    "max_h",
    "segments",
    "duration",
]


def write_results_csv(path, results, studies_of) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for r in results:
            c: RunConfig = r["config"]
            row = c.row()
            row.update(
                studies="+".join(studies_of[c]),
                seed=r["seed"],
                eps_h=f"{r['eps_h']:.6g}",
                eps_v=f"{r['eps_v']:.6g}",
                max_h=f"{r['max_h']:.6g}",
                segments=r["segments"],
                duration=f"{r['duration']:.3f}",
            )
            w.writerow([row[k] for k in CSV_COLUMNS])


class Stats:
    """eps_h / eps_v statistics of each configuration's runs."""

    def __init__(self, results) -> None:
        self.by = defaultdict(list)
        for r in results:
            self.by[r["config"]].append(r)

    def has(self, c: RunConfig) -> bool:
        return c in self.by

    def values(self, c: RunConfig, key: str = "eps_h") -> np.ndarray:
        return np.array([r[key] for r in self.by[c]])

    def median(self, c: RunConfig, key: str = "eps_h") -> float:
        v = self.values(c, key)
        return float(np.median(v)) if v.size else math.nan

    def p90(self, c: RunConfig, key: str = "eps_h") -> float:
        v = self.values(c, key)
        return float(np.percentile(v, 90)) if v.size else math.nan


def fmt(x: float) -> str:
    if not math.isfinite(x):
        return "n/a"
    if abs(x) >= 100:
        return f"{x:.0f}"
    if abs(x) >= 10:
        return f"{x:.1f}"
    return f"{x:.2f}" if abs(x) >= 0.1 else f"{x:.3f}"


def config_table(stats: Stats, configs) -> list[str]:
    out = [
        "| configuration | runs | eps_h median | eps_h p90 | eps_v median | eps_v p90 "
        "| max_h median |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for c in configs:
        if not stats.has(c):
            continue
        out.append(
            f"| {c.label} | {len(stats.by[c])} | {fmt(stats.median(c))} | {fmt(stats.p90(c))} "
            f"| {fmt(stats.median(c, 'eps_v'))} | {fmt(stats.p90(c, 'eps_v'))} "
            f"| {fmt(stats.median(c, 'max_h'))} |"
        )
    return out


# ----------------------------------------------------------------- conclusions
def conclusions(stats: Stats, intervals=INTERVALS) -> list[tuple[str, bool | None, str]]:
    """The paper's five conclusions: (statement, supported?, the deciding numbers).
    A verdict is None when the runs it needs were not made."""
    m = stats.median
    out = []
    sg = stop_strategies()[0]

    def ok(*cs):
        return all(stats.has(c) for c in cs)

    # (1) stop-and-go beats nonstop (same speed, both gyros, every interval)
    rows, verdict = [], True
    for g in GYROS:
        ns = nonstop(1.4, gyro=g)
        if not ok(ns):
            verdict = None
            continue
        better = [
            d for d in intervals if ok(stopgo(d, sg, gyro=g)) and m(stopgo(d, sg, gyro=g)) < m(ns)
        ]
        worse = [d for d in intervals if ok(stopgo(d, sg, gyro=g)) and d not in better]
        verdict = verdict and not worse and bool(better)
        ten = stopgo(10.0, sg, gyro=g)
        rows.append(
            f"{g}: nonstop 1.4 m/s median eps_h {fmt(m(ns))} m; stop-and-go "
            + ", ".join(
                f"{d:g} m {fmt(m(stopgo(d, sg, gyro=g)))}"
                for d in intervals
                if ok(stopgo(d, sg, gyro=g))
            )
            + " m"
            + (f" (10 m is {m(ns) / m(ten):.0f}x better)" if ok(ten) else "")
            + (f"; not better at {', '.join(f'{d:g}' for d in worse)} m" if worse else "")
        )
    out.append(
        (
            "(1) The stop-and-go strategy makes the survey more accurate than the nonstop one.",
            verdict,
            "; ".join(rows),
        )
    )

    # (2) faster is better (nonstop)
    rows, verdict = [], True
    for g in GYROS:
        cs = [nonstop(v, gyro=g) for v in SPEEDS.values()]
        if not ok(*cs):
            verdict = None
            continue
        med = [m(c) for c in cs]
        mono = med[0] > med[1] > med[2]
        verdict = verdict and mono
        rows.append(
            f"{g}: median eps_h "
            + " > ".join(
                f"{fmt(x)} m ({v:g} m/s)" for x, v in zip(med, SPEEDS.values(), strict=True)
            )
            + ("" if mono else " (not monotone)")
        )
    out.append(
        (
            "(2) The accuracy increases as the speed of the equipment increases (nonstop).",
            verdict,
            "; ".join(rows),
        )
    )

    # (3) gyros dominate: vibration/fog ratio of median eps_h, >= 2 everywhere
    pairs = [
        (f"nonstop {v:g} m/s", nonstop(v, gyro="fog"), nonstop(v, gyro="vibration"))
        for v in SPEEDS.values()
    ]
    pairs += [
        (f"stop-and-go {d:g} m", stopgo(d, sg, gyro="fog"), stopgo(d, sg, gyro="vibration"))
        for d in intervals
    ]
    pairs = [p for p in pairs if ok(p[1], p[2])]
    ratios = [(name, m(b) / m(a)) for name, a, b in pairs]
    verdict = bool(ratios) and all(r >= 2.0 for _, r in ratios) if ratios else None
    out.append(
        (
            "(3) The accuracy is strongly influenced by the performance of the gyros.",
            verdict,
            "median eps_h vibration / FOG (criterion: >= 2 everywhere): "
            + ", ".join(f"{n} {r:.1f}x" for n, r in ratios),
        )
    )

    # (4) stop-and-go helps even with vibration gyros
    ns, ten = nonstop(1.4, gyro="vibration"), stopgo(10.0, sg, gyro="vibration")
    if ok(ns, ten):
        rest = [d for d in intervals if ok(stopgo(d, sg, gyro="vibration"))]
        worse = [d for d in rest if m(stopgo(d, sg, gyro="vibration")) >= m(ns)]
        out.append(
            (
                "(4) The accuracy is improved by the stop-and-go strategy even with "
                "low-performance gyros.",
                m(ten) < m(ns),
                f"vibration gyros: nonstop 1.4 m/s median eps_h {fmt(m(ns))} m, stop-and-go 10 m "
                f"{fmt(m(ten))} m ({m(ns) / m(ten):.0f}x better); stop-and-go is "
                + (
                    "better at every interval"
                    if not worse
                    else f"not better at {', '.join(f'{d:g}' for d in worse)} m"
                ),
            )
        )
    else:
        out.append(("(4) ...", None, "runs missing"))

    # (5) bias correction effective, especially with stop-and-go
    rows, verdict = [], True
    for g in GYROS:
        on_sg, off_sg = stopgo(10.0, sg, gyro=g), stopgo(10.0, sg, gyro=g, bias_correction=False)
        on_ns, off_ns = nonstop(1.4, gyro=g), nonstop(1.4, gyro=g, bias_correction=False)
        if not ok(on_sg, off_sg, on_ns, off_ns):
            verdict = None
            continue
        r_sg, r_ns = m(off_sg) / m(on_sg), m(off_ns) / m(on_ns)
        rv_sg = m(off_sg, "eps_v") / m(on_sg, "eps_v")
        effective = r_sg >= 2.0 and r_ns > 1.0
        best = m(on_sg) < m(on_ns)
        verdict = verdict and effective and best
        rows.append(
            f"{g}: stop-and-go 10 m eps_h {fmt(m(off_sg))} -> {fmt(m(on_sg))} m ({r_sg:.0f}x; "
            f"eps_v {rv_sg:.0f}x), nonstop 1.4 m/s {fmt(m(off_ns))} -> {fmt(m(on_ns))} m "
            f"({r_ns:.0f}x); the ratio is {'larger' if r_sg > r_ns else 'smaller'} with "
            f"stop-and-go, and bias correction with stop-and-go is the best of the four"
            + ("" if best else " (NOT)")
        )
    out.append(
        (
            "(5) The bias correction is quite effective, especially together with stop-and-go.",
            verdict,
            "; ".join(rows) + ". Criterion: eps_h median improves >= 2x with stop-and-go and "
            "improves with nonstop, and stop-and-go with the correction is the most accurate. "
            "'Especially' read as the best result, not as the larger ratio (see the note).",
        )
    )
    return out


# ----------------------------------------------------------------- extra tables
def timing_table(stats: Stats, configs) -> list[str]:
    base = stopgo(10.0)
    ref = stats.median(base) if stats.has(base) else math.nan
    out = [
        "| mark error (ms) | eps_h median | eps_h p90 | eps_v median | vs. exact marks |",
        "|---:|---:|---:|---:|---:|",
    ]
    for c in sorted(configs, key=lambda c: c.mark_error):
        if stats.has(c):
            out.append(
                f"| {c.mark_error * 1000:+g} | {fmt(stats.median(c))} | {fmt(stats.p90(c))} "
                f"| {fmt(stats.median(c, 'eps_v'))} | {stats.median(c) / ref:.2f}x |"
            )
    return out


def gravity_table(stats: Stats, configs) -> list[str]:
    out = [
        "| accelerometer | strategy | bias corr. | eps_h measured | eps_h normal "
        "| eps_v measured | eps_v normal |",
        "|---|---|---|---:|---:|---:|---:|",
    ]
    seen = set()
    for c in configs:
        key = (c.accel, c.strategy, c.interval, c.bias_correction)
        if key in seen:
            continue
        seen.add(key)
        meas = RunConfig(**{**c.__dict__, "gravity": "measured"})
        norm = RunConfig(**{**c.__dict__, "gravity": "normal"})
        if not (stats.has(meas) and stats.has(norm)):
            continue
        strat = c.strategy + (f" {c.interval:g} m" if c.interval else " 1.4 m/s")
        out.append(
            f"| {c.accel} | {strat} | {'on' if c.bias_correction else 'off'} "
            f"| {fmt(stats.median(meas))} | {fmt(stats.median(norm))} "
            f"| {fmt(stats.median(meas, 'eps_v'))} | {fmt(stats.median(norm, 'eps_v'))} |"
        )
    return out


def budget_table(budget: dict) -> list[str]:
    from .budget import PAPER_60S

    out = [
        "| triad | axis | bias | paper's fig. 9 at 60 s | model at 60 s "
        "| navigator at rest, 60 s |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for triad, b in budget.items():
        sim, model = b["sim"], b["model"]
        unit, paper = PAPER_60S[triad]
        for i, ax in enumerate("xyz"):
            if triad == "accel":
                bias = f"{sim['bias'][i]:+.3f} m/s²"
                mod = f"{model['pos'][-1, i]:+.2f} m (α t²/2)"
                nav = f"{sim['pos'][-1, i]:+.2f} m (along {'XYZ'[i]})"
            else:
                bias = f"{math.degrees(sim['bias'][i]):+.3f} °/s"
                mod = f"{math.degrees(model['ang'][-1, i]):+.2f}° (ω t)"
                nav = f"{math.degrees(sim['ang'][-1, i]):+.2f}° ({('roll', 'pitch', 'yaw')[i]})"
            out.append(f"| {triad} | {ax} | {bias} | {paper[i]:g} {unit} | {mod} | {nav} |")
    for triad in ("fog", "vibration"):
        p = budget[triad]["sim"]["pos"][-1]
        mp = budget[triad]["model"]["pos"][-1]
        out.append(
            f"| {triad} | tilt → position | | – | {math.hypot(mp[0], mp[1]):.0f} m "
            f"(g ω t³/6, x and y) | {math.hypot(p[0], p[1]):.0f} m horizontal |"
        )
    return out


# ----------------------------------------------------------------- assumptions
def _doc(obj) -> str:
    """An object's docstring, or a text, on one line."""
    text = obj if isinstance(obj, str) else obj.__doc__
    return inspect.cleandoc(text or "").replace("\n", " ")


def assumptions() -> list[str]:
    from hal.sim import profile, sensors
    from ins import imupresets as presets

    out = ["### Sensor models (from the presets in `ins/imupresets.py`)", ""]
    for name, p in (
        ("ja5v", presets.JA5V),
        ("fog", presets.FOG),
        ("vibration_gyro", presets.VIBRATION_GYRO),
    ):
        out.append(f"- **{name}()**: {_doc(p.about)}")
    note = _doc(presets).split('About "resolution":')[-1].strip()
    out.append(f"- **About 'resolution'** (module note): {note}")
    out.append(f"- **Road vibration** (`Vibration`): {_doc(sensors.Vibration)}")
    out.append(f"- **Motion profile** (`hal/sim/profile.py`): {_doc(profile).split('Times in')[0]}")
    out += [
        "",
        "### Study assumptions (the paper does not say)",
        "",
        "- Route: the built-in `paper` route (`hal/routes/paper.toml`), 164 m inclined, about "
        "5.5 m of climb; the true initial heading is given to the navigator (the paper's X is "
        "magnetic north, set by hand); latitude 35.7° (Chiba), Earth rate and normal gravity "
        "modelled.",
        "- 10 s alignment standstill before the first go, 5 s at the end; ramps peak at "
        "0.8 m/s² (simulate() defaults).",
        "- Stops at multiples of the interval along the route, the last segment shorter "
        "(`insd simulate`'s spacing; the paper says 'arranged uniformly ... about N m').",
        "- Marks are the true moments motion starts and ends; a timing error shifts every "
        "mark by the same amount (early negative, late positive).",
        "- Nonstop 'with bias correction' means the biases measured over the whole alignment "
        "standstill are removed (the only rest a nonstop survey has); the paper does not say "
        "whether its nonstop runs (figs 5-6) were corrected. The speed study uses it on.",
        "- Bias correction window: the last 1 s before each go (the paper's 50 samples at 2 ms; "
        "we sample at 500 Hz, so 500 samples).",
        '- |g| is measured at the alignment standstill (`gravity="measured"`) unless the '
        "row says `g normal`.",
        "- eps_h/eps_v are the shared evaluation of `insd simulate`: the estimate at the "
        "sample of the final stop mark, which for stop-and-go is the end of the final "
        "segment after its ZUPT.",
        "- Trajectories in the figures are those of the first seed; nonstop curves are the "
        "real-time positions, stop-and-go curves the ZUPT-corrected ones.",
        "- Each configuration is run with seeds 1..N; every run is a fresh simulation "
        "(sensor noise, bias instability and road vibration draws differ per seed; the "
        "table-4 biases and the scale-factor and misalignment values are the same every run).",
    ]
    return out


def write_summary(path, stats: Stats, studies, budget, meta: dict, notes=()) -> None:
    lines = [
        "# insd: the paper's study in simulation",
        "",
        f"Command: `{meta['command']}`. {meta['runs']} runs ({meta['configs']} configurations x "
        f"{meta['seeds']} seeds), {meta['jobs']} processes, wall time {meta['wall']:.0f} s.",
        "",
        "eps_h: horizontal distance between the estimated and the true end point (the paper's "
        "definition); eps_v: the same vertically; max_h: the largest horizontal error along "
        "the ZUPT-corrected trajectory. Medians and 90th percentiles over the seeds, in metres.",
        "",
        "## The paper's conclusions",
        "",
    ]
    for text, verdict, evidence in conclusions(stats):
        v = {True: "**supported**", False: "**not supported**", None: "**not run**"}[verdict]
        lines += [f"- {text} {v}. {evidence}", ""]
    if notes:
        lines += ["### Notes", ""] + [f"- {n}" for n in notes] + [""]
    titles = {
        "speed": "Speed study (section 3.3, figs 5-6): nonstop",
        "interval": "Stop-interval study (section 3.4, fig. 7): 1.4 m/s, 5 s stays",
        "bias": "Bias-correction study (section 4, fig. 10)",
        "timing": "Mark timing study: stop-and-go 10 m, FOG",
        "gravity": "Gravity source: |g| measured at the alignment vs normal gravity (FOG, 1.4 m/s)",
    }
    for name, configs in studies.items():
        lines += [f"## {titles.get(name, name)}", ""] + config_table(stats, configs) + [""]
        if name == "timing":
            lines += timing_table(stats, configs) + [""]
        if name == "gravity":
            lines += ["Medians side by side:", ""] + gravity_table(stats, configs) + [""]
    if budget:
        lines += (
            [
                "## Bias error budget (fig. 9, table 4)",
                "",
                "Open-loop model (the paper's formulas) against the navigator at rest with only "
                "that triad's table-4 bias on (10 s alignment, then 60 s free inertial, no bias "
                "correction, normal gravity). See `fig9_budget.png`.",
                "",
            ]
            + budget_table(budget)
            + [""]
        )
    lines += ["## Assumptions", ""] + assumptions() + [""]
    lines += ["## Figures", ""] + [f"- `{f}`" for f in meta.get("figures", [])] + [""]
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
