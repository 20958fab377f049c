"""The adjustment study (``insd experiment adjust``): each route surveyed with the
default instrument (fog + JA-5V) and the smoother, once as the field sees it (each
segment smoothed at its stop) and once closed on a known point at its end and adjusted
as a whole (``insd simulate --known-ends``, ``daq.post.adjust``).

Scored per run at every stop of the final trajectory (the stay's mean position against
the truth's): the largest and the median horizontal error, and the stops' normalised
errors squared (expectation 2 horizontally, 1 vertically); the end point's misclosure
before adjustment. Medians over seeds.

With a peer (``peer``: a Python where gtsam imports, or "" for this one), each closed
survey is also adjusted by GTSAM (``daq.study.peer_gtsam``) on the same samples, marks,
known points and IMU description, scored at the same stops.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import tempfile
import time

import numpy as np

#: (label, route as ``--route`` names it, seeds by default)
ROUTES = (
    ("paper", "paper", 5),
    ("r10", "shared/routes/r10.toml", 5),
    ("r36", "shared/routes/r36.toml", 3),
)
COLUMNS = (
    "route",
    "seed",
    "closed",
    "by",
    "stops",
    "stops_max_h_m",
    "stops_median_h_m",
    "stops_max_v_m",
    "nees_h",
    "nees_v",
    "misclosure_h_m",
    "seconds",
)


def one(
    route: str, label: str, seed: int, closed: bool, interval: float, peer: str | None = None
) -> list[dict]:
    """One survey of ``route`` (a name or a TOML path), adjusted on its end (``closed``)
    or not: its row, with the stops' errors in ``_err_h`` and their distance along; and
    closed with a ``peer``, the peer's row of the same survey."""
    from daq.post.simulation import stream_survey
    from hal.sim import Scenario
    from ins.config import NavConfig

    nav = NavConfig()
    with tempfile.TemporaryDirectory(prefix="insd-adjust-") as tmp:
        table = os.path.join(tmp, "survey.csv") if closed and peer is not None else None
        t0 = time.perf_counter()
        _, _, out = stream_survey(
            nav,
            Scenario(route=route, seed=seed, interval=interval),
            known_ends=closed,
            stops=True,
            out=table,
        )
        seconds = time.perf_counter() - t0
        a, stops = out["adjustment"], out["_stops"]
        c = a["closures"][0] if a["closures"] else {}
        rows = [_row(label, seed, closed, a, c, stops, seconds, len(out["problems"]))]
        if table is not None:
            rows.append(_peer_row(label, seed, nav, out, c, stops, table, peer))
    return rows


def _row(label, seed, closed, a, c, stops, seconds, problems, by="insd") -> dict:
    return {
        "route": label,
        "seed": seed,
        "closed": closed,
        "by": by,
        "stops": a["stops"],
        "stops_max_h_m": a.get("stops_max_h"),
        "stops_median_h_m": a.get("stops_median_h"),
        "stops_max_v_m": a.get("stops_max_v"),
        "nees_h": a.get("stops_nees_h"),
        "nees_v": a.get("stops_nees_v"),
        "misclosure_h_m": c.get("misclosure_h"),
        "seconds": seconds,
        "problems": problems,
        "_err_h": [s["err_h"] for s in stops],
        "_along": [math.hypot(s["x_true"], s["y_true"]) for s in stops],
    }


