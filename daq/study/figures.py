"""PNG figures of the study, in the spirit of the paper's (matplotlib, Agg).

Plan views plot X (north) up and Y (west) to the left, as a map; the true route is
drawn thick black, as in the paper.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .configs import GYROS, INTERVALS, SPEEDS, nonstop, stop_strategies, stopgo

GYRO_NAMES = {"fog": "fiber-optic gyros (JG-35FD)", "vibration": "vibration gyros (ENV-05A)"}


class FiguresUnavailable(RuntimeError):
    pass


def _plt():
    try:
        import matplotlib
    except ImportError as e:  # pragma: no cover - depends on the install
        raise FiguresUnavailable(
            "the figures need matplotlib, the 'study' extra (pip install 'insd[study]'); "
            "results.csv and summary.md are written without them"
        ) from e
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _plan(ax, pos, **kw):
    """Map view: easting (-Y) to the right, northing (X) up."""
    ax.plot(-pos[:, 1], pos[:, 0], **kw)


def _plan_axes(ax, title):
    ax.set_xlabel("easting −Y (m)")
    ax.set_ylabel("northing X (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    ax.set_title(title, fontsize=10)


def _truth(ax, track):
    _plan(ax, track["true"], color="black", lw=4, label="true route", zorder=1)


def fig5(plt, tracks, path):
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    for ax, g in zip(axes, GYROS, strict=True):
        colours = ("tab:blue", "tab:orange", "tab:green")
        for (name, v), col in zip(SPEEDS.items(), colours, strict=True):
            tr = tracks.get(nonstop(v, gyro=g))
            if tr is None:
                continue
            if name == "slow":
                _truth(ax, tr)
            _plan(ax, tr["est"], color=col, lw=1.2, label=f"{name} {v:g} m/s", zorder=2)
        _plan_axes(ax, f"({'ab'[GYROS.index(g)]}) nonstop, {GYRO_NAMES[g]}")
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 5: estimated trajectories in plan, nonstop strategy (seed 1)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig6(plt, stats, path):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, g in zip(axes, GYROS, strict=True):
        vs = list(SPEEDS.values())
        meds = []
        for v in vs:
            c = nonstop(v, gyro=g)
            vals = stats.values(c) if stats.has(c) else np.array([])
            ax.plot(np.full(vals.size, v), vals, "o", mfc="none", color="tab:blue", alpha=0.7)
            meds.append(np.median(vals) if vals.size else np.nan)
        ax.plot(vs, meds, "-s", color="tab:red", label="median")
        ax.set_yscale("log")
        ax.set_xlabel("moving speed (m/s)")
        ax.set_ylabel("horizontal discrepancy ε_h (m)")
        ax.set_title(f"({'ab'[GYROS.index(g)]}) {GYRO_NAMES[g]}", fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("Fig. 6: ε_h against speed, nonstop strategy (one point per seed)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig7(plt, tracks, path):
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5))
    sg = stop_strategies()[0]
    for ax, g in zip(axes, GYROS, strict=True):
        ns, st = tracks.get(nonstop(1.4, gyro=g)), tracks.get(stopgo(10.0, sg, gyro=g))
        ref = st or ns
        if ref is None:
            continue
        _truth(ax, ref)
        lim = _limits(ref["true"], st["est"] if st else None)
        if st:
            _plan(ax, st["est"], color="tab:red", lw=1.2, label="stop-and-go, 10 m", zorder=3)
        if ns:
            _plan(ax, ns["est"], color="tab:blue", lw=1.2, ls=":", label="nonstop, 1.4 m/s")
        _plan_axes(ax, f"({'ab'[GYROS.index(g)]}) {GYRO_NAMES[g]}")
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlim(*lim[0])
        ax.set_ylim(*lim[1])
        ax.legend(fontsize=8, loc="best")
    fig.suptitle(
        "Fig. 7: stop-and-go (10 m stops, 5 s stays) vs nonstop, 1.4 m/s (seed 1; the "
        "nonstop curve may leave the frame)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _limits(true, est=None, margin=15.0, width_per_height=1.25):
    """Plan limits around the route (and ``est``), widened to the panel's shape."""
    pts = true if est is None else np.vstack([true, est])
    e, n = -pts[:, 1], pts[:, 0]
    ylim = (n.min() - margin, n.max() + margin)
    half = max(e.max() - e.min() + 2 * margin, width_per_height * (ylim[1] - ylim[0])) / 2
    mid = (e.max() + e.min()) / 2
    return (mid - half, mid + half), ylim


