"""Benchmark of the virtual bench: the cost of one ``Bench.step()`` (python3 benchmarks/bench.py).

Cases: the nominal scenario with a host sending one MIT command per 1 ms tick, at 1 kHz and
10 kHz internal steps, and with 10 % frame loss, over python-can ``virtual`` (names without
suffix); the 1 kHz nominal case again over the in-process ``sim_lockstep`` transport
(``sim_bench.transports.LockstepBus``, suffix ``_lockstep``); and ``*_replay``: the frames the
real controller sent in a nominal run (``run_bench``, recorded once by a sniffer on the
channel) replayed into a fresh bench at their ticks, so only the bench is timed while its
firmware decodes real, varying commands.

Each case runs ``--repeats`` times (a fresh bench each time); the figures are those of the
repeat with the lowest median (on a shared machine the other processes only ever add time).
``median_us``/``p99_us`` time ``step()`` alone; ``cpu_us_per_tick`` is this thread's CPU time
per tick (``time.thread_time``, not inflated by other processes' time slices) including the
host's send and drain; ``realtime_factor`` is simulated over wall time including the host.
Prints a table, then one JSON object per line.
"""

from __future__ import annotations

import argparse
import gc
import json
import time
from collections.abc import Callable

import can
import numpy as np

from exo_codmp.hw import codec
from exo_codmp.hw.profiles import ActuatorProfile
from sim_bench import Bench, Scenario, load_scenario
from sim_bench.faults import FaultSpec
from sim_bench.transports import LOCKSTEP_INTERFACE, LockstepBus

Commands = list[list[can.Message]]  # per tick, the frames the host sends before step()


def record_controller_commands(ticks: int) -> Commands:
    """The frames the controller sends per tick in a nominal lockstep run of ``ticks`` ms."""
    from sim_bench.orchestrate import run_bench

    sc = load_scenario("nominal").with_changes(duration_s=ticks * 1e-3)
    channel = "benchmark-record"
    per_tick: Commands = [[] for _ in range(ticks + 1)]
    with LockstepBus(channel=channel, preserve_timestamps=True) as sniffer:
        run_bench(sc, channel=channel, twin=False, bus="lockstep")
        last_bench_s = 0.0
        while (m := sniffer.recv(timeout=0.0)) is not None:
            if m.timestamp < 1e6:  # the bench stamps simulated time, the host the wall clock
                last_bench_s = m.timestamp
                continue
            # sent after the bench's frames of step k - 1 (stamped up to k ms): read in step k
            k = round(last_bench_s / sc.dt_s)
            if k < len(per_tick):
                per_tick[k].append(can.Message(
                    arbitration_id=m.arbitration_id, is_extended_id=m.is_extended_id,
                    is_remote_frame=m.is_remote_frame, is_error_frame=m.is_error_frame,
                    dlc=m.dlc, data=bytes(m.data)))
    return per_tick[:ticks]


def _constant_host(prof: ActuatorProfile, ticks: int) -> Commands:
    """Enter motor mode, then one zero-torque command per tick."""
    cmd = codec.make_command(prof, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0,
                             tau_ff_nm=0.0).to_message()
    return [[codec.make_enter_motor_mode(prof).to_message()]] + [[cmd] for _ in range(ticks)]


def _once(name: str, sc: Scenario, commands: Callable[[ActuatorProfile], Commands],
          bus: str) -> dict[str, float]:
    channel = f"benchmark-{name}"
    if bus == "lockstep":
        bench = Bench(sc, channel=channel, interface=LOCKSTEP_INTERFACE)
        host: can.BusABC = LockstepBus(channel=channel)
    else:
        bench = Bench(sc, channel=channel)
        host = can.Bus(interface="virtual", channel=channel)
    with bench, host:
        ticks_msgs = commands(bench.actuator_profile)
        times = np.empty(len(ticks_msgs))
        gc.collect()
        gc.freeze()
        t_all = time.perf_counter()
        cpu_all = time.thread_time()
        for k, msgs in enumerate(ticks_msgs):
            while host.recv(timeout=0.0) is not None:
                pass
            for m in msgs:
                host.send(m)
            t0 = time.perf_counter()
            bench.step()
            times[k] = time.perf_counter() - t0
        wall = time.perf_counter() - t_all
        cpu = time.thread_time() - cpu_all
        gc.unfreeze()
    us = times * 1e6
    n = len(ticks_msgs)
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "max_us": float(us.max()), "realtime_factor": n * 1e-3 / wall,
            "cpu_us_per_tick": cpu / n * 1e6, "ticks": n}


def run_case(name: str, sc: Scenario, commands: Callable[[ActuatorProfile], Commands],
             bus: str = "virtual", repeats: int = 3) -> dict[str, object]:
    runs = [_once(name, sc, commands, bus) for _ in range(repeats)]
    best = min(runs, key=lambda r: r["median_us"])
    return {"name": name, "bus": bus, **best, "repeats": repeats,
            "median_us_all": [round(r["median_us"], 1) for r in runs],
            "cpu_us_per_tick_min": min(r["cpu_us_per_tick"] for r in runs)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    ticks, reps = args.ticks, args.repeats
    recorded = record_controller_commands(ticks)

    def constant(n: int) -> Callable[[ActuatorProfile], Commands]:
        return lambda prof: _constant_host(prof, n)

    def replay(prof: ActuatorProfile) -> Commands:
        return recorded

    nominal = load_scenario("nominal").with_changes(duration_s=600.0)
    fast = nominal.with_changes(physics_dt_s=1e-4)
    # the scenario's loss window starts at 5 s: here it covers the whole run
    lossy = nominal.with_changes(faults=(FaultSpec("frame_loss", 0.0, 600.0,
                                                   {"percent": 10.0}),))
    rows = [run_case("bench_step_1khz", nominal, constant(ticks), repeats=reps),
            run_case("bench_step_10khz", fast, constant(max(500, ticks // 5)), repeats=reps),
            run_case("bench_step_frame_loss_10", lossy, constant(ticks), repeats=reps),
            run_case("bench_step_1khz_replay", nominal, replay, repeats=reps),
            run_case("bench_step_1khz_lockstep", nominal, constant(ticks), bus="lockstep",
                     repeats=reps),
            run_case("bench_step_1khz_lockstep_replay", nominal, replay, bus="lockstep",
                     repeats=reps)]
    print(f"{'case':34s} {'median us':>10s} {'p99 us':>10s} {'max us':>10s} {'RT factor':>10s}"
          f" {'CPU us/tick':>12s}   (best of {reps}; RT factor and CPU include the host)")
    for r in rows:
        print(f"{r['name']:34s} {r['median_us']:10.1f} {r['p99_us']:10.1f} {r['max_us']:10.1f} "
              f"{r['realtime_factor']:10.1f} {r['cpu_us_per_tick_min']:12.1f}")
    for r in rows:
        print(json.dumps(r))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
