"""Sample tables: Arrow's CSV reader and the exact line-by-line one agree; faults are
named by line and column; Parquet and Arrow IPC keep float64; what the clock does is
said."""

from __future__ import annotations

import numpy as np
import pytest

from daq.cli import main
from daq.record import tables
from daq.record.tables import TableError, read_samples, write_table
from tests.conftest import refuse_arrow

HEADER = "t,ax,ay,az,gx,gy,gz"


@pytest.fixture
def read(table_reader):
    """read_samples through Arrow, and with Arrow refusing every file (the exact reader)."""
    return read_samples


def _random_columns(n=300, seed=3):
    rng = np.random.default_rng(seed)
    cols = {"t": np.arange(n) / 500.0}
    for c in tables.SAMPLE_COLUMNS[1:]:
        cols[c] = rng.normal(0, 1, n) * 10.0 ** rng.integers(-12, 3, n)
    cols["mark"] = np.array([""] * n, dtype=object)
    cols["mark"][[20, 150]] = ["go", "stop"]
    cols["x_true"], cols["y_true"], cols["z_true"] = rng.normal(size=(3, n))
    return cols


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".arrow"])
def test_a_written_table_reads_back_to_the_same_bits(read, tmp_path, suffix):
    cols = _random_columns()
    path = tmp_path / f"s{suffix}"
    write_table(path, cols)
    t = read(path)
    want = np.column_stack([cols[c] for c in tables.SAMPLE_COLUMNS])
    assert t.samples.tobytes() == want.tobytes()
    assert (
        t.truth.tobytes()
        == np.column_stack([cols["x_true"], cols["y_true"], cols["z_true"]]).tobytes()
    )
    assert t.marks == [("go", cols["t"][20]), ("stop", cols["t"][150])]
    assert t.notes == []


@pytest.mark.parametrize("suffix", [".csv", ".parquet", ".arrow"])
def test_truth_not_wanted_is_left_unread(table_reader, tmp_path, suffix):
    cols = _random_columns()
    path = tmp_path / f"s{suffix}"
    write_table(path, cols)
    parts = list(tables.SampleReader(path, rows=128, truth=False))
    assert len(parts) == 3 and all(p.truth is None for p in parts)
    whole = read_samples(path)
    assert whole.truth is not None
    assert np.concatenate([p.samples for p in parts]).tobytes() == whole.samples.tobytes()
    assert [m for p in parts for m in p.marks] == whole.marks


def test_both_readers_agree_on_nan_empty_cells_bom_and_points(tmp_path, monkeypatch):
    text = (
        "\ufeff t , ax,ay,az,gx,gy,gz,mark,point\n"
        "0,1,2,3,4,5,6,,\n0.002,nan,2,3,4,5,6, GO ,\n0.004,,2,3,4,inf,6,stop,P1\n"
        "0.006,1e400,-0,3,4,5,6,,\n"
    )
    path = tmp_path / "s.csv"
    path.write_text(text, encoding="utf-8")
    fast = read_samples(path)
    monkeypatch.setattr(tables, "_arrow_parts", refuse_arrow)
    exact = read_samples(path)
    assert fast.samples.tobytes() == exact.samples.tobytes()
    assert fast.marks == exact.marks == [("go", 0.002), ("stop", 0.004)]
    assert fast.points == exact.points == [("P1", 0.004)]
    assert np.isnan(fast.samples[1, 1]) and np.isnan(fast.samples[2, 1])
    assert fast.samples[3, 1] == np.inf


@pytest.mark.parametrize(
    "text, message",
    [
        (
            f"{HEADER}\n0,1,2,3,4,5,6\n0.02,1,2,x3,4,5,6\n",
            "line 3: column 'az': 'x3' is not a number",
        ),
        (f"{HEADER}\n0,1,2,3,4,5,6\n0.02,1,2\n", "line 3: 3 fields, the header has 7"),
        (
            f"{HEADER},mark\n0,1,2,3,4,5,6,\n0.02,1,2,3,4,5,6,halt\n",
            "line 3: column 'mark': 'halt' is not 'stop' or 'go'",
        ),
        ("t,ax,ay,gx,gy,gz\n0,1,2,4,5,6\n", r"line 1: missing column\(s\) az"),
        ("", "empty file, expected a header line"),
        (f"{HEADER}\n", "no data rows"),
    ],
)
def test_faults_are_named_by_line_and_column(read, tmp_path, text, message):
    path = tmp_path / "s.csv"
    path.write_text(text)
    with pytest.raises(TableError, match=f"s.csv: {message}"):
        read(path)


def test_blank_lines_are_skipped_and_lines_still_counted(read, tmp_path):
    path = tmp_path / "s.csv"
    path.write_text(f"{HEADER}\n0,1,2,3,4,5,6\n\n,,,,,,\n0.02,1,2,3,4,5,6\n0.04,1,2,3,4,5,q\n")
    with pytest.raises(TableError, match="line 6: column 'gz': 'q' is not a number"):
        read(path)


