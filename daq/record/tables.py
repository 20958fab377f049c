"""Tables of samples, marks and states: the replay format of README, in CSV, Parquet or
Arrow IPC (by the file's suffix).

A CSV is read by Apache Arrow's reader, in ranges of whole lines parsed side by side on
two threads (``_in_order``), each range in blocks; a file it refuses (a cell that is
not a number, a short line, a quoted newline) is read again line by line, which
either names the line and column of the fault or reads what Arrow would not (Python's
float syntax is wider). The two agree on every file both read: Arrow's rows
are the file's lines (empty lines are not skipped), and its float parsing is exact.
Parquet and Arrow IPC keep float64 as it is; their sample columns must be numbers.
"""

from __future__ import annotations

import csv
import difflib
import math
import os
import queue
import threading
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from daq.extras import have, need

# pyarrow's allocator (mimalloc) commits its arenas' memory eagerly: told before pyarrow
# loads (every import of it is below) to commit what it uses, 7 to 9 MB less at a
# replay's peak, no slower; a value the user set stands. (Purging freed pages at once,
# MIMALLOC_PURGE_DELAY=0, saves 1 to 3 MB more but reads a CSV half as slowly again.)
os.environ.setdefault("MIMALLOC_ARENA_EAGER_COMMIT", "0")

SAMPLE_COLUMNS = ("t", "ax", "ay", "az", "gx", "gy", "gz")
TRUTH_COLUMNS = ("x_true", "y_true", "z_true")
MARK_KINDS = ("stop", "go")
PARQUET = (".parquet", ".pq")
ARROW = (".arrow", ".feather", ".ipc")
SUFFIXES = (".csv", *PARQUET, *ARROW)
_KIND = {"csv": "CSV", "parquet": "Parquet", "arrow": "Arrow IPC"}  # in messages
_CHUNK = 1 << 16  # rows per batch of a columnar file, and per part line by line
_TEXT_ROWS = 1 << 13  # rows formatted at a time: numpy's text is 4 bytes a character
_BLOCK = 1 << 20  # bytes per block read
_RANGE = 1 << 22  # bytes of a CSV parsed as one job (whole lines)
# threads parsing a CSV's ranges side by side (Arrow parses without the GIL), one a core
_PARSERS = min(2, len(os.sched_getaffinity(0)))


class TableError(ValueError):
    """A file that cannot be read as survey data; the message names line and column."""


@dataclass
class SampleTable:
    samples: np.ndarray  # (n, 7) t, f (m/s^2), w (rad/s)
    marks: list[tuple[str, float]]  # from the optional 'mark' column
    truth: np.ndarray | None  # (n, 3) from x_true, y_true, z_true
    points: list[tuple[str, float]]  # (name, t) from the optional 'point' column
    notes: list[str] = field(default_factory=list)  # what the data does that costs samples
    mark_rows: list[int] = field(default_factory=list)  # the row of each mark
    point_rows: list[int] = field(default_factory=list)  # the row of each point
    extra: dict = field(default_factory=dict)  # more per-sample columns, carried along

    def split(self, k: int) -> tuple[SampleTable, SampleTable]:
        """Rows ``:k`` and ``k:``, each with its marks, truth and points."""

        def cut(items, rows):
            a = [(x, r) for x, r in zip(items, rows, strict=True) if r < k]
            b = [(x, r - k) for x, r in zip(items, rows, strict=True) if r >= k]
            return [x for x, _ in a], [r for _, r in a], [x for x, _ in b], [r for _, r in b]

        ma, mra, mb, mrb = cut(self.marks, self.mark_rows)
        pa, pra, pb, prb = cut(self.points, self.point_rows)
        tr, ex = self.truth, self.extra
        return (
            SampleTable(
                self.samples[:k],
                ma,
                None if tr is None else tr[:k],
                pa,
                [],
                mra,
                pra,
                {n: v[:k] for n, v in ex.items()},
            ),
            SampleTable(
                self.samples[k:],
                mb,
                None if tr is None else tr[k:],
                pb,
                [],
                mrb,
                prb,
                {n: v[k:] for n, v in ex.items()},
            ),
        )


