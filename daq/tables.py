"""CSV tables of samples, marks and states (the replay format in README)."""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

import numpy as np

SAMPLE_COLUMNS = ("t", "ax", "ay", "az", "gx", "gy", "gz")
TRUTH_COLUMNS = ("x_true", "y_true", "z_true")
MARK_KINDS = ("stop", "go")


class TableError(ValueError):
    """A CSV that cannot be read as survey data; the message names line and column."""


@dataclass
class SampleTable:
    samples: np.ndarray  # (n, 7) t, f (m/s^2), w (rad/s)
    marks: list[tuple[str, float]]  # from the optional 'mark' column
    truth: np.ndarray | None  # (n, 3) from x_true, y_true, z_true
    points: list[tuple[str, float]]  # (name, t) from the optional 'point' column


def read_samples(path) -> SampleTable:
    """Read a sample CSV: samples, marks, truth and known-point names.

    Empty cells and ``nan`` are kept as NaN (the navigator flags and skips those
    samples); text that is not a number is an error naming its line and column.
    """
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise TableError(f"{path}: empty file, expected a header line") from None
        missing = [c for c in SAMPLE_COLUMNS if c not in header]
        if missing:
            raise TableError(f"{path}: line 1: missing column(s) {', '.join(missing)}")
        idx = [header.index(c) for c in SAMPLE_COLUMNS]
        mark_i = header.index("mark") if "mark" in header else None
        point_i = header.index("point") if "point" in header else None
        truth_i = (
            [header.index(c) for c in TRUTH_COLUMNS]
            if all(c in header for c in TRUTH_COLUMNS)
            else None
        )
        rows, truth, marks, points = [], [], [], []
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
                        raise TableError(
                            f"{path}: line {line}: column 'mark': {kind!r} is not 'stop' or 'go'"
                        )
                    marks.append((kind, rows[-1][0]))
            if point_i is not None and rec[point_i].strip():
                points.append((rec[point_i].strip(), rows[-1][0]))
    if not rows:
        raise TableError(f"{path}: no data rows")
    return SampleTable(np.array(rows), marks, np.array(truth) if truth_i else None, points)


def _number(text: str, path, line: int, col: str) -> float:
    text = text.strip()
    if not text:
        return math.nan
    try:
        return float(text)
    except ValueError:
        raise TableError(f"{path}: line {line}: column {col!r}: {text!r} is not a number") from None


def write_table(path, columns: dict[str, np.ndarray]) -> None:
    """Write equal-length columns (numbers, or strings for 'mark') as CSV."""
    names = list(columns)
    n = len(next(iter(columns.values())))
    buf = io.StringIO()
    buf.write(",".join(names) + "\n")
    cols = []
    for name in names:
        c = np.asarray(columns[name])
        if c.dtype.kind in "fc":
            # 17 digits: a float64 reads back to the same bits, so a replay of the
            # CSV is the survey itself (the detector's decisions included)
            cols.append(np.char.mod("%.17g", c))
        else:
            cols.append(c.astype(str))
    for i in range(n):
        buf.write(",".join(col[i] for col in cols) + "\n")
    with open(path, "w") as fh:
        fh.write(buf.getvalue())
