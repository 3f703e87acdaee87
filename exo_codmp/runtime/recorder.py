"""Record a session into preallocated buffers, as the columns of a dataset `fit` reads.

The recorder keeps named float64 columns in preallocated blocks (one block of
``block_rows`` rows is allocated up front, another only when it fills: one allocation per
minute at 1 kHz by default, none per tick). :meth:`SessionRecorder.append` copies one row
from a vector the caller fills in place. The rows reach the disk while the session runs
through :mod:`exo_codmp.runtime.stream` (a dataset folder in format
``exo-codmp/three-legged`` 1.1 plus ``session.json``, :func:`session_json_text`). For an
exoskeleton session the "pair" is the wearer (P1: the measured knee, the foot-sensor heel
strikes) and the controller (P2: the knee reference it commanded, cycles at the same heel
strikes), coupled by the cuff force (``force_sagittal_n`` = interaction torque / lever arm),
so ``exo-codmp fit`` can fit it like a dyad trial. Every other column (commanded torque,
phase, safety state...) is kept in the CSV and ignored by the reader.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.errors import InputError

__all__ = ["SessionRecorder", "session_json_text"]


class SessionRecorder:
    """Named float64 columns, filled one row per tick without allocation.

    Parameters
    ----------
    columns:
        Column names (unique; units in the names, ``time_s`` first by convention).
    block_rows:
        Rows per preallocated block (default 60,000: one minute at 1 kHz).
    max_rows:
        Hard cap; rows beyond it are dropped and counted in :attr:`dropped` (default: none).
    """

    def __init__(
        self, columns: Sequence[str], block_rows: int = 60_000, max_rows: int | None = None
    ) -> None:
        cols = list(columns)
        if not cols or len(set(cols)) != len(cols):
            raise InputError("columns must be non-empty and unique", key="columns")
        if block_rows < 1:
            raise InputError("block_rows must be >= 1", key="block_rows")
        self.columns: tuple[str, ...] = tuple(cols)
        self.index = {c: i for i, c in enumerate(cols)}
        self.block_rows = int(block_rows)
        self.max_rows = max_rows
        self._blocks: list[np.ndarray] = [np.full((self.block_rows, len(cols)), np.nan)]
        # a tuple row is packed straight into the block's bytes (no numpy conversion)
        self._pack = struct.Struct(f"{len(cols)}d").pack_into
        self._row_bytes = 8 * len(cols)
        self._buf = self._blocks[-1].data.cast("B")
        self._n_in_block = 0
        self.rows = 0
        self.dropped = 0

    def row_buffer(self) -> np.ndarray:
        """A fresh NaN row vector the caller can keep and fill in place every tick."""
        return np.full(len(self.columns), np.nan)

    def append(self, row: np.ndarray | Sequence[float]) -> None:
        """Copy one row (``n_columns`` values: an array, or a tuple of floats, which is
        packed into the block without a numpy conversion) into the buffers."""
        if self.max_rows is not None and self.rows >= self.max_rows:
            self.dropped += 1
            return
        n = self._n_in_block
        if n == self.block_rows:
            block = np.full((self.block_rows, len(self.columns)), np.nan)
            self._blocks.append(block)
            self._buf = block.data.cast("B")
            n = 0
        if type(row) is tuple and len(row) * 8 == self._row_bytes:
            try:
                self._pack(self._buf, n * self._row_bytes, *row)
            except struct.error:  # not all floats: numpy converts (or raises) as before
                self._blocks[-1][n] = row
        else:
            self._blocks[-1][n] = row
        self._n_in_block = n + 1
        self.rows += 1

    def rows_between(self, start: int, stop: int) -> np.ndarray:
        """Rows ``start:stop`` (``0 <= start <= stop <= rows``), shape ``(stop - start,
        n_columns)``; a copy when they span two blocks, else a view of the block (rows
        already appended are never written again, so a view stays valid)."""
        if not 0 <= start <= stop <= self.rows:
            raise IndexError(f"rows {start}:{stop} outside 0:{self.rows}")
        br = self.block_rows
        b0 = start // br
        b1 = (stop - 1) // br if stop > start else b0
        if b0 == b1:
            return self._blocks[b0][start - b0 * br: stop - b0 * br]
        parts = [self._blocks[b0][start - b0 * br:]]
        parts.extend(self._blocks[b] for b in range(b0 + 1, b1))
        parts.append(self._blocks[b1][: stop - b1 * br])
        return np.concatenate(parts, axis=0)

    def array(self) -> np.ndarray:
        """All recorded rows, shape ``(rows, n_columns)`` (a copy)."""
        full = self._blocks[:-1]
        parts = [*full, self._blocks[-1][: self._n_in_block]]
        return np.concatenate(parts, axis=0) if parts else np.empty((0, len(self.columns)))

    def column_dict(self) -> dict[str, np.ndarray]:
        """``{name: (rows,) array}`` of everything recorded."""
        a = self.array()
        return {c: a[:, i].copy() for i, c in enumerate(self.columns)}

    def clear(self) -> None:
        """Forget the rows (keeps the first block)."""
        del self._blocks[1:]
        self._blocks[0].fill(np.nan)
        self._buf = self._blocks[0].data.cast("B")
        self._n_in_block = 0
        self.rows = 0
        self.dropped = 0


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _clean_json(obj: Any) -> Any:
    # NaN / inf are not JSON: write them as null
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Mapping):
        return {str(k): _clean_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _clean_json(obj.tolist())
    if isinstance(obj, np.generic):
        return _clean_json(obj.item())
    return obj


def session_json_text(session: Mapping[str, Any]) -> str:
    """``session`` as indented JSON, non-finite floats as null."""
    return json.dumps(_clean_json(session), indent=2, default=_json_default) + "\n"
