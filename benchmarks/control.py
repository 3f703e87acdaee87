"""Benchmark: one controller step (model update + QP + safety) over a closed-loop gait.

Run: ``python3 benchmarks/control.py [--ticks 100000]``

Each variant runs a 1 kHz closed loop: a gait-like hip trajectory (measured input) and knee
reference (period 1.1 s), an interaction torque, and a knee plant integrated with the same
Pinocchio model, so the QP's warm starts are those of real use. Only
``SafeController.step`` is timed (the plant is not). Variants:

- ``controller_step``: 1 actuated joint (knee), OSQP (the issue's target: median <= 60 µs,
  p99 <= 150 µs on the project machine);
- ``closed_form_step``: the same with the exact closed-form 1-DoF solution;
- ``qp_step_2dof_osqp``: hip and knee actuated, OSQP (for reference);
- ``controller_step_exo_osqp``: the runtime's configuration: the exo-only model
  (``exo_codmp.runtime.exo_model.exo_only_urdf``, the bench's link: M = 0.044 kg·m²) with the
  runtime's gains Kp 3000 / Kd 110, OSQP, the link coupled through the bench's cuff
  (150 N·m/rad, 1.5 N·m·s/rad) to a wearer's knee that walks 20 ms late and 5 % larger than
  the reference; a closed-form twin solves every tick's same problem (not timed) for
  ``max_err_vs_closed_form_nm``;
- ``closed_form_step_exo``: the same with the closed form (what the runtime uses today).

Every row also reports ``solve_rate`` (ticks solved / ticks) and ``status_counts``. OSQP's
``time_limit_s`` (default 4e-4 s) is wall time: on a shared machine a solve preempted for longer
ends as ``time_limit_reached`` (or ``solved_inaccurate``), a counted fallback caused by the load,
not the formulation; ``--time-limit-s 1`` separates the two (``max_iter`` still bounds the work).

Prints a table, then one JSON object per line (``name``, ``median_us``, ``p99_us``, ...).
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import math
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.config import ControllerConfig, OsqpConfig, SafetyConfig
from exo_codmp.control import SafeController, TrackingController
from exo_codmp.model import LegModel, winter_segments
from exo_codmp.runtime.exo_model import exo_only_urdf

DT = 1e-3
#: OSQP settings of every variant (``--time-limit-s`` replaces the time limit)
OSQP = OsqpConfig()
W = 2.0 * math.pi / 1.1


def gait(t: float) -> tuple[float, float, float, float, float, float]:
    s1, c1 = math.sin(W * t), math.cos(W * t)
    s2, c2 = math.sin(2 * W * t), math.cos(2 * W * t)
    return (0.1 + 0.35 * s1, 0.35 * W * c1, -0.35 * W * W * s1,
            0.6 - 0.5 * c1 + 0.15 * s2, 0.5 * W * s1 + 0.3 * W * c2,
            0.5 * W * W * c1 - 0.6 * W * W * s2)


def exo_model() -> LegModel:
    """The bench's exo-only model (sim_bench.bench_config.bench_runtime_config, PlantParams)."""
    with tempfile.TemporaryDirectory(prefix="exo_codmp_bench_") as tmp:
        path = Path(tmp) / "exo_only.urdf"
        path.write_text(exo_only_urdf(thigh_length_m=winter_segments(1.75, 75.0).thigh.length_m,
                                      link_mass_kg=1.2, link_com_m=0.15,
                                      link_inertia_kgm2=0.012, armature_kgm2=6.0e-5 * 81.0))
        return LegModel.from_urdf(path)


