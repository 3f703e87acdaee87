"""Benchmark of the coupling (issue 15): JSON lines, one per (generator, setting, seed, method).

    PYTHONPATH=. python benchmarks/coupling.py [--seeds 0,1,2] [--tune] [--out DIR]

For each dataset: ``exo-codmp``'s evaluation (the ``fit`` protocol) with ``paper`` and
``improved``; per line the mean RMSE of Co-DMP, of the same learner without the force
(uncoupled) and of the baseline over the 12 cells, cells where Co-DMP beats the baseline,
and the gain of the coupling ``1 - codmp / uncoupled``. Generators: ``synth`` (the package's,
``--coupling informative`` / ``control`` / ``kinematic``) and ``dyad2``
(benchmarks/_dyad2.py, written independently). With ``--tune`` each dataset also gets a line
``method = "improved --tune"``: the held-out scores of ``fit --tune`` (leave-one-pair-out:
every cell scored with the gains chosen on the other pair), so no number of that line was
chosen on the cells it scores. ``--time`` adds the wall time of each evaluation.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))

SETTINGS = (("synth", "informative"), ("synth", "control"), ("synth", "kinematic"),
            ("dyad2", "informative"), ("dyad2", "control"))


def _summary(c: np.ndarray, u: np.ndarray, b: np.ndarray) -> dict[str, float | int]:
    return {"codmp": round(float(c.mean()), 4), "uncoupled": round(float(u.mean()), 4),
            "baseline": round(float(b.mean()), 4), "wins": int((c < b).sum()),
            "cells": int(c.size), "coupling_gain": round(float(1 - c.mean() / u.mean()), 4)}


def _row(ds_dir: Path, method: str) -> dict[str, float | int]:
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation import EvalConfig, evaluate_dataset

    res = evaluate_dataset(load_dataset(ds_dir), EvalConfig(method=method))
    return _summary(np.array([r.rmse_codmp_deg for r in res.rows]),
                    np.array([r.rmse_uncoupled_deg for r in res.rows]),
                    np.array([r.rmse_baseline_deg for r in res.rows]))


def _tuned_row(ds_dir: Path) -> dict[str, object]:
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation import EvalConfig
    from exo_codmp.evaluation.tune import tune

    res, _cfg = tune(load_dataset(ds_dir), EvalConfig(method="improved"))
    cells = res.held_out_cells
    out: dict[str, object] = dict(_summary(
        np.array([c["rmse_codmp_deg"] for c in cells]),
        np.array([c["rmse_uncoupled_deg"] for c in cells]),
        np.array([c["rmse_baseline_deg"] for c in cells])))
    out["folds"] = [f["chosen"] for f in res.folds]
    return out


def main() -> int:
    from _dyad2 import write_dyad2

    from sim_bench.synth import SynthConfig, write_synth
    from sim_bench.synth.generate import COUPLING_PRESETS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--out", default=None)
    ap.add_argument("--tune", action="store_true", help="add the held-out `fit --tune` line")
    ap.add_argument("--time", action="store_true", help="add each evaluation's wall time")
    args = ap.parse_args()
    root = Path(args.out or tempfile.mkdtemp())
    for seed in (int(s) for s in args.seeds.split(",")):
        for gen, setting in SETTINGS:
            d = root / f"{gen}_{setting}_{seed}"
            if not d.exists():
                if gen == "synth":
                    write_synth(d, SynthConfig(seed=seed, **COUPLING_PRESETS[setting]))
                else:
                    write_dyad2(d, seed, setting == "informative")
            methods = ("paper", "improved", *(("improved --tune",) if args.tune else ()))
            for method in methods:
                t0 = time.perf_counter()
                row = _tuned_row(d) if method == "improved --tune" else _row(d, method)
                extra = {"wall_s": round(time.perf_counter() - t0, 2)} if args.time else {}
                print(json.dumps({"generator": gen, "setting": setting, "seed": seed,
                                  "method": method, **row, **extra}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