def _peer_row(label, seed, nav, out, closure, stops, table, python) -> dict:
    """GTSAM on the survey's table: the same known points (the start's origin, the end's
    point), heading and IMU description insd had; scored at insd's stops (the peer's
    stays matched by their stop's time)."""
    from daq.study import peer_gtsam

    spec = nav.imu
    a, g = spec.accel, spec.gyro

    def walk(s):  # the bias instability as a random walk over its time, with the rrw
        tau = np.asarray(s.tau(), float) if s.bias_tau is not None else np.inf
        w = np.square(s.bias_instability) * 2.0 / tau + np.square(s.rate_random_walk)
        return float(np.sqrt(np.max(w)))

    job = {
        "table": table,
        "latitude": nav.origin.latitude,
        "heading": nav.heading,
        "heading_sigma": nav.heading_sigma,
        "known": [[closure["t"], *out["end_true"], closure["sigma"]]] if closure else [],
        "imu": {
            "accel_noise": float(np.max(a.noise_density)),
            "gyro_noise": float(np.max(g.noise_density)),
            "accel_walk": walk(a),
            "gyro_walk": walk(g),
            "accel_bias": float(np.max(spec.turn_on_sigma()[0])),
            "gyro_bias": float(np.max(spec.turn_on_sigma()[1])),
        },
        "keyframe_s": PEER_KEYFRAME_S,
    }
    if python:
        spec_path = os.path.join(os.path.dirname(table), "job.json")
        with open(spec_path, "w") as fh:
            json.dump(job, fh)
        r = subprocess.run(
            [python, "-I", peer_gtsam.__file__, spec_path],
            capture_output=True,
            text=True,
            timeout=3600,
        )
        if r.returncode:
            raise RuntimeError(f"the GTSAM peer failed in {python}: {r.stderr.strip()[-300:]}")
        got = json.loads(r.stdout)
    else:
        got = peer_gtsam.run(job)
    # the peer's stays are the marks'; insd's stops may start a little off them (the
    # marks refined on the data): matched by the nearest stop within a second
    t_peer = np.array([s[0] for s in got["stops"]])
    scored = []
    for s in stops:
        j = int(np.argmin(np.abs(t_peer - s["t_stop"]))) if len(t_peer) else -1
        if j >= 0 and abs(t_peer[j] - s["t_stop"]) < 1.0:
            e = np.array(got["stops"][j][2:5])
            tr = np.array([s["x_true"], s["y_true"], s["z_true"]])
            scored.append((math.hypot(*(e[:2] - tr[:2])), abs(e[2] - tr[2]), s))
    err_h = [x[0] for x in scored]
    row = _row(
        label,
        seed,
        True,
        {
            "stops": len(scored),
            "stops_max_h": max(err_h) if err_h else None,
            "stops_median_h": float(np.median(err_h)) if err_h else None,
            "stops_max_v": max(x[1] for x in scored) if scored else None,
        },
        {},
        [x[2] for x in scored],
        got["seconds"],
        0,
        by=f"gtsam {got['gtsam']}",
    )
    row["_err_h"] = err_h
    row["peak_rss_mb"] = got["peak_rss_mb"]
    return row


#: s between the peer's keyframes (its preintegrated IMU factors)
PEER_KEYFRAME_S = 0.2


def resolve(route: str) -> str:
    """A route of ``ROUTES``: a name of the package, or a file of the repository's
    ``shared/routes`` (beside the checkout, or under it)."""
    if not route.endswith(".toml"):
        return route
    here = os.path.dirname(os.path.abspath(__file__))
    for base in (os.path.join(here, "..", "..", ".."), os.path.join(here, "..", "..")):
        p = os.path.normpath(os.path.join(base, route))
        if os.path.exists(p):
            return p
    raise FileNotFoundError(f"{route}: not found beside the checkout")


def run(
    routes=None,
    seeds: int | None = None,
    interval: float = 10.0,
    pool=None,
    progress=None,
    peer: str | None = None,
) -> tuple[list[dict], list[str]]:
    """Every route (labels of ``ROUTES``, default all), seed and closed/open: the rows
    and the notes (a route that cannot be had); ``peer`` (a Python, "" for this one):
    GTSAM on each closed survey too."""
    jobs, notes = [], []
    for label, route, n in ROUTES:
        if routes is not None and label not in routes:
            continue
        try:
            path = resolve(route)
        except FileNotFoundError as e:
            notes.append(f"{label}: {e}")
            continue
        for seed in range(1, (seeds or n) + 1):
            for closed in (False, True):
                jobs.append((path, label, seed, closed, interval, peer if closed else None))
    rows = []
    if pool is None:
        for i, j in enumerate(jobs):
            rows += one(*j)
            if progress:
                progress(i + 1, len(jobs))
    else:
        futures = [pool.submit(one, *j) for j in jobs]
        for i, f in enumerate(futures):
            rows += f.result()
            if progress:
                progress(i + 1, len(jobs))
    return rows, notes