def run_exo(name: str, ticks: int, *, solver: str, seed: int = 0) -> dict[str, Any]:
    """The runtime's configuration (module docstring); times ``SafeController.step``."""
    model = exo_model()
    ccfg = ControllerConfig(dt_s=DT, kp=(3000.0,), kd=(110.0,), solver=solver, osqp=OSQP)
    scfg = SafetyConfig(dt_s=DT, interaction_max_nm=(60.0,), imu_timeout_s=0.02)
    ctrl = SafeController(model, ccfg, scfg)
    twin = TrackingController(model, ccfg, solver="closed_form")
    mon = ctrl.monitor
    inp = ctrl.inputs()
    plant = model.create_data()
    rng = np.random.default_rng(seed)
    noise = rng.normal(0.0, 1.0, (ticks, 5)) * np.array([1e-4, 1e-4, 5e-3, 5e-3, 0.05])
    q = np.array([0.1, 0.1])
    qd = np.zeros(2)
    times = np.empty(ticks)
    err_max = 0.0
    perf = time.perf_counter
    gc.collect()
    gc.freeze()
    for k in range(ticks):
        t = k * DT
        hip, hipd, hipdd, kr, kdr, kddr = gait(t)
        _, _, _, kh, khd, _ = gait(t - 0.02)
        ti = -(150.0 * (q[1] - 1.05 * kh) + 1.5 * (qd[1] - 1.05 * khd))
        q[0], qd[0] = hip, hipd
        nz = noise[k]
        inp.q[0], inp.q[1] = float(q[0] + nz[0]), float(q[1] + nz[1])
        inp.qd[0], inp.qd[1] = float(qd[0] + nz[2]), float(qd[1] + nz[3])
        inp.q_ref[0], inp.qd_ref[0], inp.qdd_ref[0] = kr, kdr, kddr
        inp.interaction_nm[0] = float(ti + nz[4])
        inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = t
        prev, lim = mon.command_nm, mon.limits_nm(t)
        t0 = perf()
        cmd = ctrl.step(t, inp)
        times[k] = perf() - t0
        if k == 0:
            ctrl.enable(t)
        tau = cmd[0]
        # not timed: the closed-form twin on the same problem, then the plant
        if solver == "osqp" and ctrl.controller.last_status == "solved":
            ref = twin.step(inp.q, inp.qd, inp.qdd_measured, inp.q_ref, inp.qd_ref, inp.qdd_ref,
                            inp.interaction_nm, tau_prev=prev, tau_limit_nm=lim)[0]
            err_max = max(err_max, abs(tau - float(ref)))
        m = model.mass_matrix(plant, q)
        h = model.nonlinear_effects(plant, q, qd)
        qdd = (tau + ti - h[1] - m[1, 0] * hipdd) / m[1, 1]
        qd[1] += qdd * DT
        q[1] += qd[1] * DT
    gc.unfreeze()
    row = _row(name, times, ticks, solver, ctrl)
    row["model"] = "exo_only"
    if solver == "osqp":
        row["max_err_vs_closed_form_nm"] = float(f"{err_max:.3g}")
    return row


def _row(name: str, times: np.ndarray, ticks: int, solver: str,
         ctrl: SafeController) -> dict[str, Any]:
    us = times * 1e6
    stats = ctrl.controller.stats
    return {
        "name": name,
        "median_us": round(float(np.median(us)), 2),
        "p99_us": round(float(np.percentile(us, 99)), 2),
        "max_us": round(float(us.max()), 1),
        "ticks": ticks,
        "solver": solver,
        "n_actuated": ctrl.model.n_act,
        "fallbacks": stats.fallbacks,
        "solve_rate": round(stats.solved / max(stats.ticks, 1), 6),
        "status_counts": dict(stats.status_counts),
        "osqp_time_limit_s": OSQP.time_limit_s if solver == "osqp" else None,
        "faults": sorted(r.name for r in ctrl.monitor.faults),
        "final_state": ctrl.monitor.state.name,
    }