def read_samples(path) -> SampleTable:
    """Read a sample table whole: samples, marks, truth and known-point names (the
    chunks of :class:`SampleReader`, joined).

    Empty cells and ``nan`` are kept as NaN (the navigator flags and skips those
    samples); text that is not a number is an error naming its line and column. A
    clock that steps back is noted (``notes``: how often, the first line), since the
    navigator drops every sample behind it.
    """
    reader = SampleReader(path)
    parts = list(reader)
    table = _join(parts)
    table.notes += reader.notes
    return table


class SampleReader:
    """A sample table read in chunks of about ``rows`` samples: iterate it for
    :class:`SampleTable` chunks, in order, each with the marks, truth and known-point
    names of its rows; ``notes`` (the clock's) are complete once it is exhausted, and
    ``rows`` counts the samples. What is held is a chunk, not the file. ``truth``:
    False leaves a simulated file's truth columns unread (the chunks' ``truth`` None).

    The file is checked as it is opened (a directory, a missing file, a binary or
    headerless CSV, missing columns: TableError naming it); a fault further in is a
    TableError naming its line and column when the iteration reaches it. A file with
    no data rows is a TableError at the end.
    """

    def __init__(self, path, rows: int = 1 << 16, truth: bool = True) -> None:
        self.path = path = Path(path)
        self.truth = truth
        if path.is_dir():
            raise TableError(f"{path}: a directory, not a table of samples")
        if not path.is_file():
            raise TableError(f"{path}: no such file")
        self.format = table_format(path)
        if self.format != "csv":
            need("pyarrow", f"reading {path.name} ({_KIND[self.format]})")
        self.chunk_rows = rows
        self.header = _header(path) if self.format == "csv" else None
        self.rows = 0
        self.notes: list[str] = []

    def __iter__(self) -> Iterator[SampleTable]:
        clock = _ClockWatch(None if self.format != "csv" else 2)
        self.rows = 0
        # chunks of exactly ``rows``, whatever the file's blocks: the navigator's batches
        # (and so its states in the alignment) do not depend on the format
        chunks = rechunk(self._parts(), self.chunk_rows)
        if self.format == "csv":
            # a CSV's parse is the longest part of a replay: on a thread, ahead (a columnar
            # file decodes 6x faster, and ahead it held 10 to 20 MB more at a day's peak)
            chunks = read_ahead(chunks)
        for chunk in chunks:
            yield self._out([chunk], clock)
        if not self.rows:
            raise TableError(f"{self.path}: no data rows")
        self.notes = clock.notes()

    def _out(self, parts, clock) -> SampleTable:
        table = _join(parts)
        clock.see(table.samples[:, 0], self.rows)
        self.rows += len(table.samples)
        return table

    def _parts(self) -> Iterator[SampleTable]:
        if self.format != "csv":
            yield from _columnar_parts(self.path, self.format, self.truth)
            return
        done = 0
        try:
            for part in _arrow_parts(self.path, self.header, self.truth):
                done += len(part.samples)
                yield part
        except _Unreadable:
            # line by line from the first row Arrow did not hand out
            yield from _exact_parts(self.path, done, self.chunk_rows, self.truth)


