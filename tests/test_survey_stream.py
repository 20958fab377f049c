"""A survey streamed in chunks is the survey processed whole: the same states, segments,
refined marks and stitched trajectory for any chunking, while what is held stays a few
segments long; a file navigated as it is read gives replay's figures and trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from hal.sim import simulate
from ins.config import NavConfig
from ins.results import StateBlock
from ins.stitch import Stitcher, stitch
from ins.survey import SurveyStream, run_survey


@pytest.fixture(scope="module")
def sim():
    return simulate(interval=10.0, seed=7, speed=2.0)


def _stop_point(sim, k=3):
    """A known point at the k-th stop: (t, true position, sigma)."""
    stops = [t for kind, t in sim.marks if kind == "stop"]
    i = int(np.searchsorted(sim.t, stops[k])) + 200
    return float(sim.t[i]), sim.truth.r[i].copy(), 0.003


def _jittered(sim):
    """Presses a few tenths of a second inside the motion: gos late, stops early (what
    the smoother's refinement moves)."""
    rng = np.random.default_rng(1)
    return [(k, float(t + (1 if k == "go" else -1) * rng.uniform(0.2, 0.5))) for k, t in sim.marks]


@pytest.mark.parametrize("strategy", ["smoother"])
def test_any_chunking_gives_the_whole_survey(sim, strategy):
    cfg = NavConfig(strategy=strategy)
    marks = _jittered(sim)
    known = [_stop_point(sim)] if strategy == "smoother" else []
    whole = run_survey(sim.samples, marks, cfg, known_points=known)
    rng = np.random.default_rng(3)
    n = len(sim.samples)
    cuts = np.unique(np.r_[0, rng.integers(1, n, 40), n])
    stream = SurveyStream(cfg, known_points=known)
    states = StateBlock.empty(n, whole.states)
    segments, given = [], 0
    steps = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        # each chunk brings the marks that fall in it, as a file read block by block
        chunk_marks = [m for m in marks if sim.t[a] - 1e-9 <= m[1] < (sim.t[b] if b < n else 1e9)]
        given += len(chunk_marks)
        steps += [
            (s.start, s.states.copy() if s.states else None, s.segments)
            for s in stream.feed(sim.samples[a:b], chunk_marks)
        ]
    steps += [(s.start, s.states, s.segments) for s in stream.close()]
    assert given == len(marks)
    for start, st, segs in steps:
        if st is not None:
            states.put(start, st)
        segments += segs
    # the alignment's attitude is the leveling of what it has seen so far (it depends
    # on the batches, as live); from the first go on, every field is the same bits
    moving = np.argmax(whole.states.phase != 0)
    assert moving > 1000
    for f in StateBlock.__dataclass_fields__:
        a, b = getattr(states, f), getattr(whole.states, f)
        if f == "quat":
            a, b = a[moving:], b[moving:]
        assert a.tobytes() == b.tobytes(), f
    assert [(s.index, s.pos.tobytes()) for s in segments] == [
        (s.index, s.pos.tobytes()) for s in whole.segments
    ]
    assert stream.marks == whole.marks and stream.problems == whole.problems
    if strategy == "smoother":
        assert stream.marks != marks  # refined: the test is not of marks left alone


def test_the_stitcher_streamed_is_the_whole_stitch_and_holds_little(sim):
    cfg = NavConfig(strategy="smoother")
    known = [_stop_point(sim, 2), _stop_point(sim, 6)]
    stream = SurveyStream(cfg, marks=sim.marks, known_points=known)
    stitcher = Stitcher(horizon=cfg.max_history + 30.0)
    got, segments, held = [], [], 0
    states = []
    for a in range(0, len(sim.samples), 1000):
        for s in stream.feed(sim.samples[a : a + 1000]):
            states.append(s.states.copy())
            stitcher.add(s.states)
            for seg in s.segments:
                segments.append(seg)
                stitcher.segment(seg)
            held = max(held, len(stitcher))
            done = stitcher.take()
            if done is not None:
                assert done.start == sum(len(g) for g in got)
                got.append(done.pos)
    for s in stream.close():
        for seg in s.segments:
            segments.append(seg)
            stitcher.segment(seg)
    got.append(stitcher.take(final=True).pos)
    whole = stitch(StateBlock.concat(states), segments)
    assert np.concatenate(got).tobytes() == whole.tobytes()
    # held: the horizon (max_history + 30 s) and a segment or two, not the survey
    assert held < (cfg.max_history + 30.0 + 40.0) * sim.rate < len(sim.samples) / 2


def test_a_file_navigated_as_read_gives_the_same_figures_for_any_chunk(sim, tmp_path):
    from daq.outputs.export import TrackWriter
    from daq.post.postprocess import navigate_file
    from daq.post.trajectory import TrackFileSink
    from daq.record.tables import write_table

    cols = {c: sim.samples[:, i] for i, c in enumerate(("t", "ax", "ay", "az", "gx", "gy", "gz"))}
    mark = np.full(len(sim.t), "", dtype=object)
    for kind, t in _jittered(sim):
        mark[int(np.searchsorted(sim.t, t))] = kind
    cols["mark"] = mark
    cols.update({f"{c}_true": sim.truth.r[:, i] for i, c in enumerate("xyz")})
    write_table(tmp_path / "s.csv", cols)
    write_table(tmp_path / "s.parquet", cols)
    outs = []
    for name, rows in (("s.csv", 997), ("s.csv", 1 << 16), ("s.parquet", 1 << 16)):
        path = tmp_path / f"out{rows}.csv"
        with TrackWriter("csv", path) as w:
            out, reader = navigate_file(
                tmp_path / name, NavConfig(), rows=rows, sinks=[TrackFileSink(w)]
            )
        outs.append((out, path.read_bytes()))
    # the figures whatever the chunks; the trajectory whatever the file's format (its
    # alignment's attitude depends on the chunks, as the navigator's does)
    assert outs[0][0] == outs[1][0] == outs[2][0]
    assert outs[1][1] == outs[2][1]
    out = outs[0][0]
    assert out["samples"] == len(sim.t) and out["segments"] == len(sim.marks) // 2 == 17
    assert 0 < out["eps_h"] < 1.0 and out["max_h"] >= out["eps_h"]


@pytest.mark.parametrize(
    "strategy, mark_error, auto",
    [("smoother", 0.0, False), ("stop-and-go", 0.3, False), ("smoother", 0.0, True)],
)
def test_a_simulation_streamed_is_the_simulation_whole(tmp_path, strategy, mark_error, auto):
    # insd simulate makes, navigates and writes a survey chunk by chunk; the studies
    # take it whole: the same figures and the same file, to the bit
    import json

    from daq.post.simulation import simulate_survey, stream_survey, summary, write_csv
    from hal.sim import Scenario

    nav, sc = NavConfig(strategy=strategy), Scenario(seed=4, interval=20.0)
    sim, marks, result = simulate_survey(nav, sc, mark_error=mark_error, auto_marks=auto)
    write_csv(tmp_path / "whole.csv", sim, marks, result)
    _, _, figures = stream_survey(
        nav, sc, mark_error=mark_error, auto_marks=auto, out=tmp_path / "streamed.csv"
    )
    assert json.dumps(figures) == json.dumps(summary(sim, marks, result))
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
    assert figures["samples"] == len(sim.t) > 1 << 16  # more than one chunk