def test_binary_file_directory_and_missing_file(tmp_path):
    path = tmp_path / "frames.csv"
    path.write_bytes(b"\x00\x01\x02binary\xff\xfe" * 10)
    with pytest.raises(TableError, match="frames.csv: not a text CSV"):
        read_samples(path)
    with pytest.raises(TableError, match="a directory, not a table of samples"):
        read_samples(tmp_path)
    with pytest.raises(TableError, match="nothing.csv: no such file"):
        read_samples(tmp_path / "nothing.csv")
    (tmp_path / "junk.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(TableError, match="junk.parquet: not a readable parquet file"):
        read_samples(tmp_path / "junk.parquet")


def test_a_clock_that_steps_back_is_said_with_its_first_line(read, tmp_path):
    t = np.r_[0:60, 35:75] / 500.0  # a step back of 25 samples' time at sample 60
    cols = {c: np.zeros(100) for c in tables.SAMPLE_COLUMNS} | {"t": t}
    path = tmp_path / "s.csv"
    write_table(path, cols)
    (note,) = read(path).notes
    assert "steps back or repeats 1 time(s), first at line 62" in note
    assert "the 25 sample(s) not later than one before them are dropped" in note


def test_replay_reads_parquet_as_it_reads_csv(tmp_path, capsys):
    import pyarrow.feather as feather

    from daq.post.simulation import simulate_survey, write_csv
    from hal.sim import Scenario
    from ins.config import NavConfig

    cfg = NavConfig(strategy="stop-and-go")
    sim, marks, result = simulate_survey(cfg, Scenario(seed=2, speed=3.0))
    write_csv(tmp_path / "s.csv", sim, marks, result)
    write_csv(tmp_path / "s.parquet", sim, marks, result)
    out = {}
    for name in ("s.csv", "s.parquet"):
        assert (
            main(
                [
                    "replay",
                    str(tmp_path / name),
                    "--strategy",
                    "stop-and-go",
                    "--json",
                    "--out",
                    str(tmp_path / f"{name}.arrow"),
                ]
            )
            == 0
        )
        out[name] = capsys.readouterr().out
    assert out["s.csv"] == out["s.parquet"]
    a = feather.read_table(tmp_path / "s.csv.arrow")  # the export's columns
    b = feather.read_table(tmp_path / "s.parquet.arrow")
    assert a.column_names == b.column_names and a.num_rows == len(sim.samples)
    for c in a.column_names:  # bit for bit, NaN included
        x, y = (t.column(c).to_numpy(zero_copy_only=False) for t in (a, b))
        assert (x.tobytes() == y.tobytes()) if x.dtype.kind == "f" else (x == y).all(), c
    assert a.column("t").to_numpy().tobytes() == sim.samples[:, 0].tobytes()


def test_replay_of_an_empty_directory_is_exit_2(tmp_path, capsys):
    assert main(["replay", str(tmp_path)]) == 2
    assert "no recording (no stream.rec)" in capsys.readouterr().err


def test_blocks_of_the_streamed_reader_keep_line_numbers(tmp_path, monkeypatch):
    monkeypatch.setattr(tables, "_BLOCK", 256)  # a block of a few lines
    monkeypatch.setattr(tables, "_RANGE", 700)  # ranges of a few blocks, in two lanes
    cols = _random_columns(200)
    path = tmp_path / "s.csv"
    write_table(path, cols)
    t = read_samples(path)
    want = np.column_stack([cols[c] for c in tables.SAMPLE_COLUMNS])
    assert t.samples.tobytes() == want.tobytes() and len(t.marks) == 2
    lines = path.read_text().splitlines()
    lines[180] = (
        lines[180].replace(",stop,", ",halt,", 1)
        if ",stop," in lines[180]
        else ",".join(lines[180].split(",")[:7] + ["halt"] + lines[180].split(",")[8:])
    )
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TableError, match="line 181: column 'mark': 'halt'"):
        read_samples(path)


def test_chunks_of_the_reader_join_to_the_whole_with_the_clock_across_them(tmp_path, monkeypatch):
    monkeypatch.setattr(tables, "_BLOCK", 512)
    cols = _random_columns(400)
    cols["t"] = np.r_[0:130, 115:385] / 500.0  # the clock steps back across a chunk's edge
    path = tmp_path / "s.csv"
    write_table(path, cols)
    whole = read_samples(path)
    reader = tables.SampleReader(path, rows=50)
    parts = list(reader)
    assert len(parts) > 3 and reader.rows == 400
    assert np.concatenate([p.samples for p in parts]).tobytes() == whole.samples.tobytes()
    assert [m for p in parts for m in p.marks] == whole.marks
    assert reader.notes == whole.notes
    (note,) = reader.notes
    assert "1 time(s), first at line 132" in note and "the 15 sample(s)" in note


