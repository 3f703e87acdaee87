"""The learned, gated force coupling (improved): no harm on a control, helps when informative.

Seeded; the fit protocol (evaluate_dataset, the coupling carried from trial to trial) on the
package generator's ``informative`` and ``control`` settings (sim_bench.synth.COUPLING_PRESETS).
Measured (seed 0): informative 1.847 vs 1.869 deg uncoupled; control 1.867 vs 1.867 deg.
"""

from __future__ import annotations

import numpy as np
import pytest

from exo_codmp.dataset import load_dataset
from exo_codmp.evaluation import EvalConfig, evaluate_dataset
from sim_bench.synth import SynthConfig, write_synth
from sim_bench.synth.generate import COUPLING_PRESETS


def _means(tmp_path, coupling: str, seed: int) -> tuple[float, float]:
    d = tmp_path / coupling
    write_synth(d, SynthConfig(seed=seed, **COUPLING_PRESETS[coupling]))
    rows = evaluate_dataset(load_dataset(d), EvalConfig(method="improved")).rows
    return (float(np.mean([r.rmse_codmp_deg for r in rows])),
            float(np.mean([r.rmse_uncoupled_deg for r in rows])))


@pytest.mark.slow
def test_force_coupling_does_no_harm_on_the_control(tmp_path) -> None:
    c, u = _means(tmp_path, "control", 0)
    assert c <= 1.01 * u, (c, u)


@pytest.mark.slow
def test_force_coupling_helps_when_the_force_is_informative(tmp_path) -> None:
    c, u = _means(tmp_path, "informative", 0)
    assert c < 0.995 * u, (c, u)
