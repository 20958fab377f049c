"""The real-data study: insd's strategies, and a peer where one can run, on the public
recordings with truth of ``daq.post.realdata`` (a foot-mounted MEMS IMU on a 2x20 m
walk; a car's GNSS/INS over 3.7 km).

Each insd run is what ``insd replay TABLE --json`` does (``daq.post.postprocess
.navigate_file`` with the table's marks), navigated with the settings the recording's
meta gives (heading, latitude, IMU preset, no NHC for the foot, ...) and the strategy;
its exit status is replay's (2: the table refused, or an alignment under align_min: its
positions invalid, no errors scored). The peer on the foot is gaitmap's RtsKalman
(``daq.study.peer_gaitmap``), in-process where gaitmap imports, else in the Python
given (``--peer-python``, ``$INSD_PEER_PYTHON``), else skipped with a note.

Scored per run, all in metres, horizontal errors in the plane of X and Y:

- ``end_h``, ``end_v``: the last sample (the foot: standing at the end of the walk) or,
  for the car, the last 1 Hz fix, against the truth;
- the foot: ``stance_h_median``, ``stance_h_max`` over the mid-stances of the motion
  capture's gait events (29 or 30 a foot), after turning the trajectory about the start
  by the yaw that best fits its first 5 mid-stances to the truth's (``yaw_fit_deg``: the
  sensor sits on the shoe's side, some degrees off the toe-heel line that gives the
  start heading);
- the car: ``ref_h_median``, ``ref_h_max`` over the 1 Hz fixes (no fit: the heading
  given is the truth's own);
- ``max_h`` over every sample, raw; ``sigma_h``, ``sigma_v`` the 1-sigma the strategy
  reports at the last sample (none where it gives none) and the end errors over them.
"""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from daq.post import realdata
from ins.config import NavConfig, Strategy
from ins.navigator import fatal_problem

PEER = "gaitmap RtsKalman"
COLUMNS = (
    "recording",
    "method",
    "imu",
    "rc",
    "status",
    "problems",
    "end_h_m",
    "end_v_m",
    "stance_h_median_m",
    "stance_h_max_m",
    "yaw_fit_deg",
    "ref_h_median_m",
    "ref_h_max_m",
    "max_h_m",
    "sigma_h_m",
    "sigma_v_m",
    "end_h_over_sigma_h",
    "end_v_over_sigma_v",
    "samples",
    "seconds",
)


@dataclass
class Run:
    """One method on one recording: its row of results.csv and its trajectory (t, pos)
    for the figure (None where it failed)."""

    row: dict
    t: np.ndarray | None = None
    pos: np.ndarray | None = None
    notes: list = field(default_factory=list)
    series: tuple | None = None  # (t, horizontal error) at the reference points


class _Collector:
    """A sink of ``navigate_file``: every final sample's time, corrected position, 1-sigma
    and truth."""

    def __init__(self) -> None:
        self.parts: dict[str, list] = {k: [] for k in ("t", "pos", "sh", "sv", "truth")}

    def rows(self, done, truth) -> None:
        p = self.parts
        p["t"].append(np.array(done.states.t, float))
        p["pos"].append(np.array(done.pos, float))
        p["sh"].append(np.array(done.sigma_h, float))
        p["sv"].append(np.array(done.sigma_v, float))
        p["truth"].append(
            np.full((len(done), 3), np.nan) if truth is None else np.array(truth, float)
        )

    def arrays(self) -> dict:
        empty = {"pos": (0, 3), "truth": (0, 3)}
        return {
            k: np.concatenate(v) if v else np.empty(empty.get(k, 0)) for k, v in self.parts.items()
        }


def nav_config(meta: dict, strategy: str) -> NavConfig:
    """The navigation of a recording (its meta's ``nav``) with ``strategy``."""
    from hal.imufile import resolve_imu

    nav = dict(meta["nav"])
    fields = {
        "strategy": Strategy(strategy),
        "imu": resolve_imu(nav.pop("imu")),
        "origin": {"latitude": nav.pop("latitude")},
    }
    return NavConfig(**fields, **nav)