def table(rows: list[dict]) -> list[dict]:
    """Per route and open/closed: the medians over seeds."""
    out = []
    peers = sorted({r["by"] for r in rows if r["by"] != "insd"})
    for label, _, _ in ROUTES:
        for closed, by in ((False, "insd"), (True, "insd"), *((True, p) for p in peers)):
            sub = [
                r for r in rows if r["route"] == label and r["closed"] == closed and r["by"] == by
            ]
            if not sub:
                continue

            def med(k, sub=sub):
                v = [r[k] for r in sub if r[k] is not None]
                return float(np.median(v)) if v else None

            out.append(
                {
                    "route": label,
                    "adjusted": (
                        "closed on its end"
                        if closed and by == "insd"
                        else f"closed on its end, {by} (peer)"
                        if closed
                        else "segments smoothed (the field's)"
                    ),
                    "seeds": len(sub),
                    "stops": sub[0]["stops"],
                    **{
                        f"{k}_median": med(k)
                        for k in (
                            "stops_max_h_m",
                            "stops_median_h_m",
                            "nees_h",
                            "nees_v",
                            "seconds",
                        )
                    },
                    "misclosure_h_m_median": med("misclosure_h_m") if closed else None,
                    "peak_rss_mb_median": med("peak_rss_mb") if by != "insd" else None,
                }
            )
    return out


def markdown(tab: list[dict], command: str) -> str:
    def f(v, d=3):
        return "–" if v is None else f"{v:.{d}f}"

    lines = [
        "| route | trajectory | seeds | stops | largest error at a stop (m) | median "
        "error at the stops (m) | NEES_h (2) | NEES_v (1) | end misclosure (m) | s |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for t in tab:
        lines.append(
            f"| {t['route']} | {t['adjusted']} | {t['seeds']} | {t['stops']} | "
            f"{f(t['stops_max_h_m_median'])} | {f(t['stops_median_h_m_median'])} | "
            f"{f(t['nees_h_median'], 2)} | {f(t['nees_v_median'], 2)} | "
            f"{f(t['misclosure_h_m_median'])} | {f(t['seconds_median'], 1)} |"
        )
    if any(t["peak_rss_mb_median"] is not None for t in tab):
        lines += [
            "",
            "The peer's seconds are its own process's (reading the table, building the graph, "
            "solving), insd's the whole simulated survey's; the peer's peak memory (MB): "
            + ", ".join(
                f"{t['route']} {t['peak_rss_mb_median']:.0f}"
                for t in tab
                if t["peak_rss_mb_median"] is not None
            )
            + ".",
        ]
    lines += [
        "",
        "Medians over seeds; fog + JA-5V, 1.4 m/s, stops every 10 m, the smoother; "
        "errors at each stay's mean position against the truth's.",
        "",
        f"Made by `{command}`.",
    ]
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: str) -> None:
    """Per route (seed 1): the horizontal error at each stop against its distance from
    the start, open and closed."""
    from daq.extras import need

    matplotlib = need("matplotlib", "drawing the figures")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [r for r, _, _ in ROUTES if any(x["route"] == r for x in rows)]
    fig, axes = plt.subplots(len(labels), 1, figsize=(8.0, 3.0 * len(labels)), squeeze=False)
    for ax, label in zip(axes[:, 0], labels, strict=True):
        peers = sorted({x["by"] for x in rows if x["by"] != "insd"})
        for closed, by, style, name in (
            (False, "insd", "o-", "segments smoothed at each stop"),
            (True, "insd", "s-", "closed on the end point, adjusted whole"),
            *((True, p, "^--", f"the same by {p} (peer)") for p in peers),
        ):
            r = next(
                (
                    x
                    for x in rows
                    if x["route"] == label
                    and x["seed"] == 1
                    and x["closed"] == closed
                    and x["by"] == by
                ),
                None,
            )
            if r is not None:
                ax.plot(r["_along"], r["_err_h"], style, ms=3, lw=1, label=name)
        ax.set_title(f"{label} route, seed 1", fontsize=10)
        ax.set_xlabel("stop's distance from the start (m)")
        ax.set_ylabel("horizontal error\nat the stop (m)")
        ax.grid(True, alpha=0.4)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(
    out_dir: str, rows: list[dict], notes: list[str], command: str, figures: bool = True
) -> str:
    """rows.json (with each stop's error), adjust.csv, adjust.md (returned), adjust.png."""
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "rows.json"), "w") as fh:
        json.dump({"rows": rows, "notes": notes, "command": command}, fh, indent=1)
    with open(os.path.join(out_dir, "adjust.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS), extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    md = markdown(table(rows), command) + "".join(f"\nNote: {n}\n" for n in notes)
    with open(os.path.join(out_dir, "adjust.md"), "w") as fh:
        fh.write(md)
    if figures:
        figure(rows, os.path.join(out_dir, "adjust.png"))
    return md
