"""``exo-codmp demo``: the whole mission in one command, against the virtual bench.

1. synthesise a three-legged dyad dataset (``exo-codmp synth``'s generator);
2. fit it (``exo-codmp fit``'s evaluation: the paper's Table II, Co-DMP vs baseline) with
   ``--method paper`` and ``--method improved``, and print both tables, each with one sentence
   saying what the method is, and what a cell is;
3. run the nominal bench scenario with the paper fit's model (``exo-codmp bench``'s lockstep
   run);
4. write a report folder (default ``./exo-codmp-demo/``, written under the output contract,
   ``docs/outputs.md``: it replaces only an earlier demo report or an empty folder): the dataset,
   the fit outputs (``fit/`` paper, ``fit-improved/`` improved), the bench summary and session
   recording, and three plots (knee reference vs the wearer's knee and the exoskeleton joint
   with their differences, interaction torque per gait cycle, commanded torque against its
   limit), plus ``README.md`` with the figures.

Exit status (:mod:`exo_codmp.cli.exit_codes`): that of the bench step
(:func:`sim_bench.scoring.bench_exit`: 0 every check passed and no fault latched, 3 never
enabled, 4 a fault latched, 5 a check failed); the report is written in every case. 2 a bad
argument. The last line names the outcome.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from exo_codmp.cli.exit_codes import finish
from exo_codmp.errors import InputError
from exo_codmp.output_contract import FORCE_HELP

__all__ = ["register", "run"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "demo",
        help="synthesise, fit, run the controller against the bench, write a report",
        description="The whole mission on the virtual bench in one command: synthesise a "
        "three-legged dyad dataset, fit it with --method paper and --method improved and print "
        "the Table II of each (with what a cell is and what each method is), run the nominal "
        "bench scenario in lockstep with the paper fit's model, and write a report folder "
        "(README.md, both fits, the bench summary and session recording, plots of the knee "
        "tracking, the interaction torque per cycle and the commanded torque). Exit status: "
        "that of the bench run (0 every check passed, 3 never enabled, 4 a fault latched, 5 a "
        "check failed), 2 a bad argument.",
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


#: What each fit method is, one sentence each, printed above its Table II.
METHOD_SENTENCES: dict[str, str] = {
    "paper": "--method paper is the paper's formulation (Eqs. 2-17 as printed: tau from the "
             "first cycle, a free-running phase, the fixed-gain ILC force coupling) against "
             "the paper's baseline, a DMP batch-fitted by LWR on the previous cycle; the bench "
             "below runs this fit's model.",
    "improved": "--method improved is this project's measured variant (global regression, "
                "full RLS, the phase re-anchored at every heel strike, a learned force "
                "coupling that stays off until it helps on held-out cycles) against a "
                "baseline DMP with the same global regression.",
}
#: The methods the demo fits, in the order it prints them.
METHODS: tuple[str, ...] = ("paper", "improved")
#: The paper's own count (its Table II, real dyads): Co-DMP better in 5 of 12 cells.
PAPER_WINS = (5, 12)
#: The fit output folder of each method inside the report.
FIT_DIRS: dict[str, str] = {"paper": "fit", "improved": "fit-improved"}
#: ``safety_state`` column code of the ACTIVE state in a session recording.
_ACTIVE_CODE = 2


def _table2(result: Any) -> tuple[str, int]:
    """The Table II rows of one evaluation (a * where Co-DMP is better) and the win count."""
    lines = [f"{'pair':>4} {'trial':>5} {'who':>3}  {'Co-DMP':>8} {'baseline':>8}  (RMSE, deg)"]
    wins = 0
    for r in result.rows:
        better = r.rmse_codmp_deg < r.rmse_baseline_deg
        wins += better
        lines.append(f"{r.pair:>4} {r.trial:>5} {r.participant:>3}  {r.rmse_codmp_deg:8.3f} "
                     f"{r.rmse_baseline_deg:8.3f}{'  *' if better else ''}")
    return "\n".join(lines), wins


def table2_intro(result: Any) -> str:
    """What a cell of Table II is and what the paper found (one paragraph)."""
    n = len(result.rows)
    return (f"Table II on the synthetic dataset: each of the {n} cells is one participant in "
            f"one trial, scored by the knee RMSE (deg) of the Co-DMP and of the baseline DMP "
            f"over the first {result.config.cycles} predicted gait cycles; * marks a cell "
            f"where the Co-DMP's is lower. The paper's Table II (its real dyads) has the "
            f"Co-DMP lower in {PAPER_WINS[0]} of {PAPER_WINS[1]} cells.")


def table2_sections(results: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Per method (in :data:`METHODS` order): its sentence, its table, its count line."""
    out = []
    for method in METHODS:
        table, wins = _table2(results[method])
        out.append((METHOD_SENTENCES[method], table,
                    f"{method}: Co-DMP beats the baseline in {wins} of "
                    f"{len(results[method].rows)} cells"))
    return out


