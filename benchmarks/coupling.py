"""Benchmark of the coupling (issue 15): JSON lines, one per (generator, setting, seed, method).

    PYTHONPATH=. python benchmarks/coupling.py [--seeds 0,1,2] [--tune] [--out DIR]
    PYTHONPATH=. python benchmarks/coupling.py --report [--dev 0,1,2] [--held-out 3,4,5,6,7,8]

``--report`` (``improved`` only) prints one JSON line per generator x setting x seed set
(``dev``: the seeds the learner's structure and defaults were chosen on; ``held_out``: seeds
nothing was chosen on) with the mean RMSE of Co-DMP / uncoupled / baseline over the seeds,
``pct_below_uncoupled`` (``100 (1 - codmp / uncoupled)`` of those means), the cells where
Co-DMP beats the baseline (total and per seed, of 12 each), and for the controls
``control_within_1pct``; a dataset the fit refuses is a line with ``refused`` and the
reason (never silently dropped). Then the spike case: ``exo-codmp synth --coupling
informative --force-spike`` and ``--coupling default --force-spike`` (seed 0), pair 1
trial 3 (the stumble), both participants, coupled and uncoupled.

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


def _dataset(root: Path, gen: str, setting: str, seed: int) -> Path:
    from _dyad2 import write_dyad2

    from sim_bench.synth import SynthConfig, write_synth
    from sim_bench.synth.generate import COUPLING_PRESETS

    d = root / f"{gen}_{setting}_{seed}"
    if not d.exists():
        if gen == "synth":
            write_synth(d, SynthConfig(seed=seed, **COUPLING_PRESETS[setting]))
        else:
            write_dyad2(d, seed, setting == "informative")
    return d


def _cells(ds_dir: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation import EvalConfig, evaluate_dataset

    rows = evaluate_dataset(load_dataset(ds_dir), EvalConfig(method="improved")).rows
    return (np.array([r.rmse_codmp_deg for r in rows]),
            np.array([r.rmse_uncoupled_deg for r in rows]),
            np.array([r.rmse_baseline_deg for r in rows]))


def _report_set(root: Path, gen: str, setting: str, label: str, seeds: list[int],
                ) -> dict[str, object]:
    from exo_codmp.errors import InputError

    per: list[tuple[float, float, float, int]] = []
    refused: list[dict[str, object]] = []
    for seed in seeds:
        try:
            c, u, b = _cells(_dataset(root, gen, setting, seed))
        except InputError as err:  # the fit refuses the dataset: say so
            refused.append({"seed": seed, "reason": str(err)})
            continue
        per.append((float(c.mean()), float(u.mean()), float(b.mean()), int((c < b).sum())))
    out: dict[str, object] = {"generator": gen, "setting": setting, "seeds": label,
                              "seed_list": [s for s in seeds
                                            if s not in {r["seed"] for r in refused}]}
    if per:
        arr = np.array(per)
        cm, um, bm = (float(v) for v in arr[:, :3].mean(axis=0))
        pct = 100.0 * (1.0 - cm / um)
        out.update({"codmp": round(cm, 4), "uncoupled": round(um, 4), "baseline": round(bm, 4),
                    "pct_below_uncoupled": round(pct, 2),
                    "wins_per_seed": [int(w) for w in arr[:, 3]],
                    "wins": int(arr[:, 3].sum()), "cells": 12 * len(per)})
        if setting == "control":
            out["control_within_1pct"] = bool(abs(pct) <= 1.0)
    if refused:
        out["refused"] = refused
    return out


def _spike_lines(root: Path) -> list[dict[str, object]]:
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation import EvalConfig, evaluate_dataset
    from sim_bench.synth import SynthConfig, write_synth
    from sim_bench.synth.generate import COUPLING_PRESETS

    out = []
    for setting in ("informative", "default"):
        d = root / f"spike_{setting}"
        if not d.exists():
            write_synth(d, SynthConfig(seed=0, force_spike=True,
                                       **COUPLING_PRESETS.get(setting, {})))
        rows = evaluate_dataset(load_dataset(d), EvalConfig(method="improved")).rows
        for r in rows:
            if r.pair == 1 and r.trial == 3:
                out.append({"spike_case": f"synth --seed 0 --coupling {setting} --force-spike",
                            "pair": 1,
                            "trial": 3, "role": r.role,
                            "codmp": round(r.rmse_codmp_deg, 4),
                            "uncoupled": round(r.rmse_uncoupled_deg, 4),
                            "baseline": round(r.rmse_baseline_deg, 4)})
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0,1,2")
    ap.add_argument("--out", default=None)
    ap.add_argument("--tune", action="store_true", help="add the held-out `fit --tune` line")
    ap.add_argument("--time", action="store_true", help="add each evaluation's wall time")
    ap.add_argument("--report", action="store_true",
                    help="summary per generator x setting x seed set, and the spike case")
    ap.add_argument("--dev", default="0,1,2", help="development seeds (--report)")
    ap.add_argument("--held-out", default="3,4,5,6,7,8", help="held-out seeds (--report)")
    args = ap.parse_args()
    root = Path(args.out or tempfile.mkdtemp())
    if args.report:
        sets = (("dev", [int(s) for s in args.dev.split(",")]),
                ("held_out", [int(s) for s in args.held_out.split(",")]))
        for gen, setting in (("synth", "informative"), ("synth", "control"),
                             ("dyad2", "informative"), ("dyad2", "control")):
            for label, seeds in sets:
                print(json.dumps(_report_set(root, gen, setting, label, seeds)), flush=True)
        for line in _spike_lines(root):
            print(json.dumps(line), flush=True)
        return 0
    for seed in (int(s) for s in args.seeds.split(",")):
        for gen, setting in SETTINGS:
            d = _dataset(root, gen, setting, seed)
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