def test_a_fault_arrow_meets_late_in_the_file_is_read_on_line_by_line(tmp_path, monkeypatch):
    # Arrow refuses "1_5" (Python's float reads it): the blocks before it stand, the rest
    # is read line by line from where Arrow stopped, to the same samples
    monkeypatch.setattr(tables, "_BLOCK", 300)
    monkeypatch.setattr(tables, "_RANGE", 2000)
    cols = _random_columns(300)
    path = tmp_path / "s.csv"
    write_table(path, cols)
    lines = path.read_text().splitlines()
    f = lines[250].split(",")
    f[1] = "1_5"
    lines[250] = ",".join(f)
    path.write_text("\n".join(lines) + "\n")
    skips, exact = [], tables._exact_parts
    monkeypatch.setattr(
        tables, "_exact_parts", lambda p, skip, *a: skips.append(skip) or exact(p, skip, *a)
    )
    reader = tables.SampleReader(path, rows=40)
    samples = np.concatenate([p.samples for p in reader])
    assert 0 < skips[0] <= 249  # Arrow's blocks before the fault were kept
    want = np.column_stack([cols[c] for c in tables.SAMPLE_COLUMNS])
    want[249, 1] = 15.0
    assert samples.tobytes() == want.tobytes()
    f[1] = "x"
    lines[250] = ",".join(f)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(TableError, match="line 251: column 'ax': 'x' is not a number"):
        list(tables.SampleReader(path, rows=40))


def test_line_ranges_cover_the_lines_after_the_header_each_ending_a_line(tmp_path):
    path = tmp_path / "s.csv"
    body = b"t,ax\r\n" + b"".join(b"%d,%d\r\n" % (i, i * i) for i in range(500)) + b"7,8"
    path.write_bytes(body)  # CRLF, and no newline at the end
    ranges = tables._line_ranges(path, 100)
    assert ranges[0][0] == len(b"t,ax\r\n") and ranges[-1][1] == len(body)
    assert all(a1 == b0 for (_, b0), (a1, _) in zip(ranges, ranges[1:], strict=False))
    assert all(body[b - 1 : b] == b"\n" for _, b in ranges[:-1]) and len(ranges) > 20
    assert tables._line_ranges(tmp_path / "s.csv", 1 << 30) == [(6, len(body))]
    path.write_bytes(b"t,ax\n")
    assert tables._line_ranges(path, 100) == []  # a header alone: nothing to parse


def test_jobs_in_lanes_come_out_in_order_fault_in_place_and_stop_with_the_consumer():
    import threading
    import time

    def job(i):  # uneven: the second lane is often done first
        time.sleep(0.004 if i % 2 == 0 else 0.0)
        if i == 7:
            raise tables.TableError("range 7")
        return [i, -i]

    got = []
    with pytest.raises(tables.TableError, match="range 7"):
        for x in tables._in_order(job, list(range(12)), 2):
            got.append(x)
    assert got == [x for i in range(7) for x in (i, -i)]  # all before the fault, in order
    it = tables._in_order(job, list(range(1000)), 2)
    assert [next(it) for _ in range(4)] == [0, 0, 1, -1]
    it.close()
    assert not any(t.name == "insd-read-ahead" for t in threading.enumerate())
    assert list(tables._in_order(job, [3, 4], 1)) == [3, -3, 4, -4]


def test_read_ahead_hands_out_in_order_raises_in_place_and_stops_with_its_consumer():
    import threading

    def parts():
        yield from range(5)
        raise tables.TableError("line 7: column 'ax': 'x' is not a number")

    got = []
    with pytest.raises(tables.TableError, match="line 7"):
        for p in tables.read_ahead(parts()):
            got.append(p)
    assert got == [0, 1, 2, 3, 4]  # every item before the fault, then the fault

    made = []

    def endless():
        while True:
            made.append(len(made))
            yield made[-1]

    it = tables.read_ahead(endless(), depth=1)
    assert [next(it) for _ in range(3)] == [0, 1, 2]
    it.close()  # the consumer stops: so does the thread, a few items ahead at most
    assert not any(t.name == "insd-read-ahead" for t in threading.enumerate())
    assert len(made) <= 3 + 2


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@pytest.mark.parametrize("name", ["marks", "Mark", "x_truth"])
def test_a_misnamed_column_insd_reads_is_an_error_naming_the_one_it_expected(
    tmp_path, suffix, name, capsys
):
    cols = _random_columns()
    cols[name] = cols.pop("mark" if name != "x_truth" else "x_true")
    path = tmp_path / f"s{suffix}"
    write_table(path, cols)
    with pytest.raises(
        TableError,
        match=rf"column '{name}' is not one insd reads: did you "
        rf"mean '{'x_true' if name == 'x_truth' else 'mark'}'\?",
    ):
        read_samples(path)
    assert main(["replay", str(path)]) == 2  # never "0 segments" and exit 0
    assert "did you mean" in capsys.readouterr().err


def test_columns_of_the_users_own_are_not_read_and_not_refused(tmp_path):
    cols = _random_columns()
    cols["temperature"] = np.full(300, 21.5)
    cols["gz_raw"] = cols["gz"] * 2  # near a name, but that name is there too
    path = tmp_path / "s.csv"
    write_table(path, cols)
    assert read_samples(path).samples.shape == (300, 7)
