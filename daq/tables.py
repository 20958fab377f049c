"""Tables of samples, marks and states: the replay format of README, in CSV, Parquet or
Arrow IPC (by the file's suffix).

A CSV is read by Apache Arrow's multi-threaded reader, in blocks; a file it refuses (a
cell that is not a number, a short line, a quoted newline) is read again line by line,
which either names the line and column of the fault or reads what Arrow would not
(Python's float syntax is wider). The two agree on every file both read: Arrow's rows
are the file's lines (empty lines are not skipped), and its float parsing is exact.
Parquet and Arrow IPC keep float64 as it is; their sample columns must be numbers.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

SAMPLE_COLUMNS = ("t", "ax", "ay", "az", "gx", "gy", "gz")
TRUTH_COLUMNS = ("x_true", "y_true", "z_true")
MARK_KINDS = ("stop", "go")
PARQUET = (".parquet", ".pq")
ARROW = (".arrow", ".feather", ".ipc")
SUFFIXES = (".csv", *PARQUET, *ARROW)
_CHUNK = 1 << 16  # rows per block written: the text of a block, not of the survey
_BLOCK = 1 << 20  # bytes per block read


class TableError(ValueError):
    """A file that cannot be read as survey data; the message names line and column."""


@dataclass
class SampleTable:
    samples: np.ndarray  # (n, 7) t, f (m/s^2), w (rad/s)
    marks: list[tuple[str, float]]  # from the optional 'mark' column
    truth: np.ndarray | None  # (n, 3) from x_true, y_true, z_true
    points: list[tuple[str, float]]  # (name, t) from the optional 'point' column
    notes: list[str] = field(default_factory=list)  # what the data does that costs samples


def read_samples(path) -> SampleTable:
    """Read a sample table: samples, marks, truth and known-point names.

    Empty cells and ``nan`` are kept as NaN (the navigator flags and skips those
    samples); text that is not a number is an error naming its line and column. A
    clock that steps back is noted (``notes``: how often, the first line), since the
    navigator drops every sample behind it.
    """
    path = Path(path)
    if path.is_dir():
        raise TableError(f"{path}: a directory, not a table of samples")
    if not path.is_file():
        raise TableError(f"{path}: no such file")
    format = table_format(path)
    if format != "csv":
        table, first_line = _read_columnar(path, format), None
    else:
        header = _header(path)
        try:
            table = _read_arrow(path, header)
        except _Unreadable:
            table = _read_exact(path)
        first_line = 2  # sample i is line i + 2 (lines blank or not)
    if not len(table.samples):
        raise TableError(f"{path}: no data rows")
    table.notes += _clock_notes(table.samples[:, 0], first_line)
    return table


# --- the fast reader ----------------------------------------------------------------


class _Unreadable(Exception):
    """Arrow gave up or read something unusual; the exact reader names the line."""


def _header(path: Path) -> list[str]:
    with open(path, "rb") as fh:
        head = fh.read(65536)
    if b"\0" in head:
        raise TableError(f"{path}: not a text CSV (binary data in its first bytes)")
    try:
        first = head.split(b"\n", 1)[0].decode("utf-8-sig")
    except UnicodeDecodeError:
        raise TableError(f"{path}: line 1: not UTF-8 text") from None
    if not first.strip():
        raise TableError(f"{path}: empty file, expected a header line")
    header = next(csv.reader([first.rstrip("\r")]))
    header = [h.strip() for h in header]
    _check_columns(path, header)
    return header


def _check_columns(path, header) -> None:
    missing = [c for c in SAMPLE_COLUMNS if c not in header]
    if missing:
        raise TableError(f"{path}: line 1: missing column(s) {', '.join(missing)}")


def _read_arrow(path: Path, header: list[str]) -> SampleTable:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    if len(set(header)) != len(header):
        raise _Unreadable  # duplicate names: the first one counts, as line by line
    numbers = [*SAMPLE_COLUMNS, *(TRUTH_COLUMNS if set(TRUTH_COLUMNS) <= set(header) else ())]
    texts = [c for c in ("mark", "point") if c in header]
    # blocks of 1 MB, streamed: what is held is the samples, not the file's text
    read = pacsv.ReadOptions(column_names=header, skip_rows=1, encoding="utf8",
                             block_size=_BLOCK)  # fmt: skip
    parse = pacsv.ParseOptions(ignore_empty_lines=False)  # so that row i is line i + 2
    conv = pacsv.ConvertOptions(
        include_columns=numbers + texts,
        column_types={c: pa.float64() for c in numbers} | {c: pa.string() for c in texts},
        null_values=[""], strings_can_be_null=False, quoted_strings_can_be_null=False,
    )  # fmt: skip
    parts, row = [], 0
    try:
        for batch in pacsv.open_csv(path, read, parse, conv):
            parts.append(_from_arrow(path, batch, numbers, texts, row))
            row += batch.num_rows
    except (pa.ArrowInvalid, pa.ArrowKeyError, UnicodeDecodeError):
        raise _Unreadable from None
    if not parts:
        return SampleTable(np.empty((0, 7)), [], None, [])
    truth = np.concatenate([p.truth for p in parts]) if parts[0].truth is not None else None
    samples = np.concatenate([p.samples for p in parts]) if len(parts) > 1 else parts[0].samples
    return SampleTable(samples, [m for p in parts for m in p.marks], truth,
                       [q for p in parts for q in p.points])  # fmt: skip


def _read_columnar(path: Path, format: str) -> SampleTable:
    import pyarrow as pa

    try:
        if format == "parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path)
        else:
            import pyarrow.feather as feather

            table = feather.read_table(path)
    except (pa.ArrowInvalid, OSError) as e:
        raise TableError(f"{path}: not a readable {format} file ({e})") from None
    header = table.column_names
    _check_columns(path, header)
    numbers = [*SAMPLE_COLUMNS, *(TRUTH_COLUMNS if set(TRUTH_COLUMNS) <= set(header) else ())]
    for c in numbers:
        kind = table.schema.field(c).type
        if not (pa.types.is_floating(kind) or pa.types.is_integer(kind)):
            raise TableError(f"{path}: column {c!r}: {kind} is not a number type")
    texts = [c for c in ("mark", "point") if c in header]
    return _from_arrow(path, table, numbers, texts, None)


def _from_arrow(path, table, numbers, texts, first_row: int | None) -> SampleTable:
    """The columns of an Arrow table or batch; ``first_row``: the CSV row of its first
    row (line numbers are row + 2), None for a columnar file (rows are rows)."""
    exact = first_row is not None
    def floats(c):
        a = table.column(c).cast("float64").to_numpy(zero_copy_only=False)
        return a.astype(np.float64, copy=False)

    samples = np.empty((table.num_rows, 7))
    for i, c in enumerate(SAMPLE_COLUMNS):
        samples[:, i] = floats(c)
    if exact and np.isnan(samples[:, 0]).any():
        # a line without a time: blank (skipped line by line) or a sample the exact
        # reader keeps as NaN; rare, so it decides
        raise _Unreadable
    truth = np.column_stack([floats(c) for c in TRUTH_COLUMNS]) if len(numbers) > 7 else None
    marks, points = [], []
    if "mark" in texts:
        kinds = table.column("mark").fill_null("").to_numpy(zero_copy_only=False)
        for i in np.flatnonzero(kinds != ""):
            kind = str(kinds[i]).strip().lower()
            if not kind:
                continue
            if kind not in MARK_KINDS:
                where = f"line {first_row + i + 2}: " if exact else f"row {i}: "
                raise TableError(f"{path}: {where}column 'mark': {kind!r} is not 'stop' or 'go'")
            marks.append((kind, float(samples[i, 0])))
    if "point" in texts:
        names = table.column("point").fill_null("").to_numpy(zero_copy_only=False)
        for i in np.flatnonzero(names != ""):
            if str(names[i]).strip():
                points.append((str(names[i]).strip(), float(samples[i, 0])))
    return SampleTable(samples, marks, truth, points)


# --- the exact reader: line by line, naming what is wrong ---------------------------


def _read_exact(path: Path) -> SampleTable:
    with open(path, newline="", encoding="utf-8-sig") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise TableError(f"{path}: empty file, expected a header line") from None
        except UnicodeDecodeError:
            raise TableError(f"{path}: line 1: not UTF-8 text") from None
        _check_columns(path, header)
        idx = [header.index(c) for c in SAMPLE_COLUMNS]
        mark_i = header.index("mark") if "mark" in header else None
        point_i = header.index("point") if "point" in header else None
        truth_i = (
            [header.index(c) for c in TRUTH_COLUMNS]
            if all(c in header for c in TRUTH_COLUMNS)
            else None
        )
        rows, truth, marks, points = [], [], [], []
        line = 1
        try:
            for line, rec in enumerate(reader, start=2):
                if not rec or all(not c.strip() for c in rec):
                    continue
                if len(rec) < len(header):
                    raise TableError(
                        f"{path}: line {line}: {len(rec)} fields, the header has {len(header)}"
                    )
                rows.append([_number(rec[i], path, line, header[i]) for i in idx])
                if truth_i:
                    truth.append([_number(rec[i], path, line, header[i]) for i in truth_i])
                if mark_i is not None:
                    kind = rec[mark_i].strip().lower()
                    if kind:
                        if kind not in MARK_KINDS:
                            raise TableError(f"{path}: line {line}: column 'mark': {kind!r} "
                                             "is not 'stop' or 'go'")  # fmt: skip
                        marks.append((kind, rows[-1][0]))
                if point_i is not None and rec[point_i].strip():
                    points.append((rec[point_i].strip(), rows[-1][0]))
        except UnicodeDecodeError:
            raise TableError(f"{path}: line {line + 1}: not UTF-8 text") from None
    samples = np.array(rows, dtype=np.float64).reshape(-1, 7)
    return SampleTable(samples, marks, np.array(truth).reshape(-1, 3) if truth_i else None, points)


def _number(text: str, path, line: int, col: str) -> float:
    text = text.strip()
    if not text:
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise TableError(f"{path}: line {line}: column {col!r}: {text!r} is not a number") from None


def _clock_notes(t: np.ndarray, first_line: int | None) -> list[str]:
    """What a clock that steps back costs: the navigator drops each sample not later
    than the one before it."""
    ok = np.isfinite(t)
    tf = t[ok]
    back = np.flatnonzero(np.diff(tf) <= 0) + 1
    if not back.size:
        return []
    i = int(np.flatnonzero(ok)[back[0]])
    where = f"line {i + first_line}" if first_line is not None else f"row {i}"
    behind = int(np.count_nonzero(tf[1:] <= np.maximum.accumulate(tf)[:-1]))
    return [f"the time column steps back or repeats {back.size} time(s), first at {where} "
            f"(t {tf[back[0]]:.6g} s after {tf[back[0] - 1]:.6g} s): the {behind} sample(s) "
            "not later than one before them are dropped"]  # fmt: skip


# --- writing ------------------------------------------------------------------------


def table_format(path) -> str:
    """"csv", "parquet" or "arrow", by the suffix of ``path`` (CSV unless it says one of
    the others)."""
    suffix = Path(path).suffix.lower()
    return "parquet" if suffix in PARQUET else "arrow" if suffix in ARROW else "csv"


def write_table(path, columns: dict[str, np.ndarray], format: str | None = None) -> None:
    """Write equal-length columns (numbers, or strings for 'mark') as ``format``: CSV,
    Parquet or Arrow IPC (default: by the suffix of ``path``)."""
    path = Path(path)
    format = format or table_format(path)
    if format != "csv":
        return _write_columnar(path, format, columns)
    names = list(columns)
    n = len(next(iter(columns.values())))
    cols = [np.asarray(columns[name]) for name in names]
    with open(path, "w") as fh:
        fh.write(",".join(names) + "\n")
        for a in range(0, n, _CHUNK):  # a block's text at a time: bounded memory
            b = min(a + _CHUNK, n)
            text = []
            for c in cols:
                if c.dtype.kind in "fc":
                    # 17 digits: a float64 reads back to the same bits, so a replay of
                    # the CSV is the survey itself (the detector's decisions included)
                    text.append(np.char.mod("%.17g", c[a:b]))
                else:
                    text.append(c[a:b].astype(str))
            fh.write("".join(",".join(row) + "\n" for row in zip(*text, strict=True)))


def _write_columnar(path: Path, format: str, columns: dict[str, np.ndarray]) -> None:
    import pyarrow as pa

    arrays = {}
    for name, c in columns.items():
        c = np.asarray(c)
        arrays[name] = pa.array(c.astype(str) if c.dtype.kind == "O" else c)
    table = pa.table(arrays)
    if format == "parquet":
        import pyarrow.parquet as pq

        pq.write_table(table, path)
    else:
        import pyarrow.feather as feather

        feather.write_feather(table, path, compression="uncompressed")
