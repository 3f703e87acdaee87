"""``PhaseILC.coupling_record`` is ``coupling`` followed by ``record``: the same value, the
same recorded cycle (bit for bit) and the same refusal of non-finite input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from exo_codmp.dmp import DMPInputError, PhaseILC

_phase = st.floats(min_value=-20.0, max_value=20.0, allow_nan=False)
_err = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)


def _pair(n_bins: int, seed: int) -> tuple[PhaseILC, PhaseILC]:
    a = PhaseILC(n_bins=n_bins, Q=0.9, L=0.1, c=0.1, bound=5.0)
    rng = np.random.default_rng(seed)
    for _ in range(3):  # a learned, non-zero feedforward
        for ph in rng.uniform(0.0, 2 * math.pi, 200):
            a.record(float(ph), float(rng.normal(0.0, 2.0)))
        a.end_cycle()
    return a, PhaseILC.from_dict(a.to_dict())


@given(st.lists(st.tuples(_phase, _err), min_size=1, max_size=40),
       st.sampled_from([8, 25, 50]), st.integers(0, 3))
def test_coupling_record_equals_coupling_then_record(
        samples: list[tuple[float, float]], n_bins: int, seed: int) -> None:
    fused, split = _pair(n_bins, seed)
    assert np.array_equal(fused.feedforward, split.feedforward)
    for ph, e in samples:
        c = split.coupling(ph, e)
        split.record(ph, e)
        assert fused.coupling_record(ph, e) == c
    assert fused._sums == split._sums and fused._counts == split._counts
    fused.end_cycle()
    split.end_cycle()
    assert np.array_equal(fused.feedforward, split.feedforward)


@pytest.mark.parametrize("ph, e", [(math.nan, 0.0), (0.1, math.inf), (math.inf, 1.0),
                                   (0.2, -math.inf), (0.3, math.nan)])
def test_coupling_record_refuses_non_finite(ph: float, e: float) -> None:
    ilc, _ = _pair(25, 0)
    before = (list(ilc._sums), list(ilc._counts))
    with pytest.raises(DMPInputError):
        ilc.coupling_record(ph, e)
    assert (ilc._sums, ilc._counts) == before
