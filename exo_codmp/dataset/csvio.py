"""Reading and writing the trial CSV files (numbers only, header row, ``#`` comments).

Parsing is numpy's C reader over all data rows at once; only when it fails does a Python
scan run, to name the first bad line and column. Empty cells and ``nan`` read as NaN;
``inf`` and anything else not a number are errors.

A file that is still being appended to, or whose writer was killed (format 1.1,
``status = "recording"``), is read with ``complete_rows_only``: only the text up to its last
newline counts (the rows a streaming writer finished), so a last row cut anywhere, even
inside a number, is left out instead of being read as a shorter number.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from exo_codmp.dataset.errors import (
    DatasetError,
    EmptyFileError,
    FormatError,
    MissingFileError,
    NonNumericError,
)
from exo_codmp.userfiles import MAX_CSV_BYTES, decode_text, read_bytes

__all__ = ["CsvTable", "complete_rows", "csv_header_text", "csv_row_format", "format_csv",
           "parse_csv_text", "read_csv"]

_NEWLINE = re.compile(r"\r\n|\r|\n")


@dataclass(frozen=True)
class CsvTable:
    names: list[str]
    data: NDArray[np.float64]  # shape (n_rows, n_columns)
    header_line: int  # 1-based
    line_numbers: NDArray[np.int64]  # 1-based file line of each row
    comments: tuple[str, ...]
    #: Bytes after the last newline left out by ``complete_rows_only`` (an incomplete row).
    ignored_tail_bytes: int = 0

    def columns(self) -> dict[str, NDArray[np.float64]]:
        return {name: np.ascontiguousarray(self.data[:, j]) for j, name in enumerate(self.names)}


def complete_rows(raw: bytes) -> bytes:
    """The part of a streamed file its writer finished: up to the last newline, and before
    any NUL byte (a file system may leave zeros at the end of a file after a power cut)."""
    nul = raw.find(b"\0")
    if nul >= 0:
        raw = raw[:nul]
    return raw[: raw.rfind(b"\n") + 1]


def read_csv(path: Path, display: str | None = None, *, complete_rows_only: bool = False
             ) -> CsvTable:
    """Read and parse one trial CSV; ``display`` is the name used in error messages.

    ``complete_rows_only``: read only the complete lines of a file whose writer may have
    stopped mid-row (:func:`complete_rows`); the bytes left out are in
    :attr:`CsvTable.ignored_tail_bytes`.
    """
    src = display if display is not None else str(path)
    if not path.exists():
        raise MissingFileError("file not found", source=src)
    if not path.is_file():
        raise MissingFileError("not a regular file", source=src)
    raw = read_bytes(path, source=src, max_bytes=MAX_CSV_BYTES, error=FormatError)
    ignored = 0
    if complete_rows_only:
        kept = complete_rows(raw)
        ignored = len(raw) - len(kept)
        raw = kept
    table = parse_csv_text(decode_text(raw, source=src, error=NonNumericError), src)
    if ignored:
        table = CsvTable(table.names, table.data, table.header_line, table.line_numbers,
                         table.comments, ignored)
    return table


def _refuse_non_ascii(row: str, names: list[str], source: str, line: int) -> None:
    for c, cell in enumerate(row.split(",")):
        if not cell.isascii():
            raise NonNumericError(f"not a number: {cell.strip()[:40]!r} (numbers are ASCII "
                                  "digits, sign, '.', 'e')", source=source, line=line,
                                  column=names[c] if c < len(names) else c + 1)


def _cell_error(cell: str) -> str | None:
    s = cell.strip()
    if s == "":
        return None
    try:
        v = float(s)
    except ValueError:
        return f"not a number: {s[:40]!r}"
    if "_" in s:
        return f"not a number: {s[:40]!r}"
    if math.isinf(v):
        return f"not a finite number: {s[:40]!r}"
    return None


def parse_csv_text(text: str, source: str) -> CsvTable:
    """Parse the text of a trial CSV (see module docstring); errors name ``source``."""
    if text.strip() == "":
        raise EmptyFileError("empty file", source=source)
    # lines end at "\n", "\r\n" or "\r" only (universal newlines): str.splitlines would also
    # split at U+2028, U+0085, form feeds... and so shift every line number after them
    lines = _NEWLINE.split(text)
    if lines and lines[-1] == "":
        lines.pop()
    comments: list[str] = []
    header_idx = -1
    for i, ln in enumerate(lines):
        s = ln.strip()
        if s == "":
            continue
        if s.startswith("#"):
            comments.append(s[1:].strip())
            continue
        header_idx = i
        break
    if header_idx < 0:
        raise EmptyFileError("no header row (only comments)", source=source)
    header_line = header_idx + 1
    names = [n.strip() for n in lines[header_idx].split(",")]
    for j, n in enumerate(names):
        if n == "":
            raise FormatError("empty column name in the header", source=source,
                              line=header_line, column=j + 1)
        if n in names[:j]:
            raise FormatError("duplicate column name", source=source, line=header_line,
                              column=n)
    body: list[str] = []
    numbers: list[int] = []
    for i in range(header_idx + 1, len(lines)):
        s = lines[i].strip()
        if s == "" or s.startswith("#"):
            continue
        if not s.isascii():  # numbers are ASCII: "１２" or "٣" is not a number here
            _refuse_non_ascii(s, names, source, i + 1)
        body.append(s)
        numbers.append(i + 1)
    if not body:
        raise EmptyFileError("no data rows after the header", source=source, line=header_line)
    ncol = len(names)
    line_numbers = np.asarray(numbers, dtype=np.int64)
    # Ragged rows first: a cheap per-line count, then the C parser on everything.
    counts = np.fromiter((s.count(",") for s in body), dtype=np.int64, count=len(body))
    bad = np.flatnonzero(counts != ncol - 1)
    if bad.size:
        k = int(bad[0])
        raise NonNumericError(
            f"expected {ncol} comma-separated fields, found {int(counts[k]) + 1}",
            source=source, line=numbers[k])
    try:
        data = np.loadtxt(body, delimiter=",", dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        data = _parse_slow(body, numbers, names, source)
    if data.shape != (len(body), ncol):  # pragma: no cover - guarded by the count above
        raise DatasetError(f"parsed shape {data.shape}, expected {(len(body), ncol)}",
                           source=source)
    inf = np.isinf(data)
    if inf.any():
        r, c = (int(v[0]) for v in np.nonzero(inf))
        raise NonNumericError("not a finite number (inf)", source=source, line=numbers[r],
                              column=names[c])
    return CsvTable(names, data, header_line, line_numbers, tuple(comments))


def _parse_slow(body: list[str], numbers: list[int], names: list[str], source: str
                ) -> NDArray[np.float64]:
    """Cell-by-cell parse: empty cells become NaN; the first bad cell raises with its place."""
    out = np.empty((len(body), len(names)), dtype=np.float64)
    for r, s in enumerate(body):
        cells = s.split(",")
        for c, cell in enumerate(cells):
            msg = _cell_error(cell)
            if msg is not None:
                raise NonNumericError(msg, source=source, line=numbers[r], column=names[c])
            cs = cell.strip()
            out[r, c] = float(cs) if cs else math.nan
    return out


def csv_header_text(names: Sequence[str], comments: Sequence[str] = ()) -> str:
    """The ``# comment`` lines and the header row of a trial CSV (newline-terminated)."""
    for name in names:
        if not isinstance(name, str) or not name or any(ch in name for ch in ",\n\r#"):
            raise FormatError(f"bad column name {name!r}", key="columns")
    lines = [f"# {c}".rstrip() for c in (str(c).replace("\n", " ") for c in comments)]
    lines.append(",".join(names))
    return "\n".join(lines) + "\n"


