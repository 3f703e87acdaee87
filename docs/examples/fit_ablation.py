"""Which of the `improved` learner's changes help? An ablation on synthetic datasets.

    python3 docs/examples/fit_ablation.py [--seed 0] [--cycles 5]

Writes three synthetic datasets into a temporary folder -- the default one
(`exo-codmp synth OUT --seed S`), one with the paper's two failure cases
(`--cadence-change --force-spike`) and one whose force is informative (`--coupling
informative`) -- and evaluates, with the protocol of `exo-codmp fit`
(docs/fitting.md), the paper's learner with the improvements switched on one after the other.
Prints a Markdown table: mean and worst Co-DMP RMSE over the 12 (trial, participant) cells and
how many cells beat the paper's baseline (LWR) and the global-regression baseline.
"""

from __future__ import annotations

import argparse
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from exo_codmp.dataset import load_dataset
from exo_codmp.dmp import LearnerConfig
from exo_codmp.evaluation import EvalConfig, evaluate_dataset
from sim_bench.synth import SynthConfig, write_synth
from sim_bench.synth.generate import COUPLING_PRESETS

STEPS = (
    ("+ global batch fit", ("regression",)),
    ("+ full-covariance RLS", ("rls", "rls_init", "memory_cycles")),
    ("+ heel-strike phase, adaptive tau", ("phase_mode", "tau_mode", "phase_hold")),
    ("+ coupling-consistent RLS target", ("coupled_target",)),
    ("+ learned, gated force coupling (no ILC)", ("force_model", "rls_psi_min", "rls_p_max")),
)


def variants() -> dict[str, LearnerConfig]:
    """The paper's learner, then the improved learner's settings switched on step by step."""
    imp = LearnerConfig.improved()
    cur = LearnerConfig.paper()
    out = {"paper": cur}
    for name, keys in STEPS:
        cur = replace(cur, **{k: getattr(imp, k) for k in keys})
        out[name if "tau" not in name else f"{name} (tau_mode={imp.tau_mode})"] = cur
    out["= improved (all its settings)"] = imp
    out["improved, no coupling (force removed)"] = replace(imp, force_model="ilc", c=0.0, Q=0.0)
    out["improved, coupling without the gate"] = replace(imp, force_gate=False)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--cycles", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="exo-codmp-ablation-") as tmp:
        sets = {
            f"synth --seed {args.seed}": SynthConfig(seed=args.seed),
            f"synth --seed {args.seed} --cadence-change --force-spike": SynthConfig(
                seed=args.seed, cadence_change=True, force_spike=True),
            f"synth --seed {args.seed} --coupling informative": SynthConfig(
                seed=args.seed, **COUPLING_PRESETS["informative"]),
        }
        print("| dataset | learner | mean RMSE (deg) | worst (deg) | beats LWR baseline |"
              " beats global baseline |")
        print("|---|---|---|---|---|---|")
        for label, cfg in sets.items():
            path = Path(tmp) / f"d{len(label)}"
            write_synth(path, cfg)
            ds = load_dataset(path)
            for name, lc in variants().items():
                res = {b: evaluate_dataset(ds, EvalConfig(cycles=args.cycles, learner=lc,
                                                          baseline=b)).rows
                       for b in ("lwr", "global")}
                co = np.array([r.rmse_codmp_deg for r in res["lwr"]])
                wins = {b: sum(r.rmse_codmp_deg < r.rmse_baseline_deg for r in rows)
                        for b, rows in res.items()}
                n = len(co)
                print(f"| `{label}` | {name} | {co.mean():.3f} | {co.max():.3f} | "
                      f"{wins['lwr']}/{n} | {wins['global']}/{n} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
