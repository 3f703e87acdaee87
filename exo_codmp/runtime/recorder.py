"""Record a session into preallocated buffers; write it at the end as a dataset `fit` reads.

The recorder keeps named float64 columns in preallocated blocks (one block of
``block_rows`` rows is allocated up front, another only when it fills: one allocation per
minute at 1 kHz by default, none per tick). :meth:`SessionRecorder.append` copies one row
from a vector the caller fills in place.

At the end of a session :func:`write_session` writes, atomically (the folder is built beside
its destination and swapped in), a dataset folder in format ``exo-codmp/three-legged`` v1 (the
dataset engineer's :func:`exo_codmp.dataset.write_dataset`) plus ``session.json`` with the loop
statistics, faults and configuration. For an exoskeleton session the "pair" is the wearer
(P1: the measured knee, the foot-sensor heel strikes) and the controller (P2: the knee
reference it commanded, cycles at the same heel strikes), coupled by the cuff force
(``force_sagittal_n`` = interaction torque / lever arm), so ``exo-codmp fit`` can fit it like a
dyad trial. Every other column (commanded torque, phase, safety state...) is kept in the CSV
and ignored by the reader. :func:`append_recorded_trial` adds a trial to an existing dataset
(acquisition, ``exo-codmp record``).
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp._atomic import atomic_write_text
from exo_codmp.errors import InputError
from exo_codmp.output_contract import OutputClaim, as_claim, output_dir

__all__ = ["SessionRecorder", "append_recorded_trial", "write_session"]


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


def write_session(
    out_dir: str | Path | OutputClaim,
    columns: Mapping[str, Any],
    *,
    session: Mapping[str, Any],
    name: str = "exo-codmp session",
    participants: Sequence[Mapping[str, Any]] | None = None,
    pair: int = 1,
    trial: int = 1,
    comments: Sequence[str] = (),
) -> Path:
    """Write a recorded session as a one-trial dataset folder plus ``session.json``.

    Parameters
    ----------
    out_dir:
        The folder to create, or a claim of it (the output contract, ``docs/outputs.md``;
        a path is claimed as command ``session``).
    columns:
        ``{name: (n,) array}``; must contain what the dataset format needs (``time_s``,
        ``knee_p1_deg``, ``knee_p2_deg``, gait events per participant, optionally a force).
    session:
        JSON-able statistics, faults and configuration for ``session.json``.
    participants:
        Participant mappings for ``dataset.toml`` (default: P1 "wearer", P2 "controller",
        both tied leg "R").

    Returns
    -------
    Path
        ``out_dir``.
    """
    from exo_codmp.dataset import NewTrial, write_dataset

    parts = list(participants) if participants is not None else [
        {"id": "wearer", "pair": pair, "role": "P1", "tied_leg": "R"},
        {"id": "controller", "pair": pair, "role": "P2", "tied_leg": "R"},
    ]
    trial_obj = NewTrial(pair=pair, trial=trial, columns=dict(columns),
                         comments=tuple(comments))
    claim = as_claim(out_dir, command="session")
    with output_dir(claim) as tmp:
        write_dataset(tmp, name=name, participants=parts, trials=[trial_obj])
        (tmp / "session.json").write_text(session_json_text(session), encoding="utf-8")
    return claim.path


def append_recorded_trial(
    dataset_dir: str | Path,
    columns: Mapping[str, Any],
    *,
    pair: int,
    trial: int,
    yaw0_deg: float | None = None,
    session: Mapping[str, Any] | None = None,
    comments: Sequence[str] = (),
) -> Path:
    """Append one recorded trial to an existing dataset; return the trial CSV's path.

    ``session``, if given, is written beside the CSV as ``pair{K}_trial{N}.session.json``.
    """
    from exo_codmp.dataset import NewTrial, append_trial

    entry = append_trial(dataset_dir, NewTrial(pair=pair, trial=trial, columns=dict(columns),
                                               yaw0_deg=yaw0_deg, comments=tuple(comments)))
    csv_path = Path(dataset_dir) / entry.file
    if session is not None:
        atomic_write_text(csv_path.with_suffix(".session.json"), session_json_text(session))
    return csv_path