def run_insd(rec: realdata.Recording, strategy: str) -> Run:
    """``insd replay`` of the recording's table with ``strategy``, scored."""
    from daq.post.postprocess import navigate_file
    from daq.record.tables import TableError
    from ins.marks import MarkError

    meta = rec.meta
    row = {"recording": rec.name, "method": strategy, "imu": meta["nav"]["imu"]}
    sink = _Collector()
    t0 = time.perf_counter()
    try:
        cfg = nav_config(meta, strategy)
        out, reader = navigate_file(rec.table, cfg, sinks=[sink])
    except (OSError, TableError, MarkError, ValueError) as e:
        row |= {"rc": 2, "status": f"error: {e}", "seconds": time.perf_counter() - t0}
        return Run(row)
    row["seconds"] = time.perf_counter() - t0
    problems = reader.notes + out["problems"]
    row["problems"] = len(problems)
    short = fatal_problem(problems)
    if short:
        row |= {"rc": 2, "status": short}
        return Run(row, notes=problems)
    a = sink.arrays()
    row |= {"rc": 0, "status": "ok", "samples": len(a["t"])}
    row |= score(meta, a["t"], a["pos"], a["truth"], a["sh"][-1], a["sv"][-1])
    return Run(row, a["t"], a["pos"], problems, row.pop("_series"))


def score(meta: dict, t, pos, truth, sigma_h=np.nan, sigma_v=np.nan) -> dict:
    """The errors of a trajectory (t, pos (n, 3)) against the truth per sample ``truth``
    (n, 3) and the recording's reference points (see the module doc); ``_series`` the
    (t, horizontal error) at those points."""
    out: dict = {"_series": None}
    ok = np.isfinite(pos).all(axis=1) & np.isfinite(truth).all(axis=1)
    if ok.any():
        out["max_h_m"] = float(np.hypot(*(pos[ok, :2] - truth[ok, :2]).T).max())
    ref = meta["reference"]
    if ref["kind"] == "stances":
        k = np.searchsorted(t, np.asarray(ref["samples"]) / meta["rate_hz"] - 1e-6)
        k = k[k < len(t)]
        e, h = pos[k, :2], truth[k, :2]
        good = np.isfinite(e).all(axis=1)
        e, h = e[good], h[good]
        if len(e):
            a, b = e[:5], h[:5]
            yaw = math.atan2(
                float((a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]).sum()), float((a * b).sum())
            )
            c, s = math.cos(yaw), math.sin(yaw)
            err = np.hypot(*(e @ np.array([[c, -s], [s, c]]).T - h).T)
            out |= {
                "stance_h_median_m": float(np.median(err)),
                "stance_h_max_m": float(err.max()),
                "yaw_fit_deg": math.degrees(yaw),
                "_series": (t[k[good]], err),
            }
        d = pos[-1] - truth[-1]
    else:
        tr, xyz = np.asarray(ref["t"]), np.asarray(ref["xyz"])
        sel = (tr >= t[0]) & (tr <= t[-1])
        tr, xyz = tr[sel], xyz[sel]
        est = np.column_stack([np.interp(tr, t, pos[:, j]) for j in range(3)])
        err = np.hypot(*(est[:, :2] - xyz[:, :2]).T)
        if np.isfinite(err).any():
            out |= {
                "ref_h_median_m": float(np.nanmedian(err)),
                "ref_h_max_m": float(np.nanmax(err)),
                "_series": (tr, err),
            }
        d = est[-1] - xyz[-1]
    out["end_h_m"], out["end_v_m"] = float(math.hypot(d[0], d[1])), float(abs(d[2]))
    sigma_h, sigma_v = float(sigma_h), float(sigma_v)
    if math.isfinite(sigma_h) and sigma_h > 0:
        out |= {"sigma_h_m": sigma_h, "end_h_over_sigma_h": out["end_h_m"] / sigma_h}
    if math.isfinite(sigma_v) and sigma_v > 0:
        out |= {"sigma_v_m": sigma_v, "end_v_over_sigma_v": out["end_v_m"] / sigma_v}
    return out


# ---------------------------------------------------------------------------- the peer


def peer_python(given: str | None = None) -> str | None:
    """The Python the peer runs in: ``given``, else ``$INSD_PEER_PYTHON``, else None
    (in-process, where gaitmap imports)."""
    return given or os.environ.get("INSD_PEER_PYTHON") or None


