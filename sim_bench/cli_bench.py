"""``exo-codmp bench``: the argparse shell over :mod:`sim_bench.orchestrate` (the runs) and
:mod:`sim_bench.scoring` (the summary, the checks, the exit status); the controller settings
are :data:`sim_bench.bench_config.BENCH`.

The controller is exactly what ``exo-codmp run`` deploys (:class:`exo_codmp.runtime.ExoController`:
CAN drivers, Co-DMP reference, tracking QP, safety monitor, MIT frames) talking CAN to the
bench's emulated actuator and sensors. Transports:

- ``--bus virtual`` (default): one process. Lockstep by default (simulated time, as fast as
  the computer allows, deterministic for a seed): the loop's clock steps the bench to every
  release. ``--realtime`` paces the same loop on the wall clock.
- ``--bus lockstep``: the same single-process run over :class:`sim_bench.transports.LockstepBus`
  (interface ``sim_lockstep``): the same frames in the same order as ``virtual``, without
  python-can's deep copy of every frame per receiver (faster; docs/bench.md, "Transports").
- ``--bus udp_multicast``: two processes (controller and bench) exchanging real CAN frames
  over python-can's udp_multicast, in real time, INSIDE A PRIVATE NETWORK NAMESPACE only
  (``sim_bench.netns``: this command re-executes itself under ``unshare -n``).
- ``--bus socketcan:CHANNEL``: two processes on a (v)can interface.

Scores (``--json`` prints one object): tracking RMSE of the exoskeleton joint against the
reference while ACTIVE, RMS interaction torque per gait cycle, torque-limit violations
(commanded and applied by the emulated firmware), deadline misses and tick latency, real-time
factor, faults injected and detected, safe-stop latency, frames, the final state, plus
scenario-specific figures (reference shift after a sensor spike, recovery after a cadence
change) and each scenario expectation checked (``checks``).

``--population N --seed S`` runs N walkers drawn by :mod:`sim_bench.population` instead of a
scenario and prints every walker's scores and the worst (docs/bench.md, "A population of
wearers"); exit 5 if any walker misses a target.

Exit status (:mod:`exo_codmp.cli.exit_codes`, :func:`bench_exit`): 0 every check passed and no
fault the scenario does not expect latched; 3 the controller never enabled; 4 an unexpected
fault latched; 5 a check failed; 130/143 stopped cleanly by SIGINT/SIGTERM; 2 a bad argument.
The last line (stderr) names the outcome; ``--json`` keeps stdout one JSON object. While a
run goes on, a progress line goes to stderr (one rewritten line on a terminal, a line per
second otherwise).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.cli.exit_codes import finish
from exo_codmp.errors import InputError
from exo_codmp.output_contract import FORCE_HELP, claim_output
from sim_bench.bench_config import BENCH
from sim_bench.orchestrate import check_can_log_name, run_bench, run_two_process
from sim_bench.scoring import bench_exit

__all__ = ["print_population", "print_summary", "register", "run", "run_population_command"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "bench",
        help="run the controller against the virtual bench and score it",
        description="Run the deployable controller (CAN drivers, Co-DMP reference, tracking "
        "QP, safety) against the emulated exoskeleton of a bench scenario and print the "
        "scores, the same summary and PASS/FAIL lines for every bus; a check that cannot be "
        "computed for the run's length is reported as not judged. A progress line goes to "
        "stderr while it runs. Lockstep over python-can virtual by default.",
    )
    p.add_argument("scenario", nargs="?", default="nominal", metavar="SCENARIO",
                   help="bundled scenario name or a scenario TOML file (default: nominal)")
    p.add_argument("--bus", default=None, metavar="BUS",
                   help="virtual (one process, python-can virtual bus), lockstep (one "
                   "process, like virtual without python-can's per-frame deep copy), "
                   "udp_multicast (two processes in real time, private network namespace) "
                   "or socketcan:CHANNEL (two processes in real time) (default: virtual; "
                   "lockstep with --population)")
    p.add_argument("--realtime", action="store_true",
                   help="pace a one-process run on the wall clock (default: off, as fast as "
                   "possible in simulated time)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="run length in seconds (default: the scenario's duration)")
    p.add_argument("--seed", type=int, default=None, metavar="N",
                   help="random seed, an integer >= 0 (default: the scenario's seed; with "
                   "--population the population's seed, default 0)")
    p.add_argument("--population", type=int, default=None, metavar="N",
                   help="instead of SCENARIO, draw N walkers (cadence 0.7-1.1 Hz, knee "
                   "amplitude 0.75-1.15 rad, muscle stiffness 30-100 N m/rad, hip scale "
                   "0.8-1.2, stride-time CV 1-3 percent, half of them with a cadence step of "
                   "+-20 percent at half the run) from --seed, run each for --duration "
                   "(default 60 s) and print every walker's scores and the worst; exit 5 if "
                   "any walker misses a target (default: off, one scenario)")
    from exo_codmp.campaign import add_campaign_arguments

    add_campaign_arguments(p)  # --jobs N / --scheduler ADDRESS, for --population
    p.add_argument("--campaign", metavar="DIR", default=None,
                   help="with --population: a resumable campaign folder (docs/campaigns.md): "
                   "every finished walker is kept there as it ends, a rerun computes only "
                   "the missing ones, population.json is written at the end (default: none)")
    p.add_argument("--model", default=None, metavar="FILE",
                   help="model.json from exo-codmp fit (default: the bundled synthetic fit)")
    p.add_argument("--can-log", default=None, metavar="FILE",
                   help="log the controller's CAN traffic to FILE, format by suffix "
                   "(python-can Logger: .asc .blf .log .csv, .gz to compress) (default: "
                   "no log)")
    p.add_argument("--record", default=None, metavar="DIR",
                   help="write the session recording (dataset format + session.json) to "
                   "DIR; --bus virtual or lockstep only (default: no recording)")
    p.add_argument("--force", action="store_true", help=f"{FORCE_HELP} (default: off)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object on stdout instead of the summary (default: "
                   "off)")
    p.set_defaults(func=run)


def _scenario_from_args(args: argparse.Namespace) -> Any:
    from sim_bench import load_scenario

    sc = load_scenario(args.scenario)
    changes: dict[str, Any] = {}
    if args.duration is not None:
        if not (math.isfinite(args.duration) and args.duration > 0):
            raise InputError(f"must be > 0, got {args.duration}", key="--duration")
        changes["duration_s"] = float(args.duration)
    if args.seed is not None:
        if args.seed < 0:
            raise InputError("must be >= 0", key="--seed")
        changes["seed"] = int(args.seed)
    return sc.with_changes(**changes) if changes else sc


def print_summary(s: dict[str, Any], file: Any = None) -> None:
    """The human-readable bench summary."""
    file = sys.stdout if file is None else file
    lat = s["tick_latency_us"]
    per = s["interaction_torque_rms_per_cycle_nm"]
    print(f"bench {s['scenario']} over {s.get('bus', 'virtual')}", file=file)
    rows = [
        ("scenario", f"{s['scenario']} ({s['duration_s']:g} s, seed {s.get('seed')})"),
        ("tracking RMSE", _fmt(s["tracking_rmse_deg"], "deg")),
        ("interaction RMS, first/last cycle",
         f"{per[0]:.3f} / {per[-1]:.3f} N·m over {len(per)} cycles" if per else "n/a"),
        ("last-5 / first-5", _fmt(s.get("interaction_rms_last5_over_first5"), "")),
        ("max |torque| (limit)", f"{s['max_abs_torque_nm']:.3f} N·m ({s['torque_limit_nm']:g})"),
        ("torque-limit violations", str(s["torque_limit_violations"])),
        ("ticks / deadline misses", f"{s['ticks']} / {s['deadline_misses']}"),
        ("tick latency median/p99/max",
         f"{lat['median']:.0f} / {lat['p99']:.0f} / {lat['max']:.0f} µs"),
        ("realtime factor", _fmt(s["realtime_factor"], "x") + (
            " (compiled core)" if s.get("compiled_core") else
            " (pure-Python build; EXO_CODMP_COMPILE=1 builds the compiled core)")),
        ("faults injected", ", ".join(f["kind"] for f in s["faults_injected"]) or "none"),
        ("faults detected", ", ".join(f"{f['reason']}@{f['t_s']:.3f}s"
                                      for f in s["faults_detected"]) or "none"),
        ("safe-stop latency", _fmt(s["safe_stop_latency_ms"], "ms")),
        ("frames sent/received/lost",
         f"{s['frames_sent']} / {s['frames_received']} / {s['frames_lost']}"),
        ("final state", s["final_state"]),
    ]
    for k in ("reference_shift_deg", "interaction_recovery_cycles"):
        if k in s:
            rows.append((k.replace("_", " "), _fmt(s[k], "")))
    w = max(len(r[0]) for r in rows)
    for name, val in rows:
        print(f"  {name:<{w}}  {val}", file=file)
    for name, c in s.get("checks", {}).items():
        verdict = {True: "PASS", False: "FAIL", None: "----"}[c["pass"]]
        judged = "" if c["pass"] is not None else "; not judged in this run"
        print(f"  [{verdict}] {name}: {c['value']!r} (limit {c['limit']!r}{judged})", file=file)


def _fmt(v: Any, unit: str) -> str:
    if v is None:
        return "n/a"
    return f"{v:.3f} {unit}".rstrip()


def run(args: argparse.Namespace) -> int:
    from exo_codmp.hw.bus import in_private_netns
    from sim_bench.netns import netns_available, netns_command

    if args.population is not None:
        return run_population_command(args)
    if args.bus is None:
        args.bus = "virtual"
    for flag, given in (("--jobs", args.jobs != 1), ("--scheduler", args.scheduler is not None),
                        ("--campaign", args.campaign is not None)):
        if given:
            raise InputError(f"{flag} works with --population only", key=flag)
    sc = _scenario_from_args(args)
    model = Path(args.model) if args.model else None
    if model is not None:
        from exo_codmp.evaluation import load_model

        load_model(model)  # fail early, one line, exit 2
    bus = args.bus
    if args.record is not None and bus not in ("virtual", "lockstep"):
        # the two-process bench keeps no recording: say so rather than ignore the flag
        raise InputError(f"--record works with --bus virtual or lockstep only, not {bus}",
                         key="--record")
    # the output contract (docs/outputs.md): refused here, before the run, not after it
    rec = None if args.record is None else claim_output(args.record, command="bench",
                                                        force=args.force)
    log = None if args.can_log is None else claim_output(args.can_log, command="bench",
                                                         kind="file", force=args.force)
    if args.can_log is not None:
        check_can_log_name(args.can_log)  # a format python-can writes, before the run
    if rec is not None and log is not None and (
            Path(os.path.realpath(args.can_log)).is_relative_to(os.path.realpath(args.record))):
        raise InputError("the CAN log cannot go inside the --record folder (that folder is "
                         "replaced as a whole): give it another path", source=args.can_log,
                         key="--can-log")
    if bus in ("virtual", "lockstep"):
        result = run_bench(sc, model_path=model, realtime=args.realtime, can_log=log,
                           record_dir=rec, bus=bus, progress=sys.stderr)
    elif bus == "udp_multicast" or bus.startswith("socketcan:"):
        if bus == "udp_multicast" and not in_private_netns():
            ok, why = netns_available()
            if not ok:
                raise InputError(f"udp_multicast needs a private network namespace: {why}",
                                 key="--bus")
            argv = [sys.executable, "-m", "exo_codmp", *_rebuild_argv(args)]
            proc = subprocess.run(netns_command(argv), check=False)
            return proc.returncode
        interface, channel = (("udp_multicast", BENCH.udp_multicast_group)
                              if bus == "udp_multicast"
                              else ("socketcan", bus.split(":", 1)[1]))
        if interface == "socketcan" and not channel:
            raise InputError("socketcan needs a channel: socketcan:vcan0", key="--bus")
        result = run_two_process(args.scenario, sc, interface, channel, model_path=model,
                                 can_log=log, progress=sys.stderr)
    else:
        raise InputError(f"unknown bus {bus!r} (virtual, lockstep, udp_multicast, "
                         "socketcan:CHANNEL)",
                         key="--bus")
    s = result.summary
    if args.json:
        print(json.dumps(_jsonable(s)))
    else:
        print_summary(s)
    code, detail = bench_exit(sc, s)
    return finish("bench", code, f"{sc.name}: {detail}")


def run_population_command(args: argparse.Namespace) -> int:
    """``bench --population N``: draw, run and score N walkers (:mod:`sim_bench.population`),
    print the table (or ``--json``), exit 5 if any walker misses a target."""
    from exo_codmp.cli.exit_codes import ExitCode, signal_from_reason
    from sim_bench.population import TARGETS, run_population, worst_walker

    n = args.population
    if n < 1:
        raise InputError(f"must be an integer >= 1, got {n}", key="--population")
    for flag, given in (("SCENARIO", args.scenario != "nominal"), ("--realtime", args.realtime),
                        ("--record", args.record is not None),
                        ("--can-log", args.can_log is not None),
                        ("--model", args.model is not None)):
        if given:
            raise InputError(f"{flag} does not go with --population (every walker runs the "
                             "nominal scenario's devices with the bundled model)",
                             key="--population")
    bus = args.bus or "lockstep"
    if bus not in ("virtual", "lockstep"):
        raise InputError(f"--population runs over virtual or lockstep, not {bus}", key="--bus")
    seed = 0 if args.seed is None else args.seed
    if seed < 0:
        raise InputError("must be >= 0", key="--seed")
    if args.jobs < 1:
        raise InputError(f"must be an integer >= 1, got {args.jobs}", key="--jobs")
    duration = 60.0 if args.duration is None else args.duration
    if not (math.isfinite(duration) and duration > 0):
        raise InputError(f"must be > 0, got {duration}", key="--duration")
    settings = {"duration_s": float(duration), "bus": bus}
    from exo_codmp.campaign import CampaignFolder, campaign_exit, check_scheduler
    from exo_codmp.runtime.clock import MonotonicClock
    from sim_bench.population import WalkerStopped

    if args.scheduler is not None:
        check_scheduler(args.scheduler)  # before any work
    folder = None
    if args.campaign is not None:
        folder = CampaignFolder.open(args.campaign, command="bench population", force=args.force)
    try:
        run = run_population(n, seed, settings, jobs=args.jobs, scheduler=args.scheduler,
                             folder=folder, progress=sys.stderr, clock=MonotonicClock())
    except WalkerStopped as stop:
        if folder is not None:
            folder.release()
        keep = (f"; the finished walkers are kept in {args.campaign}, a rerun computes only "
                "the rest" if folder is not None else "")
        return finish("bench", signal_from_reason(stop.reason) or ExitCode.INTERRUPTED_SIGINT,
                      f"population seed {seed}: stopped by a signal ({stop.reason}){keep}")
    results = run.walkers
    worst = worst_walker(results)
    failed = [r["index"] for r in results if not r["pass"]]
    doc = {"population": n, "seed": seed, "duration_s": duration, "bus": bus,
           "targets": TARGETS, "walkers": results, "worst": worst,
           "passed": len(results) - len(failed), "failed": failed,
           "tasks_failed": [f.to_json() for f in run.campaign.failures],
           "reused": run.campaign.reused}
    if folder is not None:
        if run.campaign.ok:
            folder.write_output("population.json", (json.dumps(_jsonable(doc), indent=1)
                                                    + "\n").encode("utf-8"))
            folder.finish()
        else:
            folder.release()
    if args.json:
        print(json.dumps(_jsonable(doc)))
    else:
        print_population(results, worst, seed=seed, duration_s=duration)
    if not run.campaign.ok:
        return campaign_exit("bench", run.campaign)
    if failed:
        return finish("bench", ExitCode.CHECK_FAILED,
                      f"population seed {seed}: {len(failed)} of {n} walkers missed a target "
                      f"(walkers {', '.join(map(str, failed))})")
    return finish("bench", ExitCode.OK, f"population seed {seed}: all {n} walkers met the "
                  "targets")


def print_population(results: list[dict[str, Any]], worst: Any, *, seed: int,
                     duration_s: float, file: Any = None) -> None:
    """The population table: one row per walker, then the worst walker."""
    file = sys.stdout if file is None else file
    print(f"bench population: {len(results)} walkers, seed {seed}, {duration_s:g} s each",
          file=file)
    head = (f"{'#':>3} {'Hz':>5} {'A rad':>5} {'K':>5} {'hip':>4} {'CV %':>4} {'step':>4} "
            f"{'track deg':>9} {'int ratio':>9} {'viol':>4} {'limit %':>7}  verdict")
    print(head, file=file)

    def num(v: Any, fmt: str) -> str:
        return "n/a" if v is None else format(v, fmt)

    for r in results:
        w = r["walker"]
        ratio = num(r["interaction_ratio"], ".3f")
        if r["cadence_step"]:
            ratio = f"({ratio})"  # not judged: a cadence step
        verdict = "PASS" if r["pass"] else "FAIL " + ",".join(r["failed"])
        print(f"{r['index']:>3} {w['cadence_hz']:>5.3f} {w['knee_amplitude_rad']:>5.3f} "
              f"{w['muscle_stiffness_nm_rad']:>5.1f} {w['hip_scale']:>4.2f} "
              f"{100 * w['stride_cv']:>4.1f} {100 * r['cadence_step']:>+4.0f} "
              f"{num(r['tracking_rmse_deg'], '.3f'):>9} {ratio:>9} "
              f"{r['torque_limit_violations']:>4} {num(r['at_limit_pct'], '.2f'):>7}  {verdict}",
              file=file)
    if worst is not None:
        print(f"worst: walker {worst['index']} (badness {worst['badness']:.3f}: the largest "
              "score over its target): tracking "
              f"{num(worst['tracking_rmse_deg'], '.3f')} deg, interaction ratio "
              f"{num(worst['interaction_ratio'], '.3f')}, violations "
              f"{worst['torque_limit_violations']}, at the limit "
              f"{num(worst['at_limit_pct'], '.2f')} %", file=file)


def _rebuild_argv(args: argparse.Namespace) -> list[str]:
    out = ["bench", args.scenario, "--bus", args.bus]
    if args.realtime:
        out.append("--realtime")
    if args.force:
        out.append("--force")
    for flag, v in (("--duration", args.duration), ("--seed", args.seed),
                    ("--model", args.model), ("--can-log", args.can_log),
                    ("--record", args.record)):
        if v is not None:
            out += [flag, str(v)]
    if args.json:
        out.append("--json")
    return out


def _jsonable(obj: Any) -> Any:
    """``obj`` with numpy scalars as Python numbers and non-finite floats as None (JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return obj

