"""``insd replay DIR``: run a recorded survey through the same pipeline as live.

The recording holds the frames exactly as the navigator consumed them, the
software marks at their stream position, the config and calibration snapshot and
the first ``seq`` of each topic, so the replayed ``pos`` and ``seg`` messages are
byte-identical to the ones the daemon published (the navigator is batch-invariant;
the marks reach it at the same point of the sample stream). A recording cut off by
power loss replays up to its last whole record, with a warning.

The result does not depend on whether the navigation loops run compiled or as
their source (``ins.kernels``): they give the same bits either way.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Iterator
from pathlib import Path

from daq.config import DaemonConfig, upgrade, with_navigation
from daq.pipeline import Pipeline
from daq.recorder import EVENT, FRAMES, MARK, Recording
from hal.button import DinButton
from hal.calibration import Calibration
from hal.config import CalibrationConfig


class ReplayMismatch(RuntimeError):
    """The recording's records do not fit together: a mark position beyond its frames, a
    known-point record without its fields (a corrupt recording)."""


def replay_messages(
    path: str | Path, topics=("pos", "seg", "event"), navigation: dict | None = None
) -> Iterator[tuple[str, bytes]]:
    """``(topic, JSON bytes)`` of every message the survey's pipeline produces; with
    ``navigation`` (fields of ``[navigation]``, e.g. ``{"nhc": False}``) over the
    recording's own, navigated again otherwise (no longer the live messages)."""
    rec = Recording(path)
    snap = rec.config
    daemon = upgrade(snap["daemon"])
    if navigation:
        daemon = with_navigation(DaemonConfig.model_validate(daemon).model_dump(mode="json"),
                                 navigation)  # fmt: skip
    cfg = DaemonConfig.model_validate(daemon)
    cal = Calibration(CalibrationConfig.model_validate(snap["calibration"]))
    meta = rec.meta
    seq = {"pos": 0, "seg": 0, "event": 0, "status": 0} | dict(meta.get("seq_start", {}))
    out: list[tuple[str, bytes]] = []

    def emit(topic, msg):
        if topic in topics:
            out.append((topic, msg.to_json()))

    button = DinButton(cfg.button) if cfg.button.source == "din" else None
    p = Pipeline(
        cfg.navigation.nav_config(), cal, meta["survey"], emit, seq,
        rate_hz=float(meta.get("rate_hz", cfg.source.rate_hz)),
        pos_rate_hz=cfg.stream.pos_rate_hz, button=button,
        utc_offset=float(meta.get("utc_offset", 0.0)),
    )  # fmt: skip
    for r in rec.records:
        if r.type == FRAMES:
            p.feed(r.frames)
        elif r.type == MARK:
            if r.data["position"] != p.position:
                raise ReplayMismatch(
                    f"mark at position {r.data['position']} but {p.position} frames replayed"
                )
            p._mark(r.data["kind"], float(r.data["t"]), r.data["source"])
        elif r.type == EVENT and r.data.get("kind") == "relevel":
            p.relevel()
        elif r.type == EVENT and r.data.get("kind") == "known-point":
            try:
                name, at, sigma = str(r.data["name"]), list(r.data["r"]), float(r.data["sigma"])
            except (KeyError, TypeError, ValueError):
                raise ReplayMismatch(f"known-point record at position {p.position}: needs "
                                     f"name, r and sigma ({r.data})") from None  # fmt: skip
            p.known_point(name, at, sigma)
        elif r.type == EVENT and r.data.get("kind") == "device-gap":
            p.device_gap(r.data.get("detail", ""))
        yield from out
        out.clear()


def replay_recording(path: str | Path, topic: str = "pos") -> list[dict]:
    """The ``pos`` (or ``topic``) payloads a survey's recording reproduces, as dicts."""
    return [json.loads(m) for t, m in replay_messages(path, (topic,)) if t == topic]


def find_recordings(path: str | Path) -> list[Path]:
    """``path`` itself if it is a survey directory, else the surveys under it (sorted)."""
    p = Path(path)
    if (p / "stream.rec").exists():
        return [p]
    return sorted(d.parent for d in p.glob("*/stream.rec"))


POS_COLUMNS = ("t", "counter", "northing", "westing", "elevation", "vx", "vy", "vz",
               "roll", "pitch", "heading", "segment", "phase", "valid")  # fmt: skip


def summarize(path: str | Path, navigation: dict | None = None) -> dict:
    """Replay one survey (``navigation``: see ``replay_messages``); its figures (what
    ``insd replay DIR --json`` prints)."""

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        msgs = list(replay_messages(path, ("pos", "seg", "event"), navigation))
    pos = [json.loads(m) for t, m in msgs if t == "pos"]
    segs = [json.loads(m) for t, m in msgs if t == "seg"]
    ev = [json.loads(m) for t, m in msgs if t == "event"]
    last = pos[-1] if pos else None
    return {
        "recording": str(path),
        "warnings": [str(x.message) for x in w],
        "pos_messages": len(pos),
        "segments": len(segs),
        "marks": sum(1 for e in ev if e["kind"] in ("stop", "go") and e["accepted"]),
        "marks_rejected": sum(1 for e in ev if e["kind"] in ("stop", "go") and not e["accepted"]),
        "end": None if last is None else {k: last[k] for k in
                                          ("t", "northing", "westing", "elevation", "valid")},
        "closure_m": None if not segs else segs[-1]["end"],
        "_pos": pos,
    }  # fmt: skip


def main(args) -> int:
    """``insd replay DIR [--json] [--out FILE.csv]`` (``args`` a Namespace or a path)."""
    import sys

    path = getattr(args, "path", args)
    dirs = find_recordings(path)
    if not dirs:
        print(f"insd replay: {path}: no recording (no stream.rec)", file=sys.stderr)
        return 2
    nav = {}
    if not isinstance(args, (str, Path)):
        from daq.cli.options import given_fields
        from ins.config import NavConfig

        nav = given_fields(NavConfig, args)
    if nav:
        print(f"insd replay: navigating with {', '.join(sorted(nav))} over the recording's "
              "config: the messages are not the live ones", file=sys.stderr)  # fmt: skip
    results = []
    for d in dirs:
        try:
            results.append(summarize(d, nav))
        except (OSError, ValueError, ReplayMismatch) as e:
            print(f"insd replay: {d}: {e}", file=sys.stderr)
            return 2
    out = getattr(args, "out", None)
    if out:
        with open(out, "w") as f:
            f.write("survey," + ",".join(POS_COLUMNS) + "\n")
            for r in results:
                for m in r["_pos"]:
                    f.write(m["survey"] + "," + ",".join(str(m[c]) for c in POS_COLUMNS) + "\n")
    for r in results:
        r.pop("_pos")
        for w in r["warnings"]:
            print(f"insd replay: warning: {w}", file=sys.stderr)
    if getattr(args, "json", False):
        print(json.dumps(results[0] if len(results) == 1 else results, indent=2))
    else:
        for r in results:
            e = r["end"] or {}
            print(f"{r['recording']}: {r['pos_messages']} positions, {r['segments']} segments, "
                  f"{r['marks']} marks ({r['marks_rejected']} rejected); end N "
                  f"{e.get('northing', 0):.3f} W {e.get('westing', 0):.3f} "
                  f"Z {e.get('elevation', 0):.3f} m")  # fmt: skip
    return 0