#: Width of the prose the demo prints (characters).
_WIDTH = 92
#: The closing pointer of the Table II text.
TABLE2_WHY = ("Why the paper's formulation loses on synthetic walkers, and what improved "
              "changes: docs/fitting.md.")


def table2_text(results: dict[str, Any]) -> str:
    """The Table II text the demo prints: the intro, then each method's sentence, table and
    count."""
    import textwrap

    parts = [textwrap.fill(table2_intro(results[METHODS[0]]), _WIDTH)]
    for sentence, table, count in table2_sections(results):
        parts += ["", textwrap.fill(sentence, _WIDTH), table, count]
    parts += ["", textwrap.fill(TABLE2_WHY, _WIDTH)]
    return "\n".join(parts)


def _num(v: Any) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def _rms(x: Any) -> float:
    import numpy as np

    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else float("nan")


def knee_figure(arrays: dict[str, Any], *, window_s: float = 4.0) -> Any:
    """The last ``window_s`` of active control: the Co-DMP knee reference, the wearer's knee
    and the exoskeleton joint, and below them their differences to the reference (the
    exoskeleton's is the tracking error the bench scores)."""
    import numpy as np

    from exo_codmp.evaluation.plots import legend_outside, new_figure

    t = np.asarray(arrays["time_s"])
    n = min(len(t), len(arrays["truth_t_s"]))
    t = t[:n]
    ref = np.asarray(arrays["knee_ref_deg"][:n])
    human = np.degrees(arrays["truth_knee_human_rad"][:n])
    exo = np.degrees(arrays["truth_knee_exo_rad"][:n])
    state = arrays.get("safety_state")
    active = (np.asarray(state[:n]) == _ACTIVE_CODE) if state is not None \
        else np.ones(n, dtype=bool)
    t_end = t[active][-1] if active.any() else (t[-1] if n else 0.0)
    win = (t >= t_end - window_s) & (t <= t_end)
    fig, (ax, err_ax) = new_figure(2, figsize=(10.0, 5.4), height_ratios=(1.6, 1.0))
    ax.plot(t[win], ref[win], color="tab:orange", lw=3.0, alpha=0.55, label="Co-DMP reference")
    ax.plot(t[win], human[win], color="k", lw=1.0, label="wearer's knee")
    ax.plot(t[win], exo[win], color="tab:blue", lw=1.0, ls="--", label="exoskeleton joint")
    ax.set_ylabel("knee flexion (deg)")
    ax.set_title(f"Bench run, the last {window_s:g} s of active control: the Co-DMP knee "
                 "reference\nvs the wearer's knee and the exoskeleton joint")
    legend_outside(ax)
    both = win & active
    err_ax.axhline(0.0, color="0.4", lw=0.6)
    tracking = exo - ref
    err_ax.plot(t[win], tracking[win], color="tab:blue", lw=1.0,
                label="exoskeleton - reference\n(tracking error),\n"
                f"RMS {_rms(tracking[both]):.2f} deg")
    err_ax.plot(t[win], (human - ref)[win], color="k", lw=1.0,
                label=f"wearer - reference,\nRMS {_rms((human - ref)[both]):.2f} deg")
    err_ax.set_ylabel("difference (deg)")
    err_ax.set_xlabel("time in the session (s)")
    legend_outside(err_ax)
    return fig