def read_ahead(parts: Iterator, depth: int = 1) -> Iterator:
    """The items of ``parts`` made on a thread of their own, at most ``depth`` ahead of
    the consumer: Arrow parses the next block (its work is done without the GIL) while
    the navigator works on this one. An error of ``parts`` is raised where its item
    would have come; a consumer that stops early stops the thread."""
    q: queue.Queue = queue.Queue(depth)
    stop = threading.Event()
    end = object()

    def put(item) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def run() -> None:
        try:
            for p in parts:
                if not put((p, None)):
                    return
            put((end, None))
        except BaseException as e:  # noqa: BLE001 - handed to the consumer, raised there
            put((end, e))

    worker = threading.Thread(target=run, name="insd-read-ahead", daemon=True)
    worker.start()
    try:
        while True:
            item, err = q.get()
            if item is end:
                if err is not None:
                    raise err
                return
            yield item
    finally:
        stop.set()
        worker.join()


def rechunk(tables, rows: int) -> Iterator[SampleTable]:
    """Successive sample tables cut and joined into chunks of exactly ``rows`` samples
    (the last one shorter), marks, truth, points and extra columns with their rows."""
    pending, held = [], 0
    for part in tables:
        pending.append(part)
        held += len(part.samples)
        while held >= rows:
            chunk, rest = _join(pending).split(rows)
            yield chunk
            pending, held = [rest], len(rest.samples)
    if held:
        yield _join(pending)


def _join(parts: list[SampleTable]) -> SampleTable:
    if not parts:
        return SampleTable(np.empty((0, 7)), [], None, [])
    if len(parts) == 1:
        return parts[0]
    truth = np.concatenate([p.truth for p in parts]) if parts[0].truth is not None else None
    offsets = np.cumsum([0] + [len(p.samples) for p in parts[:-1]])
    return SampleTable(
        np.concatenate([p.samples for p in parts]),
        [m for p in parts for m in p.marks],
        truth,
        [q for p in parts for q in p.points],
        [],
        [r + int(o) for p, o in zip(parts, offsets, strict=True) for r in p.mark_rows],
        [r + int(o) for p, o in zip(parts, offsets, strict=True) for r in p.point_rows],
        {k: np.concatenate([p.extra[k] for p in parts]) for k in parts[0].extra},
    )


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


TEXT_COLUMNS = ("mark", "point")  # 'stop' / 'go' at a mark's sample; a known point's name
COLUMNS = (*SAMPLE_COLUMNS, *TRUTH_COLUMNS, *TEXT_COLUMNS)


def _check_columns(path, header) -> None:
    """The samples' columns all there, and no column that misspells one insd reads (a
    'marks' column would leave the survey without a stop, silently); other columns are
    the user's own and are not read."""
    missing = [c for c in SAMPLE_COLUMNS if c not in header]
    if missing:
        raise TableError(f"{path}: line 1: missing column(s) {', '.join(missing)}")
    for c in header:
        if c in COLUMNS:
            continue
        near = difflib.get_close_matches(c.lower(), COLUMNS, n=1, cutoff=0.75)
        if near and near[0] not in header:
            raise TableError(
                f"{path}: line 1: column {c!r} is not one insd reads: did you mean "
                f"{near[0]!r}? (insd reads {', '.join(COLUMNS)})"
            )


def _numbers(header, truth: bool) -> list[str]:
    """The number columns read: the samples', and the truth's when wanted and there."""
    has = truth and set(TRUTH_COLUMNS) <= set(header)
    return [*SAMPLE_COLUMNS, *(TRUTH_COLUMNS if has else ())]


