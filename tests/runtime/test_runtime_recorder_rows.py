"""SessionRecorder.append: a tuple row is packed straight into the block's bytes; it must give
what an array row gives, across block boundaries, with NaN, and after clear()."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_codmp.runtime.recorder import SessionRecorder


def test_tuple_rows_equal_array_rows() -> None:
    rng = np.random.default_rng(3)
    rows = rng.normal(0.0, 1e3, (23, 5))
    rows[4, 2] = math.nan
    rows[9, 0] = -math.inf
    a = SessionRecorder([f"c{i}" for i in range(5)], block_rows=4)
    b = SessionRecorder([f"c{i}" for i in range(5)], block_rows=4)
    for r in rows:
        a.append(r)
        b.append(tuple(r.tolist()))
    assert np.array_equal(a.array(), b.array(), equal_nan=True)
    assert np.array_equal(b.array(), rows, equal_nan=True) and b.rows == 23
    b.clear()
    b.append((1.0, 2, True, -0.0, 5.5))  # ints and bools pack as floats
    assert b.array().tolist() == [[1.0, 2.0, 1.0, -0.0, 5.5]]
    with pytest.raises((TypeError, ValueError)):
        b.append((1.0, "x", 3.0, 4.0, 5.0))  # not a number: numpy's error, as before
    with pytest.raises(ValueError):
        b.append((1.0, 2.0))  # wrong length