def run_peer(recs: list[realdata.Recording], python: str | None = None) -> tuple[list[Run], str]:
    """The peer on the foot recordings ``recs``: its runs, and a note of how it ran (or
    why it did not: then no runs)."""
    from daq.study import peer_gaitmap

    if not recs:
        return [], ""
    python = peer_python(python)
    with tempfile.TemporaryDirectory(prefix="insd-peer-") as tmp:
        jobs = [
            {
                "table": str(r.table),
                "out": os.path.join(tmp, f"{r.name}.csv"),
                "heading": r.meta["nav"]["heading"],
                "rate": r.meta["rate_hz"],
            }
            for r in recs
        ]
        t0 = time.perf_counter()
        if python is None:
            try:
                import gaitmap  # noqa: F401
            except ImportError as e:
                return [], (
                    f"peer ({PEER}) skipped: gaitmap does not import here ({e}); "
                    "give --peer-python or $INSD_PEER_PYTHON, a Python with "
                    f"gaitmap=={peer_gaitmap.VERSION}"
                )
            try:
                results = [peer_gaitmap.run(j["table"], j["heading"], j["rate"]) for j in jobs]
            except Exception as e:  # the peer's own failure: a note, not the study's
                return [], f"peer ({PEER}) failed in-process: {type(e).__name__}: {e}"
            how = f"{PEER} (gaitmap {results[0]['gaitmap']}) in-process"
            rc, tracks = 0, [(r["t"], r["pos"], r["zupts"]) for r in results]
        else:
            spec = os.path.join(tmp, "jobs.json")
            with open(spec, "w") as fh:
                json.dump(jobs, fh)
            try:
                # isolated (-I): the script's folder, insd's modules, is not on its path
                done = subprocess.run(
                    [python, "-I", peer_gaitmap.__file__, spec],
                    capture_output=True,
                    text=True,
                    timeout=900,
                )
            except (OSError, subprocess.TimeoutExpired) as e:
                return [], f"peer ({PEER}) skipped: {python}: {e}"
            rc = done.returncode
            if rc != 0:
                last = (done.stderr.strip().splitlines() or ["no output"])[-1]
                return [], f"peer ({PEER}) failed in {python} (exit status {rc}): {last}"
            info = json.loads(done.stdout.strip().splitlines()[-1])
            how = f"{PEER} (gaitmap {info[0]['gaitmap']}) in {python}"
            tracks = []
            for j, inf in zip(jobs, info, strict=True):
                a = np.loadtxt(j["out"], delimiter=",", skiprows=1)
                tracks.append((a[:, 0], a[:, 1:4], inf["zupts"]))
        seconds = (time.perf_counter() - t0) / len(recs)
        runs = []
        for rec, (t, pos, zupts) in zip(recs, tracks, strict=True):
            truth = _table_truth(rec.table)
            row = {
                "recording": rec.name,
                "method": PEER,
                "imu": "-",
                "rc": rc,
                "status": f"ok ({zupts} ZUPT regions)",
                "problems": 0,
                "samples": len(t),
                "seconds": seconds,
            }
            row |= score(rec.meta, t, pos, truth)
            runs.append(Run(row, t, pos, series=row.pop("_series")))
    return runs, how


def _table_truth(path) -> np.ndarray:
    from daq.record.tables import read_samples

    return read_samples(path).truth


# ---------------------------------------------------------------------------- the study


def run_study(
    names, strategies=None, peer: bool = True, python: str | None = None, cache=None, progress=None
) -> dict:
    """Every recording of ``names`` (fetched and converted; one that cannot be had is
    noted and left out), each with ``strategies`` (default: its meta's) and the peer where
    it applies. Returns {"runs": {name: [Run]}, "recordings": {name: Recording},
    "notes": [str], "peer": str}."""
    recs, notes = {}, []
    for name in names:
        try:
            recs[name] = realdata.convert(name, cache)
        except realdata.Unavailable as e:
            notes.append(f"not run: {e}")
    runs: dict[str, list[Run]] = {n: [] for n in recs}
    todo = [(n, s) for n, r in recs.items() for s in (strategies or r.meta["strategies"])]
    for i, (name, s) in enumerate(todo):
        runs[name].append(run_insd(recs[name], s))
        if progress:
            progress(i + 1, len(todo))
    how = ""
    feet = [r for r in recs.values() if r.meta.get("peer")]
    if peer and feet:
        peer_runs, how = run_peer(feet, python)
        if not peer_runs:
            notes.append(how)
        for r in peer_runs:
            runs[r.row["recording"]].append(r)
    elif feet:
        how = f"peer ({PEER}) not run (--no-peer)"
        notes.append(how)
    return {"runs": runs, "recordings": recs, "notes": notes, "peer": how}