def run(name: str, ticks: int, *, solver: str, actuated: tuple[str, ...]) -> dict[str, Any]:
    model = LegModel.from_anthropometrics(1.58, 55.0, actuated=actuated)
    n = model.n_act
    if n == 1:
        ccfg, scfg = ControllerConfig(solver=solver, osqp=OSQP), SafetyConfig()
    else:
        ccfg = ControllerConfig(solver=solver, osqp=OSQP, q_min_rad=(-0.6, -0.05),
                                q_max_rad=(1.2, 2.0),
                                tau_max_nm=(30.0, 18.0), tau_rate_max_nm_s=(600.0, 500.0))
        scfg = SafetyConfig(q_min_rad=(-0.8, -0.15), q_max_rad=(1.5, 2.2),
                            tau_max_nm=(30.0, 18.0), tau_rate_max_nm_s=(600.0, 500.0))
    ctrl = SafeController(model, ccfg, scfg)
    inp = ctrl.inputs()
    plant = model.create_data()
    q = np.array([0.1, 0.1])
    qd = np.zeros(2)
    tau_full = np.zeros(2)
    times = np.empty(ticks)
    perf = time.perf_counter
    gc.collect()
    gc.freeze()
    for k in range(ticks):
        t = k * DT
        hip, hipd, hipdd, kr, kdr, kddr = gait(t)
        ti = 2.0 * math.sin(3.0 * t)
        if n == 1:
            q[0], qd[0] = hip, hipd
            inp.qdd_measured[0] = hipdd
            inp.q_ref[0], inp.qd_ref[0], inp.qdd_ref[0] = kr, kdr, kddr
            inp.interaction_nm[0] = ti
        else:
            inp.q_ref[:] = (hip, kr)
            inp.qd_ref[:] = (hipd, kdr)
            inp.qdd_ref[:] = (hipdd, kddr)
            inp.interaction_nm[:] = (0.0, ti)
        inp.q[:] = q.tolist()
        inp.qd[:] = qd.tolist()
        inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = t
        t0 = perf()
        cmd = ctrl.step(t, inp)
        times[k] = perf() - t0
        if k == 0:
            ctrl.enable(t)
        # plant (not timed)
        if n == 1:
            m = model.mass_matrix(plant, q)
            h = model.nonlinear_effects(plant, q, qd)
            qdd = (cmd[0] + ti - h[1] - m[1, 0] * hipdd) / m[1, 1]
            qd[1] += qdd * DT
            q[1] += qd[1] * DT
        else:
            tau_full[0], tau_full[1] = cmd[0], cmd[1] + ti
            qdd2 = model.forward_dynamics(plant, q, qd, tau_full)
            qd += qdd2 * DT
            q += qd * DT
    gc.unfreeze()
    row = _row(name, times, ticks, solver, ctrl)
    row["model"] = "anthropometric"
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=100_000)
    ap.add_argument("--time-limit-s", type=float, default=None,
                    help="OSQP time_limit_s for every variant (default: OsqpConfig's, 4e-4)")
    args = ap.parse_args()
    global OSQP
    if args.time_limit_s is not None:
        OSQP = dataclasses.replace(OSQP, time_limit_s=args.time_limit_s)
    rows = [
        run("controller_step", args.ticks, solver="osqp", actuated=("knee",)),
        run("closed_form_step", args.ticks, solver="closed_form", actuated=("knee",)),
        run("qp_step_2dof_osqp", args.ticks, solver="osqp", actuated=("hip", "knee")),
        run_exo("controller_step_exo_osqp", args.ticks, solver="osqp"),
        run_exo("closed_form_step_exo", args.ticks, solver="closed_form"),
    ]
    print(f"{'name':<26} {'median µs':>10} {'p99 µs':>9} {'max µs':>9} {'fallbacks':>10} "
          f"{'solved %':>9}  state")
    for r in rows:
        rate = float(r["solve_rate"])
        print(f"{r['name']:<26} {r['median_us']:>10.2f} {r['p99_us']:>9.2f} {r['max_us']:>9.1f} "
              f"{r['fallbacks']:>10} {100 * rate:>9.3f}  {r['final_state']} {r['faults'] or ''}")
    print("targets (controller_step*): median <= 60 µs, p99 <= 150 µs")
    for r in rows:
        print(json.dumps(r))


if __name__ == "__main__":
    main()