def _arrow_parts(path: Path, header: list[str], truth: bool = True) -> Iterator[SampleTable]:
    """The CSV's blocks through Arrow; _Unreadable where it gives up (the blocks before
    are good). Without pyarrow (the 'tables' extra) _Unreadable at once: the CSV is read
    line by line, the same numbers more slowly."""
    if not have("pyarrow"):
        raise _Unreadable
    import pyarrow as pa
    import pyarrow.csv as pacsv

    if len(set(header)) != len(header):
        raise _Unreadable  # duplicate names: the first one counts, as line by line
    numbers = _numbers(header, truth)
    texts = [c for c in ("mark", "point") if c in header]
    # blocks of 1 MB, streamed: what is held is a range's text, not the file's
    read = pacsv.ReadOptions(
        column_names=header, encoding="utf8", block_size=_BLOCK, use_threads=False
    )
    parse = pacsv.ParseOptions(ignore_empty_lines=False)  # so that row i is line i + 2
    conv = pacsv.ConvertOptions(
        include_columns=numbers + texts,
        column_types={c: pa.float64() for c in numbers} | {c: pa.string() for c in texts},
        null_values=[""],
        strings_can_be_null=False,
        quoted_strings_can_be_null=False,
    )

    def batches(span: tuple[int, int]) -> list:
        # a range of whole lines, parsed on its own: with no newlines in values (Arrow's
        # default, as the streaming reader), a line's row does not depend on the others
        with open(path, "rb", buffering=0) as fh:
            text = os.pread(fh.fileno(), span[1] - span[0], span[0])
        return list(pacsv.open_csv(pa.py_buffer(text), read, parse, conv))

    row = 0
    try:
        for batch in _in_order(batches, _line_ranges(path, _RANGE), _PARSERS):
            part = _from_arrow(path, batch, numbers, texts, row)
            row += batch.num_rows
            yield part
    except (pa.ArrowInvalid, pa.ArrowKeyError, UnicodeDecodeError):
        raise _Unreadable from None


def _line_ranges(path: Path, size: int) -> list[tuple[int, int]]:
    """Byte ranges [a, b) of about ``size`` covering the lines after the header, each
    ending at the end of a line (or of the file)."""
    out = []
    with open(path, "rb") as fh:
        fh.readline()
        a, end = fh.tell(), os.fstat(fh.fileno()).st_size
        while a < end:
            fh.seek(min(a + size, end))
            fh.readline()
            b = min(fh.tell(), end)
            out.append((a, b))
            a = b
    return out


