"""The adjustment's records in files (daq.post.spill): the same adjusted trajectory as in
memory, to the bit; the backward pass in pieces and the stitcher's drain the same as at
once; and the benchmark's code path (insd bench adjust) on a short route."""

import numpy as np
import pytest

from daq.post.adjust import StopsSink, adjust_config
from daq.post.postprocess import navigate_file
from daq.post.simulation import stream_survey
from daq.post.spill import DiskStore
from hal.sim import Scenario
from ins.buffers import MEMORY
from ins.config import NavConfig
from ins.knownpoints import KnownPoint


class _Rows:
    """A sink keeping every final sample's corrected position and 1-sigma."""

    def __init__(self) -> None:
        self.parts = []

    def rows(self, done, truth) -> None:
        self.parts.append((done.states.t.copy(), done.pos.copy(), done.sigma_h.copy()))

    def arrays(self):
        return [np.concatenate([p[i] for p in self.parts]) for i in range(3)]


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    """The paper route's table with its last stay named END (its true coordinates)."""
    import csv

    tmp = tmp_path_factory.mktemp("spill")
    sim = tmp / "sim.csv"
    stream_survey(NavConfig(), Scenario(seed=2), out=str(sim))
    rows = list(csv.DictReader(open(sim)))
    k = max(i for i, r in enumerate(rows) if r["mark"] == "stop") + 500
    for r in rows:
        r["point"] = ""
    rows[k]["point"] = "END"
    path = tmp / "survey.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    r = [float(rows[k][c]) for c in ("x_true", "y_true", "z_true")]
    return path, {"END": KnownPoint("END", np.array(r), 0.005)}


def _adjust(path, points, store):
    keep, stops = _Rows(), StopsSink(points)
    out, _ = navigate_file(
        path, adjust_config(NavConfig()), False, points, [keep, stops], loops=True, store=store
    )
    return out, keep.arrays(), stops.summary()


def test_records_in_files_give_the_adjusted_trajectory_of_memory_to_the_bit(survey, monkeypatch):
    import daq.post.spill as spill
    import ins.stitch as stitch
    import ins.strategies.smoothing as smoothing

    path, points = survey
    out_m, (t_m, pos_m, sh_m), adj_m = _adjust(path, points, MEMORY)
    (c,) = adj_m["closures"]
    assert c["misclosure_h"] > 0.03 and c["residual_h"] < 0.005  # a closure spread back
    # every array of the store in a file, the backward pass in pieces of 100 epochs, the
    # stitcher's drain in pieces of 5000 samples, the mapped pages let go of at once
    monkeypatch.setattr(spill, "SMALL", 0)
    monkeypatch.setattr(smoothing, "RTS_PIECE", 100)
    drain = stitch.Stitcher.drain
    monkeypatch.setattr(stitch.Stitcher, "drain", lambda self, piece=5000: drain(self, piece))
    with DiskStore(resident_mb=0.0) as store:
        out_d, (t_d, pos_d, sh_d), adj_d = _adjust(path, points, store)
        assert store.peak_file_mb > 1.0  # the records were in files
        directory = store.directory
    assert not __import__("os").path.exists(directory)  # and are gone
    assert len(t_d) == len(t_m) > 50_000
    for a, b in ((t_m, t_d), (pos_m, pos_d), (sh_m, sh_d)):
        assert np.array_equal(a.view(np.int64), b.view(np.int64))
    assert adj_d == adj_m
    assert out_d["max_h"] == out_m["max_h"]


def test_a_disk_store_grows_an_array_in_its_file_without_copying():
    with DiskStore() as store:
        a = store.empty((1 << 17, 8))  # 8 MB: a file
        a[:100] = np.arange(800).reshape(100, 8)
        b = store.enlarged(a, 1 << 18, 100)
        assert b.shape == (1 << 18, 8) and np.array_equal(b[:100], a[:100])
        b[5, 3] = -1.0
        assert a[5, 3] == -1.0  # one file, two maps of it: nothing copied
        small = store.empty(10)
        assert small.base is None  # a small one in memory


def test_a_disk_without_room_is_an_error_naming_it_not_a_crash(tmp_path):
    """On a 4 MB tmpfs: the records' blocks are reserved as the arrays grow, so a full
    disk is an OSError that says where and what to do (a sparse file would take the
    process down with SIGBUS at the first write it cannot back)."""
    import subprocess
    import uuid

    disk = tmp_path / "disk"
    disk.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=4m", f"insd-spill-{uuid.uuid4().hex}", str(disk)],
        capture_output=True,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.decode().strip()}")
    try:
        with DiskStore(dir=disk) as store:
            a = store.empty((1 << 15, 8))  # 2 MB: there is room
            a[:] = 1.0
            with pytest.raises(
                OSError, match="no room for the traverse's records in .*--in-memory"
            ):
                store.enlarged(a, 1 << 17, 1 << 15)  # 6 MB more: none
            assert float(a.sum()) == (1 << 15) * 8  # what was written is still there
    finally:
        subprocess.run(["umount", "-l", str(disk)], check=False)


def test_the_adjust_benchmark_runs_on_a_short_route(tmp_path):
    from daq.bench.adjust import bench_adjust
    from daq.cli.bench import rows

    out = bench_adjust("paper", None, tmp_path)
    r = out["runs"]["files"]
    assert out["samples"] > 50_000 and 60 < out["survey_s"] < 600
    assert r["seconds"] > 0 and r["x_duration"] == r["seconds"] / out["survey_s"]
    assert 50 < r["peak_rss_mb"] < 2000 and 0 < r["peak_anon_mb"] <= r["peak_rss_mb"]
    table = rows({"adjust": out})
    assert [w for w, *_ in table][0].startswith("adjust 0.")