def csv_row_format(names: Sequence[str], float_format: str = "%.10g",
                   time_format: str = "%r") -> str:
    """The printf format of one data row (without its newline): ``time_s`` with
    ``time_format``, every other column with ``float_format``."""
    return ",".join(time_format if name == "time_s" else float_format for name in names)


def format_csv(
    columns: Mapping[str, ArrayLike],
    *,
    comments: Sequence[str] = (),
    float_format: str = "%.10g",
    time_format: str = "%r",
) -> str:
    """Text of a trial CSV: ``# comment`` lines, the header, one row per sample.

    ``time_s`` is written with ``time_format`` (default ``%r``: the shortest exact text, so
    increasing stays strictly increasing); other columns with ``float_format``; NaN as ``nan``.
    """
    names = list(columns)
    if not names:
        raise FormatError("a trial needs at least one column", key="columns")
    header = csv_header_text(names, comments)
    arrays = []
    n = -1
    for name in names:
        a = np.asarray(columns[name], dtype=np.float64)
        if a.ndim != 1:
            raise FormatError(f"column must be 1-D, got shape {a.shape}", key=f"columns.{name}")
        if n < 0:
            n = a.size
        elif a.size != n:
            raise FormatError(f"column has {a.size} samples, expected {n}", key=f"columns.{name}")
        arrays.append(a)
    if n <= 0:
        return header
    row_fmt = csv_row_format(names, float_format, time_format) + "\n"
    table = np.stack(arrays, axis=1)
    return header + "".join(row_fmt % tuple(row) for row in table.tolist())