def fig_interval(plt, stats, path, intervals=INTERVALS):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    # colour: the gyro; line and marker: the strategy (a dash alone is lost in a legend)
    styles = (("-", "o", "full"), ("--", "s", "none"), ("-.", "^", "full"))
    for s, (ls, mk, fill) in zip(stop_strategies(), styles, strict=False):
        for g, col in zip(GYROS, ("tab:blue", "tab:red"), strict=True):
            cs = [stopgo(d, s, gyro=g) for d in intervals]
            if not all(stats.has(c) for c in cs):
                continue
            med = [stats.median(c) for c in cs]
            p90 = [stats.p90(c) for c in cs]
            ax.plot(
                intervals,
                med,
                ls,
                marker=mk,
                fillstyle=fill,
                markersize=6,
                color=col,
                label=f"{s}, {g} (median)",
            )
            ax.fill_between(intervals, med, p90, color=col, alpha=0.12)
    for g, col in zip(GYROS, ("tab:blue", "tab:red"), strict=True):
        c = nonstop(1.4, gyro=g)
        if stats.has(c):
            ax.axhline(stats.median(c), color=col, ls=":", label=f"nonstop 1.4 m/s, {g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(intervals)
    ax.set_xticklabels([f"{d:g}" for d in intervals])
    ax.xaxis.set_minor_formatter(plt.NullFormatter())
    ax.set_xlabel("stop interval (m)")
    ax.set_ylabel("horizontal discrepancy ε_h (m)")
    ax.set_title(
        "ε_h against stop interval, 1.4 m/s (band: median to 90th percentile)", fontsize=10
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, handlelength=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig9(plt, budget, path):
    fig, axes = plt.subplots(2, 3, figsize=(14, 8))
    cols = ("tab:blue", "tab:orange", "tab:green")
    for j, triad in enumerate(("accel", "fog", "vibration")):
        b = budget[triad]
        t, sim, model = b["t"], b["sim"], b["model"]
        ax = axes[0, j]
        for i, ax_name in enumerate("XYZ"):
            ax.plot(t, sim["pos"][:, i], color=cols[i], lw=2, label=f"navigator, {ax_name}")
        for i, ax_name in enumerate("XYZ"):
            if triad == "accel":
                lab = f"α t²/2, {'xyz'[i]} bias"
            elif i < 2:
                lab = f"{'+-'[i]}g ω t³/6 along {ax_name}, {'yx'[i]} bias"
            else:
                continue
            ax.plot(t, model["pos"][:, i], color=cols[i], ls="--", lw=1, label=lab)
        ax.set_xlabel("elapsed time (s)")
        ax.set_ylabel("position error (m)")
        name = {
            "accel": "accelerometer biases",
            "fog": "FOG biases",
            "vibration": "vibration-gyro biases",
        }
        ax.set_title(f"position error, only the {name[triad]}", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
        ax = axes[1, j]
        for i, nm in enumerate(("roll", "pitch", "yaw")):
            ax.plot(t, np.degrees(sim["ang"][:, i]), color=cols[i], lw=2, label=f"navigator, {nm}")
        if model["ang"] is not None:
            for i, a in enumerate("xyz"):
                ax.plot(
                    t,
                    np.degrees(model["ang"][:, i]),
                    color=cols[i],
                    ls="--",
                    lw=1,
                    label=f"ω t, {a} bias",
                )
        ax.set_xlabel("elapsed time (s)")
        ax.set_ylabel("angle error (°)")
        ax.set_title(f"angle error, only the {name[triad]}", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(
        "Fig. 9: error from the table-4 biases alone, at rest: the paper's open-loop curves "
        "(dashed) and the simulator + navigator (solid)",
        fontsize=11,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig10(plt, tracks, path, gyro="fog"):
    from ins.metrics import horizontal_distance

    sg = stop_strategies()[0]
    on, off = (
        tracks.get(stopgo(10.0, sg, gyro=gyro)),
        tracks.get(stopgo(10.0, sg, gyro=gyro, bias_correction=False)),
    )
    if on is None or off is None:
        return
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 5.5))
    _truth(a, on)
    _plan(a, on["est"], color="tab:red", lw=1.2, label="with bias correction", zorder=3)
    _plan(a, off["est"], color="tab:blue", lw=1.2, ls="--", label="without bias correction")
    _plan_axes(a, f"(a) plan, stop-and-go 10 m, {GYRO_NAMES[gyro]}")
    a.legend(fontsize=8)
    b.plot(
        horizontal_distance(on["true"]), on["true"][:, 2], color="black", lw=4, label="true route"
    )
    for tr, col, ls, lab in ((on, "tab:red", "-", "with"), (off, "tab:blue", "--", "without")):
        b.plot(
            horizontal_distance(tr["est"]),
            tr["est"][:, 2],
            color=col,
            ls=ls,
            lw=1.2,
            label=f"{lab} bias correction",
        )
    b.set_xlabel("horizontal distance along the trajectory (m)")
    b.set_ylabel("elevation Z (m)")
    b.set_title("(b) elevation against horizontal distance", fontsize=10)
    b.grid(True, alpha=0.3)
    b.legend(fontsize=8)
    fig.suptitle("Fig. 10: effect of the bias correction with the stop-and-go strategy (seed 1)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_timing(plt, stats, configs, path):
    fig, ax = plt.subplots(figsize=(7, 4.5))
    base = [c for c in configs if c.mark_error == 0.0]
    for sign, col, lab in ((-1, "tab:blue", "early"), (1, "tab:red", "late")):
        cs = sorted(
            (c for c in configs if c.mark_error * sign > 0), key=lambda c: abs(c.mark_error)
        )
        cs = [c for c in cs if stats.has(c)]
        x = [abs(c.mark_error) * 1000 for c in cs]
        ax.plot(x, [stats.median(c) for c in cs], "-o", color=col, label=f"{lab} marks, median")
        ax.plot(x, [stats.p90(c) for c in cs], ":", color=col, label=f"{lab} marks, p90")
    if base and stats.has(base[0]):
        ax.axhline(stats.median(base[0]), color="black", ls="--", label="exact marks, median")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("mark timing error |Δt| (ms)")
    ax.set_ylabel("horizontal discrepancy ε_h (m)")
    ax.set_title("Stop-and-go 10 m, FOG: ε_h against the stop/go mark timing error", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_figures(out: Path, stats, tracks, budget, studies) -> list[str]:
    """Every figure into ``out``; returns the file names written."""
    plt = _plt()
    out = Path(out)
    made = []

    def save(name, fn, *args):
        fn(plt, *args, out / name)
        if (out / name).exists():
            made.append(name)

    save("fig5_plan_nonstop_speeds.png", fig5, tracks)
    save("fig6_eps_h_vs_speed.png", fig6, stats)
    save("fig7_plan_stopgo_vs_nonstop.png", fig7, tracks)
    save(
        "fig7b_eps_h_vs_interval.png",
        lambda p, s, path: fig_interval(
            p,
            s,
            path,
            sorted({c.interval for c in studies.get("interval", []) if c.interval}) or INTERVALS,
        ),
        stats,
    )
    if budget:
        save("fig9_bias_budget.png", fig9, budget)
    save("fig10_bias_correction.png", fig10, tracks)
    if studies.get("timing"):
        save("fig_timing.png", lambda p, s, path: fig_timing(p, s, studies["timing"], path), stats)
    return made


__all__ = ["FiguresUnavailable", "write_figures"]