def _in_order(fn, jobs: list, workers: int) -> Iterator:
    """The items of ``fn(job)`` for each job (each a list), in the jobs' order, made by
    ``workers`` threads taking the jobs in turn, each at most one job ahead (what is held
    is ``workers`` jobs' results). A job's error is raised where its items would come."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield from fn(job)
        return
    lanes = [read_ahead(map(fn, jobs[w::workers])) for w in range(workers)]
    try:
        for j in range(len(jobs)):
            yield from next(lanes[j % workers])
    finally:
        for lane in lanes:
            lane.close()  # stops its thread (read_ahead's finally)


def _columnar_parts(path: Path, format: str, truth: bool = True) -> Iterator[SampleTable]:
    pa = need("pyarrow", f"reading {path.name} ({_KIND[format]})")

    try:
        if format == "parquet":
            import pyarrow.parquet as pq

            # pre-buffering keeps every range read (the file's size in memory, not a
            # batch's): off, and read through a buffer of 1 MB
            f = pq.ParquetFile(path, pre_buffer=False, buffer_size=_BLOCK)
            schema = f.schema_arrow
        else:
            import pyarrow.ipc as ipc

            # read, not mapped: a mapped file's pages count in the process's memory
            f = ipc.open_file(pa.OSFile(str(path)))
            schema = f.schema
        header = schema.names
        _check_columns(path, header)
        numbers = _numbers(header, truth)
        for c in numbers:
            kind = schema.field(c).type
            if not (pa.types.is_floating(kind) or pa.types.is_integer(kind)):
                raise TableError(f"{path}: column {c!r}: {kind} is not a number type")
        texts = [c for c in ("mark", "point") if c in header]
        if format == "parquet":  # only the columns read
            # one thread: Arrow's pool threads each keep a heap of their own (10 MB more
            # at the peak of a day's replay, which decoding on them saves 1 to 2 s of)
            batches = f.iter_batches(batch_size=_CHUNK, columns=numbers + texts, use_threads=False)
        else:
            batches = (f.get_batch(i) for i in range(f.num_record_batches))
        row = 0
        for batch in batches:
            yield _from_arrow(path, batch, numbers, texts, None, row)
            row += batch.num_rows
    except (pa.ArrowInvalid, OSError) as e:
        raise TableError(f"{path}: not a readable {format} file ({e})") from None


def _from_arrow(path, table, numbers, texts, first_row: int | None, row0: int = 0) -> SampleTable:
    """The columns of an Arrow table or batch; ``first_row``: the CSV row of its first
    row (line numbers are row + 2), None for a columnar file (rows are rows, the
    first ``row0``)."""
    exact = first_row is not None

    def floats(c):
        return _float64(table.column(c))

    samples = np.empty((table.num_rows, 7))
    for i, c in enumerate(SAMPLE_COLUMNS):
        samples[:, i] = floats(c)
    if exact and np.isnan(samples[:, 0]).any():
        # a line without a time: blank (skipped line by line) or a sample the exact
        # reader keeps as NaN; rare, so it decides
        raise _Unreadable
    truth = np.column_stack([floats(c) for c in TRUTH_COLUMNS]) if len(numbers) > 7 else None
    marks, points, mark_rows, point_rows = [], [], [], []
    if "mark" in texts:
        for i, text in _texts(table.column("mark")):
            kind = text.strip().lower()
            if not kind:
                continue
            if kind not in MARK_KINDS:
                where = f"line {first_row + i + 2}: " if exact else f"row {row0 + i}: "
                raise TableError(f"{path}: {where}column 'mark': {kind!r} is not 'stop' or 'go'")
            marks.append((kind, float(samples[i, 0])))
            mark_rows.append(int(i))
    if "point" in texts:
        for i, name in _texts(table.column("point")):
            if name.strip():
                points.append((name.strip(), float(samples[i, 0])))
                point_rows.append(i)
    return SampleTable(samples, marks, truth, points, [], mark_rows, point_rows)


def _texts(col) -> list[tuple[int, str]]:
    """(row, text) of the cells of a text column that are neither null nor empty: found
    from the offsets (a column of marks is almost all empty), only those made Python
    strings."""
    import pyarrow as pa

    out, row0 = [], 0
    for a in col.chunks if isinstance(col, pa.ChunkedArray) else [col]:
        if not (pa.types.is_string(a.type) or pa.types.is_large_string(a.type)):
            a = a.cast(pa.string())
        width = np.int64 if pa.types.is_large_string(a.type) else np.int32
        offsets = np.frombuffer(
            a.buffers()[1], width, count=len(a) + 1, offset=a.offset * np.dtype(width).itemsize
        )
        for i in np.flatnonzero(np.diff(offsets) > 0):
            text = a[int(i)].as_py()
            if text:
                out.append((row0 + int(i), text))
        row0 += len(a)
    return out


def _float64(col) -> np.ndarray:
    """An Arrow column as float64, nulls as NaN. A float64 array is read from its buffers:
    pyarrow's own conversion imports pandas where it is installed (+54 MB and 0.4 s
    for a replay) to ask whether it was given pandas objects."""
    import pyarrow as pa

    chunks = col.chunks if isinstance(col, pa.ChunkedArray) else [col]
    parts = []
    for a in chunks:
        if a.type != pa.float64():
            parts.append(
                np.asarray(a.cast(pa.float64()).to_numpy(zero_copy_only=False), np.float64)
            )
            continue
        valid, data = a.buffers()
        v = np.frombuffer(data, np.float64, count=len(a), offset=a.offset * 8)
        if a.null_count:
            bits = np.unpackbits(np.frombuffer(valid, np.uint8), bitorder="little")
            v = np.where(bits[a.offset : a.offset + len(a)].astype(bool), v, np.nan)
        parts.append(v)
    if not parts:
        return np.empty(0)
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


# --- the exact reader: line by line, naming what is wrong ---------------------------


def _exact_parts(
    path: Path, skip: int = 0, rows_per_part: int = _CHUNK, truth: bool = True
) -> Iterator[SampleTable]:
    """The CSV line by line, from data record ``skip`` on, in parts of
    ``rows_per_part`` samples."""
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
            [header.index(c) for c in TRUTH_COLUMNS] if len(_numbers(header, truth)) > 7 else None
        )

        def part(rows, truth, marks, points):
            samples = np.array(rows, dtype=np.float64).reshape(-1, 7)
            return SampleTable(
                samples,
                [m for m, _ in marks],
                np.array(truth).reshape(-1, 3) if truth_i else None,
                [q for q, _ in points],
                [],
                [r for _, r in marks],
                [r for _, r in points],
            )

        rows, truth, marks, points = [], [], [], []
        line = 1
        try:
            for line, rec in enumerate(reader, start=2):
                if line - 2 < skip:
                    continue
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
                            raise TableError(
                                f"{path}: line {line}: column 'mark': {kind!r} "
                                "is not 'stop' or 'go'"
                            )
                        marks.append(((kind, rows[-1][0]), len(rows) - 1))
                if point_i is not None and rec[point_i].strip():
                    points.append(((rec[point_i].strip(), rows[-1][0]), len(rows) - 1))
                if len(rows) >= rows_per_part:
                    yield part(rows, truth, marks, points)
                    rows, truth, marks, points = [], [], [], []
        except UnicodeDecodeError:
            raise TableError(f"{path}: line {line + 1}: not UTF-8 text") from None
    if rows:
        yield part(rows, truth, marks, points)


def _number(text: str, path, line: int, col: str) -> float:
    text = text.strip()
    if not text:
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise TableError(f"{path}: line {line}: column {col!r}: {text!r} is not a number") from None


class _ClockWatch:
    """What a clock that steps back costs, chunk by chunk: the navigator drops each
    sample not later than the one before it. ``first_line``: the line of sample 0
    (None: rows are named by their index)."""

    def __init__(self, first_line: int | None) -> None:
        self.first_line = first_line
        self.last = math.nan  # the latest finite time
        self.high = -math.inf  # the highest finite time
        self.back = 0
        self.behind = 0
        self.first: tuple[int, float, float] | None = None  # (row, t, t before)

    def see(self, t: np.ndarray, row0: int) -> None:
        ok = np.flatnonzero(np.isfinite(t))
        if not ok.size:
            return
        tf = t[ok]
        prev = np.concatenate([[self.last], tf[:-1]])
        back = np.flatnonzero(prev >= tf)  # NaN before the first: no step
        if back.size and self.first is None:
            k = int(back[0])
            self.first = (row0 + int(ok[k]), float(tf[k]), float(prev[k]))
        self.back += back.size
        high = np.maximum.accumulate(np.concatenate([[self.high], tf]))[:-1]
        self.behind += int(np.count_nonzero(tf <= high))
        self.last, self.high = float(tf[-1]), max(self.high, float(tf.max()))

    def notes(self) -> list[str]:
        if self.first is None:
            return []
        i, t, before = self.first
        where = f"line {i + self.first_line}" if self.first_line is not None else f"row {i}"
        return [
            f"the time column steps back or repeats {self.back} time(s), first at {where} "
            f"(t {t:.6g} s after {before:.6g} s): the {self.behind} sample(s) "
            "not later than one before them are dropped"
        ]


# --- writing ------------------------------------------------------------------------


def table_format(path) -> str:
    """ "csv", "parquet" or "arrow", by the suffix of ``path`` (CSV unless it says one of
    the others)."""
    suffix = Path(path).suffix.lower()
    return "parquet" if suffix in PARQUET else "arrow" if suffix in ARROW else "csv"


def write_table(path, columns: dict[str, np.ndarray], format: str | None = None) -> None:
    """Write equal-length columns (numbers, or strings for 'mark') as ``format``: CSV,
    Parquet or Arrow IPC (default: by the suffix of ``path``)."""
    with TableWriter(path, format) as w:
        w.write(columns)


class TableWriter:
    """A table written chunk by chunk (``write`` equal-length columns, the same names
    each time; ``close``, or use it as a context manager): CSV, Parquet or Arrow IPC by
    ``format`` or the suffix of ``path``. What is held is a chunk's text or batch. The
    CSV is Arrow's: floats in their shortest text that reads back to the same bits (a
    replay of the CSV is the survey itself, the detector's decisions included), nan and
    inf as such. ``formats`` {name: printf format} and ``blank_nan`` (a float cell that
    is not finite left empty) make it numpy's text instead (the export's decimals)."""

    def __init__(
        self, path, format: str | None = None, formats: dict | None = None, blank_nan: bool = False
    ) -> None:
        self.path = Path(path)
        self.format = format or table_format(self.path)
        self.formats = formats or {}
        self.blank_nan = blank_nan
        if self.format != "csv" or not (self.formats or blank_nan):
            # Parquet and Arrow IPC, and the CSV in Arrow's shortest exact text
            need("pyarrow", f"writing {self.path.name} ({_KIND[self.format]})")
        self._fh = None
        self._writer = None  # Parquet or Arrow IPC
        self.rows = 0

    def __enter__(self) -> TableWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def write(self, columns: dict[str, np.ndarray]) -> None:
        if self.format != "csv":
            return self._write_batch(columns)
        names = list(columns)
        if self._fh is None:
            self._fh = open(self.path, "wb")
            self._fh.write((",".join(names) + "\n").encode())
        cols = [np.asarray(columns[name]) for name in names]
        n = len(cols[0]) if cols else 0
        if not self.formats and not self.blank_nan:
            self._write_arrow_text(names, cols)
            self.rows += n
            return
        for a in range(0, n, _TEXT_ROWS):  # a block's text at a time: bounded memory
            b = min(a + _TEXT_ROWS, n)
            text = []
            for name, c in zip(names, cols, strict=True):
                c = c[a:b]
                fmt = self.formats.get(name)
                if fmt is not None:
                    cell = np.char.mod(fmt, c)
                else:
                    cell = c.astype(str)
                if self.blank_nan and c.dtype.kind == "f":
                    cell = np.where(np.isfinite(c), cell, "")
                text.append(cell)
            self._fh.write(
                "".join(",".join(row) + "\n" for row in zip(*text, strict=True)).encode()
            )
        self.rows += n

    def _write_arrow_text(self, names, cols) -> None:
        """Arrow's CSV writer: floats in their shortest form that reads back to the same
        bits (eight times numpy's "%.17g" text), nan and inf as such; no quotes (the
        text columns are marks and names)."""
        import pyarrow as pa
        import pyarrow.csv as pacsv

        arrays = [pa.array(c.astype(str)) if c.dtype.kind in "OUS" else pa.array(c) for c in cols]
        table = pa.Table.from_arrays(arrays, names=names)
        pacsv.write_csv(
            table, self._fh, pacsv.WriteOptions(include_header=False, quoting_style="none")
        )

    def _write_batch(self, columns: dict[str, np.ndarray]) -> None:
        import pyarrow as pa

        arrays = {}
        for name, c in columns.items():
            c = np.asarray(c)
            arrays[name] = pa.array(c.astype(str) if c.dtype.kind == "O" else c)
        table = pa.table(arrays)
        if self._writer is None:
            if self.format == "parquet":
                import pyarrow.parquet as pq

                self._writer = pq.ParquetWriter(self.path, table.schema)
            else:
                import pyarrow.ipc as ipc

                self._writer = ipc.new_file(str(self.path), table.schema)
        self._writer.write_table(table)
        self.rows += table.num_rows

    def close(self) -> None:
        """Finish the file (one with no rows written has none: an empty CSV, no
        Parquet or Arrow file)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None