def interaction_figure(summary: dict[str, Any]) -> Any:
    """The RMS interaction torque per gait cycle of the bench run."""
    import numpy as np

    from exo_codmp.evaluation.plots import new_figure

    per = summary["interaction_torque_rms_per_cycle_nm"]
    fig, ax = new_figure(1, figsize=(7.0, 3.4))
    if per:
        ax.plot(np.arange(1, len(per) + 1), per, "o-", ms=3, color="tab:blue")
    else:
        ax.text(0.5, 0.5, "no complete gait cycle", ha="center", va="center",
                transform=ax.transAxes)
    ax.xaxis.get_major_locator().set_params(integer=True)
    ax.set_xlabel("gait cycle of the bench run")
    ax.set_ylabel("RMS interaction\ntorque (N·m)")
    ax.set_title("Interaction torque between wearer and exoskeleton, per gait cycle")
    ax.grid(alpha=0.3)
    return fig


def torque_figure(arrays: dict[str, Any], summary: dict[str, Any]) -> Any:
    """The commanded torque of the whole run within its limits: the configured limit and
    the limit in force at each tick (it ramps up at enable and down at the stop)."""
    import numpy as np

    from exo_codmp.evaluation.plots import legend_outside, new_figure

    t = np.asarray(arrays["time_s"])
    lim = summary["torque_limit_nm"]
    now = np.asarray(arrays["tau_limit_nm"])
    fig, ax = new_figure(1, figsize=(10.0, 3.6))
    ax.fill_between(t, -now, now, color="tab:green", alpha=0.12, lw=0,
                    label="allowed now: the limit\nramps up at enable (soft\nstart), "
                    "down at the stop")
    ax.plot(t, arrays["tau_cmd_nm"], lw=0.6, color="tab:blue", label="commanded torque")
    ax.axhline(lim, color="tab:red", lw=0.9, label=f"configured limit\n±{lim:g} N·m")
    ax.axhline(-lim, color="tab:red", lw=0.9)
    ax.set_xlabel("time in the session (s)")
    ax.set_ylabel("knee torque (N·m)")
    ax.set_title("Bench run: commanded knee torque vs its limit")
    legend_outside(ax)
    return fig


def _plots(arrays: dict[str, Any], summary: dict[str, Any], out: Path) -> list[str]:
    from exo_codmp.evaluation.plots import save_figure

    figures = {"knee_reference.png": knee_figure(arrays),
               "interaction_per_cycle.png": interaction_figure(summary),
               "torque.png": torque_figure(arrays, summary)}
    for name, fig in figures.items():
        save_figure(fig, out / name, dpi=90)
    return list(figures)


def run(args: argparse.Namespace) -> int:
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation import EvalConfig, evaluate_dataset, write_evaluation
    from exo_codmp.output_contract import claim_output, output_dir
    from exo_codmp.runtime.recorder import session_json_text
    from sim_bench import load_scenario
    from sim_bench.cli_bench import _jsonable, print_summary
    from sim_bench.orchestrate import run_bench
    from sim_bench.scoring import bench_exit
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
        print("[2/4] fitting (Co-DMP with learning vs baseline, --method paper and "
              "--method improved)", file=sys.stderr)
        results = {}
        for method in METHODS:
            results[method] = evaluate_dataset(ds, EvalConfig(method=method), label="dataset")
            write_evaluation(results[method], ds, tmp / FIT_DIRS[method], plots=True)
        fit_dir = tmp / FIT_DIRS["paper"]
        print("\n" + table2_text(results) + "\n")
        print(f"[3/4] bench: nominal scenario, {args.duration:g} s lockstep, the paper fit's "
              "model", file=sys.stderr)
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
            "## Table II (synthetic dyad dataset)", "", table2_intro(results["paper"]), "",
            *[line for sentence, table, count in table2_sections(results)
              for line in (sentence, "", "```", table, count, "```", "")],
            TABLE2_WHY, "",
            "Fit outputs: " + ", ".join(f"`{FIT_DIRS[m]}/` ({m})" for m in METHODS)
            + " (rmse.csv, model.json, plots). Dataset: `dataset/`.", "",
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
    code, detail = bench_exit(sc, summary)
    return finish("demo", code, f"bench {sc.name}: {detail}; report in {out}/")
