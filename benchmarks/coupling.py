"""Benchmark of the coupling (issue 15): JSON lines, one per (generator, setting, seed, method).

    PYTHONPATH=. python benchmarks/coupling.py [--seeds 0,1,2] [--out DIR]

For each dataset: ``exo-codmp``'s evaluation (the ``fit`` protocol) with ``paper`` and
``improved``; per line the mean RMSE of Co-DMP, of the same learner without the force
(uncoupled) and of the baseline over the 12 cells, cells where Co-DMP beats the baseline,
and the gain of the coupling ``1 - codmp / uncoupled``. Generators: ``synth`` (the package's,
``--coupling informative`` / ``control``) and ``dyad2`` (benchmarks/_dyad2.py, written
independently and never used to choose anything).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))


def _row(ds_dir: Path, method: str) -> dict[str, float | int]:
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation import EvalConfig, evaluate_dataset

    res = evaluate_dataset(load_dataset(ds_dir), EvalConfig(method=method))
    c = np.array([r.rmse_codmp_deg for r in res.rows])
    u = np.array([r.rmse_uncoupled_deg for r in res.rows])
    b = np.array([r.rmse_baseline_deg for r in res.rows])
    return {"codmp": round(float(c.mean()), 4), "uncoupled": round(float(u.mean()), 4),
            "baseline": round(float(b.mean()), 4), "wins": int((c < b).sum()),
            "cells": int(c.size), "coupling_gain": round(float(1 - c.mean() / u.mean()), 4)}


def main() -> int:
    from _dyad2 import write_dyad2

    from sim_bench.synth import SynthConfig, write_synth
    from sim_bench.synth.generate import COUPLING_PRESETS

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    root = Path(args.out or tempfile.mkdtemp())
    for seed in (int(s) for s in args.seeds.split(",")):
        for gen, setting in (("synth", "informative"), ("synth", "control"),
                             ("dyad2", "informative"), ("dyad2", "control")):
            d = root / f"{gen}_{setting}_{seed}"
            if gen == "synth":
                write_synth(d, SynthConfig(seed=seed, **COUPLING_PRESETS[setting]))
            else:
                write_dyad2(d, seed, setting == "informative")
            for method in ("paper", "improved"):
                print(json.dumps({"generator": gen, "setting": setting, "seed": seed,
                                  "method": method, **_row(d, method)}), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
