"""A recorded survey run through the same pipeline as live (``insd replay DIR``).

The recording holds the frames exactly as the navigator consumed them, the
software marks and the GNSS fixes at their stream position, the config and calibration snapshot and
the first ``seq`` of each topic, so the replayed ``pos`` and ``seg`` messages are
byte-identical to the ones the daemon published (the navigator is batch-invariant;
the marks reach it at the same point of the sample stream). A recording cut off by
power loss replays up to its last whole record, with a warning.

The result does not depend on whether the navigation loops run compiled or as
their source (``ins.kernels``): they give the same bits either way.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from pydantic import ValidationError

from daq.config import DaemonConfig, format_errors, upgrade, with_navigation
from daq.daemon.pipeline import Pipeline
from daq.record.recorder import EVENT, FRAMES, GNSS, MARK, Recording, RecordingError
from hal.button import DinButton
from hal.calibration import Calibration
from hal.config import CalibrationConfig
from hal.gnss.fix import GnssFix


class ReplayMismatch(RuntimeError):
    """The recording's records do not fit together: a mark position beyond its frames, a
    known-point record without its fields (a corrupt recording)."""


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


@dataclass(frozen=True)
class ReplaySetup:
    """What a survey's recording says about how it was made: its records, the daemon's
    configuration (upgraded to today's form), the calibration and the pipeline's
    settings (``survey``, ``rate_hz``, ``utc_offset``, ``seq``, ``button``), all checked."""

    recording: Recording
    config: DaemonConfig
    calibration: Calibration
    meta: dict  # meta.json as recorded
    run: dict  # survey, rate_hz, utc_offset, seq, button: checked, with their defaults


def replay_setup(
    path: str | Path | Recording, strict: bool = False, navigation: dict | None = None
) -> ReplaySetup:
    """The setup of a recording (a survey directory, or one opened as a
    :class:`Recording`); RecordingError naming the file and the key when its
    ``config.json`` or ``meta.json`` lacks one or has a wrong one. ``navigation``:
    fields of ``[navigation]`` over the recording's (``replay_messages``); a ValueError
    when they do not make a valid config."""
    rec = path if isinstance(path, Recording) else Recording(path, strict=strict)
    conf, meta = rec.dir / "config.json", rec.dir / "meta.json"
    for key in ("daemon", "calibration"):
        if not isinstance(rec.config.get(key), dict):
            raise RecordingError(f"{conf}: no {key!r} table (not a recording's config)")
    try:
        cfg = DaemonConfig.model_validate(upgrade(rec.config["daemon"]))
        cal = Calibration(CalibrationConfig.model_validate(rec.config["calibration"]))
    except ValidationError as e:
        first = format_errors(e).splitlines()[0]
        raise RecordingError(f"{conf}: {first}") from None
    if navigation:
        try:
            cfg = DaemonConfig.model_validate(
                with_navigation(cfg.model_dump(mode="json"), navigation)
            )
        except ValidationError as e:
            raise ValueError(format_errors(e).splitlines()[0]) from None
    survey = rec.meta.get("survey")
    if not isinstance(survey, str) or not survey:
        raise RecordingError(f"{meta}: no 'survey' (the survey's id)")
    rate = rec.meta.get("rate_hz", cfg.source.rate_hz)
    utc_offset = rec.meta.get("utc_offset", 0.0)
    seq_start = rec.meta.get("seq_start", {})
    if not (_number(rate) and rate > 0):
        raise RecordingError(f"{meta}: rate_hz {rate!r} is not a rate in Hz")
    if not _number(utc_offset):
        raise RecordingError(f"{meta}: utc_offset {utc_offset!r} is not a number of s")
    if not (
        isinstance(seq_start, dict)
        and all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in seq_start.values()
        )
    ):
        raise RecordingError(f"{meta}: seq_start {seq_start!r} is not a table of counts")
    seq = {"pos": 0, "seg": 0, "event": 0, "status": 0} | {
        k: v for k, v in seq_start.items() if k in ("pos", "seg", "event", "status")
    }
    # the board button's state the survey began with (a survey after another carries on
    # the toggle's; none recorded: the config's initial)
    button = rec.meta.get("button")
    if button is not None and not (
        isinstance(button, dict)
        and isinstance(button.get("stopped"), bool)
        and (
            button.get("din") is None
            or (isinstance(button["din"], int) and not isinstance(button["din"], bool))
        )
    ):
        raise RecordingError(
            f"{meta}: button {button!r} is not a button's state "
            '({"stopped": true|false, "din": bits or null})'
        )
    run = {
        "survey": survey,
        "rate_hz": float(rate),
        "utc_offset": float(utc_offset),
        "seq": seq,
        "button": button,
    }
    return ReplaySetup(rec, cfg, cal, rec.meta, run)


def replay_messages(
    path: str | Path | Recording,
    topics=("pos", "seg", "event"),
    observers=(),
    setup: ReplaySetup | None = None,
    strict: bool = False,
    navigation: dict | None = None,
    gnss_verdicts: list | None = None,
) -> Iterator[tuple[str, bytes]]:
    """``(topic, JSON bytes)`` of every message the survey's pipeline produces (``path``
    a survey directory, or one opened as a :class:`Recording`); ``observers`` see its
    states and segments as the daemon's did (``daq.daemon.pipeline``); ``strict``: damaged
    records raise RecordingError instead of being skipped with a warning; with
    ``navigation`` (fields of ``[navigation]``, e.g. ``{"nhc": False}``) over the
    recording's own, navigated again otherwise (no longer the live messages);
    ``gnss_verdicts``: a list that gets (t, verdict) of each fix handed to the
    navigator."""
    setup = setup or replay_setup(path, strict, navigation)
    rec, cfg, cal, run = setup.recording, setup.config, setup.calibration, setup.run
    out: list[tuple[str, bytes]] = []

    def emit(topic, msg):
        if topic in topics:
            out.append((topic, msg.to_json()))

    button = DinButton(cfg.button, run["button"]) if cfg.button.source == "din" else None
    p = Pipeline(
        cfg.navigation.nav_config(),
        cal,
        run["survey"],
        emit,
        run["seq"],
        rate_hz=run["rate_hz"],
        pos_rate_hz=cfg.stream.pos_rate_hz,
        button=button,
        utc_offset=run["utc_offset"],
        observers=observers,
        gnss=cfg.gnss,
    )
    if gnss_verdicts is not None:
        p.gnss.verdicts = gnss_verdicts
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
                raise ReplayMismatch(
                    f"known-point record at position {p.position}: needs "
                    f"name, r and sigma ({r.data})"
                ) from None
            p.known_point(name, at, sigma)
        elif r.type == EVENT and r.data.get("kind") == "same-as":
            stop = r.data.get("stop")
            if not (isinstance(stop, int) and not isinstance(stop, bool)):
                raise ReplayMismatch(
                    f"same-as record at position {p.position}: needs the stop ({r.data})"
                )
            p.same_as(stop)
        elif r.type == EVENT and r.data.get("kind") == "device-gap":
            p.device_gap(r.data.get("detail", ""))
        elif r.type == GNSS:
            if r.data["position"] != p.position:
                raise ReplayMismatch(
                    f"GNSS fix at position {r.data['position']} but {p.position} frames replayed"
                )
            try:
                fix = GnssFix.from_json(r.data)
            except (TypeError, ValueError) as e:
                raise ReplayMismatch(f"GNSS record at position {p.position}: {e}") from None
            p.gnss_fix(fix)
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


def summarize(
    path: str | Path,
    observers=(),
    strict: bool = False,
    setup: ReplaySetup | None = None,
    navigation: dict | None = None,
) -> dict:
    """Replay one survey (``navigation``: see ``replay_messages``); its figures (what
    ``insd replay DIR --json`` prints): those of a table's replay too (``samples``,
    ``segments``, ``end_estimate``: the last segment's corrected end, m, else the last
    position; ``problems``), the recording's own, and what damage cost:
    ``skipped_records``, ``skipped_bytes``, ``lost_frames`` (in skipped records) and
    ``truncated`` (why the tail is not a whole record; None if it is)."""

    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        setup = setup or replay_setup(path, strict, navigation)
        rec = setup.recording
        msgs = list(replay_messages(rec, ("pos", "seg", "event"), observers, setup))
    pos = [json.loads(m) for t, m in msgs if t == "pos"]
    segs = [json.loads(m) for t, m in msgs if t == "seg"]
    ev = [json.loads(m) for t, m in msgs if t == "event"]
    last = pos[-1] if pos else None
    closure = None if not segs else segs[-1]["end"]
    return {
        "recording": str(path),
        # the keys every `insd replay --json` has, a table's too (daq.post.postprocess)
        "samples": sum(len(r.frames) for r in rec.records if r.type == FRAMES),
        "segments": len(segs),
        "end_estimate": closure
        if closure is not None or last is None
        else [last["x"], last["y"], last["z"]],
        "warnings": [str(x.message) for x in w],
        "pos_messages": len(pos),
        "marks": sum(1 for e in ev if e["kind"] in ("stop", "go") and e["accepted"]),
        "marks_rejected": sum(1 for e in ev if e["kind"] in ("stop", "go") and not e["accepted"]),
        "problems": [e.get("detail", "") for e in ev if e["kind"] == "problem"],
        "end": None
        if last is None
        else {k: last[k] for k in ("t", "northing", "westing", "elevation", "valid")},
        "closure_m": closure,
        "skipped_records": rec.skipped_records,
        "skipped_bytes": rec.skipped_bytes,
        "lost_frames": rec.lost_frames,
        "truncated": rec.truncated,
        "_pos": pos,
        "_setup": setup,
    }
