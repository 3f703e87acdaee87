"""The session recorder: preallocated rows, and a dataset the offline pipeline reads back."""

from __future__ import annotations

import json
import math
import sys

import numpy as np
import pytest

from exo_codmp.dataset import NewTrial, load_dataset, write_dataset
from exo_codmp.errors import InputError
from exo_codmp.runtime.recorder import SessionRecorder, session_json_text


def test_rows_cross_blocks_without_loss() -> None:
    rec = SessionRecorder(["time_s", "x"], block_rows=7)
    row = rec.row_buffer()
    for k in range(50):
        row[0] = k * 1e-3
        row[1] = k * k
        rec.append(row)
    a = rec.array()
    assert a.shape == (50, 2) and rec.rows == 50
    np.testing.assert_array_equal(a[:, 1], np.arange(50) ** 2)
    cols = rec.column_dict()
    np.testing.assert_array_equal(cols["time_s"], np.arange(50) * 1e-3)
    rec.clear()
    assert rec.array().shape == (0, 2)


def test_max_rows_drops_and_counts() -> None:
    rec = SessionRecorder(["a"], block_rows=4, max_rows=10)
    r = rec.row_buffer()
    for _ in range(15):
        rec.append(r)
    assert rec.rows == 10 and rec.dropped == 5


def test_append_allocates_nothing_within_a_block() -> None:
    rec = SessionRecorder(["a", "b", "c"], block_rows=20_000)
    r = rec.row_buffer()
    rec.append(r)
    before = sys.getallocatedblocks()
    for _ in range(10_000):
        rec.append(r)
    assert sys.getallocatedblocks() - before < 20


def test_bad_columns_refused() -> None:
    with pytest.raises(InputError, match="unique"):
        SessionRecorder(["a", "a"])


def _session_columns(n: int = 8000, fs: float = 1000.0) -> dict[str, np.ndarray]:
    t = np.arange(n) / fs
    phase = 2 * np.pi * (t % 1.0)
    knee = 30 + 25 * np.sin(phase)
    hs = np.zeros(n)
    hs[(np.arange(n) % 1000) == 0] = 1.0
    return {
        "time_s": t,
        "knee_p1_deg": knee,
        "knee_p2_deg": knee + 1.0,
        "force_sagittal_n": 5 * np.cos(phase),
        "heel_strike_p1": hs,
        "heel_strike_p2": hs,
        "tau_cmd_nm": np.sin(phase),
    }


def test_session_json_writes_non_finite_numbers_as_null() -> None:
    meta = json.loads(session_json_text({"ticks": 8000, "worst": math.nan, "best": -math.inf,
                                         "faults": [{"reason": "x", "t_s": 1.0}],
                                         "arr": np.array([1.0, np.nan])}))
    assert meta["ticks"] == 8000 and meta["worst"] is None and meta["best"] is None
    assert meta["faults"] == [{"reason": "x", "t_s": 1.0}] and meta["arr"] == [1.0, None]


def test_recorded_columns_read_back_as_a_dataset(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The recorder's session layout (P1 wearer, P2 controller, heel strikes) is a dataset
    the offline pipeline cycles."""
    cols = _session_columns()
    parts = [{"id": "wearer", "pair": 1, "role": "P1", "tied_leg": "R"},
             {"id": "controller", "pair": 1, "role": "P2", "tied_leg": "R"}]
    out = tmp_path / "sess"
    write_dataset(out, name="session", participants=parts,
                  trials=[NewTrial(pair=1, trial=1, columns=cols)])
    ds = load_dataset(out)
    raw = ds.read_trial(1, 1)
    np.testing.assert_allclose(raw.columns["knee_p1_deg"], cols["knee_p1_deg"], rtol=1e-9)
    np.testing.assert_allclose(raw.columns["tau_cmd_nm"], cols["tau_cmd_nm"], atol=1e-9)
    proc = ds.process_trial(1, 1)
    assert len(proc.cycles["P1"]) == 7 and len(proc.cycles["P2"]) == 7
    np.testing.assert_allclose(proc.heel_strikes_s["P1"], np.arange(8.0), atol=1e-9)
