"""``fit --method paper`` against an independent re-implementation of the paper (oracle).

The oracle (tests/dmp/paper_reference.py) is written from Eqs. 2-17 and does not import
exo_codmp.dmp (own basis, batch fit, per-basis RLS as printed, ILC, RK4 integrator). Inputs
are taken from the evaluation protocol (dataset processing is not under test here).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from paper_reference import paper_algorithm1  # noqa: E402

from exo_codmp.cli import main  # noqa: E402
from exo_codmp.dataset import load_dataset  # noqa: E402
from exo_codmp.evaluation import EvalConfig  # noqa: E402
from exo_codmp.evaluation.protocol import prepare_inputs, scored_cycles  # noqa: E402
from sim_bench.synth import SynthConfig, write_synth  # noqa: E402


@pytest.mark.slow
@pytest.mark.parametrize("seed,coupling", [(0, "default"), (4, "informative")])
def test_fit_paper_matches_the_independent_reimplementation(tmp_path, capsys, seed: int,
                                                            coupling: str) -> None:
    from sim_bench.synth.generate import COUPLING_PRESETS

    ds_dir = tmp_path / "ds"
    write_synth(ds_dir, SynthConfig(pairs=2, trials=2, seed=seed, duration_s=9.0,
                                    **COUPLING_PRESETS[coupling]))
    assert main(["fit", str(ds_dir), "--out", str(tmp_path / "fit"), "--method", "paper",
                 "--no-plots", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    ds = load_dataset(ds_dir)
    worst = 0.0
    for t in sorted((t.pair, t.trial) for t in ds.trials):
        x = prepare_inputs(ds, *t, EvalConfig(method="paper"))
        ref = paper_algorithm1(x.t_s, x.y1, x.y2, x.force, x.cycles1, x.cycles2)
        for role, r, y, cy in (("P1", ref[0], x.y1, x.cycles1), ("P2", ref[1], x.y2, x.cycles2)):
            m = np.zeros(y.size, bool)
            for a, b in scored_cycles(cy, 5):
                m[a:b] = True
            rmse_ref = float(np.sqrt(np.mean((r[m] - y[m]) ** 2)))
            row = next(w for w in rows if (w["pair"], w["trial"], w["role"]) == (*t, role))
            worst = max(worst, abs(rmse_ref - row["rmse_codmp_deg"]))
    # measured: <= 0.006 deg (RK4 vs exact discretisation); with the former psi < 1e-6
    # freeze the package differed by up to ~1 deg
    assert worst < 0.05