def rows(study: dict) -> list[dict]:
    """One dict per run, the columns of results.csv; a figure not to be had is None."""

    def cell(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v

    return [{k: cell(r.row.get(k)) for k in COLUMNS} for rs in study["runs"].values() for r in rs]


def write_csv(path, table: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(COLUMNS))
        w.writeheader()
        for r in table:
            w.writerow(
                {
                    k: ("" if v is None else f"{v:.6g}" if isinstance(v, float) else v)
                    for k, v in r.items()
                }
            )


def _cell(v, digits: int = 3) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "–"
        return f"{v:.{digits}g}" if abs(v) < 100 else f"{v:.0f}"
    return str(v)


def markdown(study: dict, command: str = "") -> str:
    """summary.md: what each recording is, the table per recording, the notes, the
    command."""
    lines = ["# insd on real recordings with truth", ""]
    for name, rec in study["recordings"].items():
        m = rec.meta
        nav = ", ".join(
            f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}" for k, v in m["nav"].items()
        )
        lines += [
            f"## {name}",
            "",
            f"- sensor: {m['sensor']}",
            f"- source: {m['source']} (archive sha256 {m['archive_sha256'][:12]}…)",
            f"- licence: {m['licence']}",
            f"- data: {m['samples']} samples at {m['rate_hz']:.4g} Hz, "
            f"{m['duration_s']:.1f} s, truth path {m['path_length_m']:.1f} m; "
            f"marks: {m['marks']}",
            f"- truth: {m['truth']}",
            f"- scored at: {m['reference']['what']}",
            f"- navigated with: {nav}",
            "",
        ]
        foot = m["reference"]["kind"] == "stances"
        head = ["method", "rc", "problems", "end_h", "end_v"]
        head += (
            ["stance_h median", "stance_h max", "yaw fit °"]
            if foot
            else ["ref_h median", "ref_h max"]
        )
        head += ["max_h", "sigma_h", "sigma_v", "end_h/sigma_h", "end_v/sigma_v", "s"]
        keys = ["method", "rc", "problems", "end_h_m", "end_v_m"]
        keys += (
            ["stance_h_median_m", "stance_h_max_m", "yaw_fit_deg"]
            if foot
            else ["ref_h_median_m", "ref_h_max_m"]
        )
        keys += [
            "max_h_m",
            "sigma_h_m",
            "sigma_v_m",
            "end_h_over_sigma_h",
            "end_v_over_sigma_v",
            "seconds",
        ]
        lines += ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
        statuses = []
        for r in study["runs"][name]:
            lines.append("| " + " | ".join(_cell(r.row.get(k)) for k in keys) + " |")
            if r.row.get("status") != "ok":
                statuses.append(f"- {r.row['method']}: {r.row.get('status')}")
        lines += [""] + statuses + ([""] if statuses else [])
        lines += [f"![{name}]({name}.png)", ""]
    lines += [
        "Errors in m (end_h/end_v: the foot's last sample, the car's last 1 Hz fix; "
        "stance_h: the mid-stances, yaw-fitted on the first 5; ref_h: the 1 Hz fixes; "
        "max_h: every sample, raw); sigma: the 1-sigma the strategy reports at the "
        "last sample; rc: insd replay's exit status (2: positions invalid, not "
        "scored); s: the run's seconds.",
        "",
    ]
    if study["peer"]:
        lines += [f"Peer: {study['peer']}.", ""]
    for n in study["notes"]:
        lines.append(f"- note: {n}")
    if study["notes"]:
        lines.append("")
    if command:
        lines += ["Made by", "", f"    {command}", ""]
    return "\n".join(lines)


#: a colour and a line style per method, the same in every figure
_STYLE = {
    "stop-and-go": ("C0", "-"),
    "smoother": ("C1", "--"),
    "nonstop": ("C2", ":"),
    PEER: ("C3", "-."),
}


