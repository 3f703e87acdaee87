"""``exo-codmp demo``: the whole mission in one command, against the virtual bench.

1. synthesise a three-legged dyad dataset (``exo-codmp synth``'s generator);
2. fit it (``exo-codmp fit``'s evaluation: the paper's Table II, Co-DMP vs baseline);
3. run the nominal bench scenario with the fitted model (``exo-codmp bench``'s lockstep run);
4. write a report folder (default ``./exo-codmp-demo/``, written under the output contract,
   ``docs/outputs.md``: it replaces only an earlier demo report or an empty folder): the dataset,
   the fit outputs, the bench summary and session recording, and three plots
   (knee reference vs the wearer's knee, interaction torque per gait cycle, commanded torque
   against its limit), plus ``README.md`` with the figures.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from exo_codmp.errors import InputError
from exo_codmp.output_contract import FORCE_HELP

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "demo",
        help="synthesise, fit, run the controller against the bench, write a report",
        description="Synthesise a dyad dataset, fit it (Table II), run the nominal bench "
        "scenario with the fitted model and write a report folder with plots.",
    )
    p.add_argument("--out", default="exo-codmp-demo", metavar="DIR",
                   help="report folder (default ./exo-codmp-demo)")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--duration", type=float, default=30.0, metavar="S",
                   help="bench run length in s (default 30; the scenario's own is 60)")
    p.add_argument("--seed", type=int, default=0, help="dataset seed (default 0)")
    p.add_argument("--pairs", type=int, default=2, help="pairs to synthesise (default 2)")
    p.add_argument("--trials", type=int, default=3, help="trials per pair (default 3)")
    p.set_defaults(func=run)


def _table2(result: Any) -> str:
    lines = [f"{'pair':>4} {'trial':>5} {'who':>3}  {'Co-DMP':>8} {'baseline':>8}  (RMSE, deg)"]
    wins = 0
    for r in result.rows:
        better = r.rmse_codmp_deg < r.rmse_baseline_deg
        wins += better
        lines.append(f"{r.pair:>4} {r.trial:>5} {r.participant:>3}  {r.rmse_codmp_deg:8.3f} "
                     f"{r.rmse_baseline_deg:8.3f}{'  *' if better else ''}")
    lines.append(f"Co-DMP beats the baseline in {wins} of {len(result.rows)} cells "
                 "(the paper: 5 of 12)")
    return "\n".join(lines)


def _num(v: Any) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _plots(arrays: dict[str, Any], summary: dict[str, Any], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = []
    t = arrays["time_s"]
    n = min(len(t), len(arrays["truth_t_s"]))
    t = t[:n]
    t_end = t[-1] if n else 0.0
    win = (t >= max(0.0, t_end - 4.0))
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.plot(t[win], arrays["knee_ref_deg"][:n][win], label="Co-DMP reference")
    ax.plot(t[win], np.degrees(arrays["truth_knee_human_rad"][:n][win]), label="wearer's knee")
    ax.plot(t[win], np.degrees(arrays["truth_knee_exo_rad"][:n][win]), "--",
            label="exoskeleton joint")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("knee flexion (deg)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("Knee reference vs the wearer's knee (last 4 s)")
    fig.tight_layout()
    fig.savefig(out / "knee_reference.png", dpi=90)
    plt.close(fig)
    names.append("knee_reference.png")

    per = summary["interaction_torque_rms_per_cycle_nm"]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ax.plot(np.arange(1, len(per) + 1), per, "o-", ms=3)
    ax.set_xlabel("gait cycle")
    ax.set_ylabel("RMS interaction torque (N·m)")
    ax.set_title("Interaction torque per gait cycle (ILC across cycles)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "interaction_per_cycle.png", dpi=90)
    plt.close(fig)
    names.append("interaction_per_cycle.png")

    fig, ax = plt.subplots(figsize=(8, 3.2))
    lim = summary["torque_limit_nm"]
    ax.plot(arrays["time_s"], arrays["tau_cmd_nm"], lw=0.6, label="commanded torque")
    ax.plot(arrays["time_s"], arrays["tau_limit_nm"], "k--", lw=0.8,
            label="limit now (soft start)")
    ax.plot(arrays["time_s"], -arrays["tau_limit_nm"], "k--", lw=0.8)
    ax.axhline(lim, color="r", lw=0.8, label=f"torque limit ±{lim:g} N·m")
    ax.axhline(-lim, color="r", lw=0.8)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("torque (N·m)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("Commanded torque vs limit")
    fig.tight_layout()
    fig.savefig(out / "torque.png", dpi=90)
    plt.close(fig)
    names.append("torque.png")
    return names


def run(args: argparse.Namespace) -> int:
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation import EvalConfig, evaluate_dataset, write_evaluation
    from exo_codmp.output_contract import claim_output, output_dir
    from exo_codmp.runtime.recorder import session_json_text
    from sim_bench import load_scenario
    from sim_bench.cli_bench import _jsonable, print_summary, run_bench
    from sim_bench.synth import SynthConfig, write_synth

    if not (args.duration > 0):
        raise InputError(f"must be > 0, got {args.duration}", key="--duration")
    try:
        synth_cfg = SynthConfig(pairs=args.pairs, trials=args.trials, seed=args.seed)
    except ValueError as err:
        raise InputError(str(err), key="--pairs") from err
    t0 = time.perf_counter()
    out = Path(args.out)
    claim = claim_output(out, command="demo", force=args.force)
    with output_dir(claim) as tmp:
        print(f"[1/4] synthesising {args.pairs} pairs x {args.trials} trials (seed "
              f"{args.seed})", file=sys.stderr)
        write_synth(tmp / "dataset", synth_cfg)
        ds = load_dataset(tmp / "dataset")
        print("[2/4] fitting (Co-DMP with learning vs baseline, paper method)",
              file=sys.stderr)
        result = evaluate_dataset(ds, EvalConfig(method="paper"), label="dataset")
        fit_dir = write_evaluation(result, ds, tmp / "fit", plots=True)
        table = _table2(result)
        print("\nTable II (synthetic dataset)\n" + table + "\n")
        print(f"[3/4] bench: nominal scenario, {args.duration:g} s lockstep, fitted model",
              file=sys.stderr)
        sc = load_scenario("nominal").with_changes(duration_s=float(args.duration))
        res = run_bench(sc, model_path=fit_dir / "model.json",
                        record_dir=tmp / "bench" / "session")
        summary = _jsonable(res.summary)
        print("Bench summary")
        print_summary(summary)
        print("[4/4] writing the report", file=sys.stderr)
        (tmp / "bench" / "summary.json").write_text(session_json_text(summary))
        plots = _plots(res.arrays, summary, tmp)
        per = summary["interaction_torque_rms_per_cycle_nm"]
        readme = [
            "# exo-codmp demo report", "",
            f"Generated by `exo-codmp demo` in {time.perf_counter() - t0:.1f} s.", "",
            "## Table II (synthetic dyad dataset, `--method paper`)", "", "```", table, "```",
            "", "Fit outputs: `fit/` (rmse.csv, model.json, plots). Dataset: `dataset/`.", "",
            f"## Bench: nominal scenario, {args.duration:g} s, lockstep", "",
            f"- tracking RMSE: {_num(summary['tracking_rmse_deg'])} deg",
            "- RMS interaction torque, first / last cycle: "
            + (f"{per[0]:.3f} / {per[-1]:.3f} N·m" if per else "n/a (no complete cycle)"),
            f"- max |commanded torque|: {summary['max_abs_torque_nm']:.3f} N·m "
            f"(limit {summary['torque_limit_nm']:g}), violations "
            f"{summary['torque_limit_violations']}",
            f"- real-time factor: {summary['realtime_factor']:.2f}",
            f"- final state: {summary['final_state']}", "",
            "Full figures: `bench/summary.json`; the session recording (dataset format, "
            "readable by `exo-codmp fit`/`inspect`): `bench/session/`.", "",
            *[f"![{p}]({p})" for p in plots], "",
        ]
        (tmp / "README.md").write_text("\n".join(readme), encoding="utf-8")
    print(f"wrote {out}/ in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
    return 0