def figure(study: dict, name: str, path) -> None:
    """One recording: above, the plan view in metres, the truth and each method's
    trajectory (the car: east, -Y, across and north, X, up; the foot: the lab's x across
    and y up, each trajectory turned about the start by its fitted yaw, as the stances
    are scored), a method leaving the truth's neighbourhood cut at the frame and said so
    in the legend; below, each method's horizontal error at the reference points (the
    foot's mid-stances, the car's 1 Hz fixes) against time."""
    from daq.extras import need

    matplotlib = need("matplotlib", "drawing the figures")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rec = study["recordings"][name]
    m = rec.meta
    foot = m["kind"] == "foot"

    def plane(p, yaw_deg=None):
        if foot:
            xy = p[:, :2]
            if yaw_deg is not None and math.isfinite(yaw_deg):
                c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
                xy = xy @ np.array([[c, -s], [s, c]]).T
            return xy[:, 0], xy[:, 1]
        return -p[:, 1], p[:, 0]

    truth = _table_truth(rec.table)
    u, v = plane(truth)
    lo = np.array([np.nanmin(u), np.nanmin(v)])
    hi = np.array([np.nanmax(u), np.nanmax(v)])
    pad = max(0.12 * float((hi - lo).max()), 1.0)
    lo, hi = lo - pad, hi + pad
    fig, (ax, ex) = plt.subplots(
        2,
        1,
        figsize=(11.0, 8.0) if foot else (9.0, 12.0),
        gridspec_kw={"height_ratios": (1.0, 0.8) if foot else (2.2, 1.0)},
    )
    ax.plot(
        u,
        v,
        color="black",
        lw=3.5,
        alpha=0.3,
        label=f"truth ({'heel marker, motion capture' if foot else 'OXTS position, 1 Hz'})",
    )
    extra = 0
    for r in study["runs"][name]:
        if r.pos is None:
            continue
        meth = r.row["method"]
        colour, ls = _STYLE.get(meth) or (f"C{4 + extra}", "-")
        extra += meth not in _STYLE
        yaw = r.row.get("yaw_fit_deg")
        e, n = plane(r.pos, yaw)
        inside = (e >= lo[0]) & (e <= hi[0]) & (n >= lo[1]) & (n <= hi[1])
        if foot and yaw is not None:
            label = (
                f"{meth}: stances median {_cell(r.row.get('stance_h_median_m'))} m, end "
                f"{_cell(r.row.get('end_h_m'))} m, turned {yaw:+.1f}°"
            )
        else:
            label = (
                f"{meth}: fixes median {_cell(r.row.get('ref_h_median_m'))} m, end "
                f"{_cell(r.row.get('end_h_m'))} m"
            )
        if not inside.all():
            label += " (leaves the plot)"
        ax.plot(e, n, ls, color=colour, lw=1.5, label=label)
        ax.plot(e[-1:], n[-1:], "o", color=colour, ms=5)
        if r.series is not None:
            ex.plot(
                r.series[0],
                r.series[1],
                ls,
                color=colour,
                lw=1.5,
                marker="o" if foot else None,
                ms=3,
                label=meth,
            )
    failed = [
        f"{r.row['method']} (exit status {r.row['rc']})"
        for r in study["runs"][name]
        if r.pos is None
    ]
    ax.plot([0], [0], "k^", ms=8, label="start")
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    if foot:
        ax.set_xlabel("X = lab x (m)")
        ax.set_ylabel("Y = lab y (m)")
    else:
        ax.set_xlabel("east, -Y (m)")
        ax.set_ylabel("north, X (m)")
    title = (
        f"{name}: plan view ({m['duration_s']:.0f} s, {m['path_length_m']:.0f} m; "
        f"insd with the {m['nav']['imu']} preset)"
    )
    if foot:
        title += (
            "\neach trajectory turned about the start by its yaw fitted on the first 5 mid-stances"
        )
    if failed:
        title += "\nno trajectory: " + ", ".join(failed)
    ax.set_title(title, fontsize=11)
    ax.grid(True, alpha=0.4)
    if foot:
        ax.legend(
            fontsize=9, loc="upper center", bbox_to_anchor=(0.5, -0.3), ncol=2, framealpha=0.9
        )
    else:
        ax.legend(fontsize=9, loc="best", framealpha=0.9)
    ex.set_yscale("log")
    ex.set_xlabel("time (s)")
    ex.set_ylabel("horizontal error (m, log scale)")
    ex.set_title("at the mid-stances (yaw-fitted)" if foot else "at the 1 Hz fixes", fontsize=10)
    ex.grid(True, which="both", alpha=0.3)
    if ex.has_data():
        ex.legend(fontsize=9, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_outputs(out_dir, study: dict, command: str = "", figures: bool = True) -> dict:
    """results.csv, results.json, summary.md and a NAME.png per recording in ``out_dir``;
    returns the JSON summary."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = rows(study)
    write_csv(out / "results.csv", table)
    summary = {
        "rows": table,
        "recordings": {
            n: {
                k: r.meta.get(k)
                for k in (
                    "source",
                    "licence",
                    "sensor",
                    "rate_hz",
                    "samples",
                    "duration_s",
                    "nav",
                    "truth",
                )
            }
            for n, r in study["recordings"].items()
        },
        "peer": study["peer"],
        "notes": study["notes"],
        "command": command,
        "figures": [],
    }
    if figures:
        for name in study["recordings"]:
            figure(study, name, out / f"{name}.png")
            summary["figures"].append(str(out / f"{name}.png"))
    (out / "summary.md").write_text(markdown(study, command))
    (out / "results.json").write_text(json.dumps(summary, indent=1, default=str) + "\n")
    return summary
