"""Helpers shared by the control-area tests: a gait-like reference, a plant step, and the
runtime's exo-only model in a closed gait loop."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from exo_codmp.control import SafeController, TrackingController
from exo_codmp.model import LegModel

OMEGA = 2.0 * math.pi / 1.1  # gait period 1.1 s


def gait(t_s: float) -> tuple[float, float, float, float, float, float]:
    """Hip angle/velocity/acceleration and knee reference at ``t_s`` (rad, rad/s, rad/s²)."""
    w = OMEGA
    hip = 0.1 + 0.35 * math.sin(w * t_s)
    hipd = 0.35 * w * math.cos(w * t_s)
    hipdd = -0.35 * w * w * math.sin(w * t_s)
    k = 0.6 - 0.5 * math.cos(w * t_s) + 0.15 * math.sin(2 * w * t_s)
    kd = 0.5 * w * math.sin(w * t_s) + 0.3 * w * math.cos(2 * w * t_s)
    kdd = 0.5 * w * w * math.cos(w * t_s) - 0.6 * w * w * math.sin(2 * w * t_s)
    return hip, hipd, hipdd, k, kd, kdd


def knee_plant_step(model: LegModel, data: object, q: np.ndarray, qd: np.ndarray,
                    hip_qdd: float, tau: float, tau_int: float, dt: float) -> float:
    """Advance the knee of a hip-measured leg by one semi-implicit Euler step; returns qdd."""
    m = model.mass_matrix(data, q)
    h = model.nonlinear_effects(data, q, qd)
    qdd = (tau + tau_int - h[1] - m[1, 0] * hip_qdd) / m[1, 1]
    qd[1] += qdd * dt
    q[1] += qd[1] * dt
    return float(qdd)


# ------------------------------------------------------------------ the runtime's exo-only model
#: The bench's exoskeleton (sim_bench.plant.PlantParams defaults): a 1.2 kg shank link, COM
#: 0.15 m below the knee, 0.012 kg·m² about its COM, rotor 6e-5 kg·m² through a 9:1 gearbox;
#: thigh length from Winter's table for a 1.75 m adult. M_knee = 0.0439 kg·m².
EXO_LINK = {"link_mass_kg": 1.2, "link_com_m": 0.15, "link_inertia_kgm2": 0.012,
            "armature_kgm2": 6.0e-5 * 81.0}
#: The runtime's tracking gains on that model (sim_bench.bench_config.BENCH_GAINS), 1/s², 1/s.
EXO_KP, EXO_KD = (3000.0,), (110.0,)


def exo_only_model(directory: Path) -> LegModel:
    """The runtime's exo-only leg model (``exo_codmp.runtime.exo_model.exo_only_urdf``)."""
    from exo_codmp.model import winter_segments
    from exo_codmp.runtime.exo_model import exo_only_urdf

    path = directory / "exo_only.urdf"
    path.write_text(exo_only_urdf(thigh_length_m=winter_segments(1.75, 75.0).thigh.length_m,
                                  **EXO_LINK))
    return LegModel.from_urdf(path)


def exo_gait_run(safe: SafeController, twin: TrackingController, model: LegModel, ticks: int,
                 seed: int, *, human_lag_s: float = 0.02,
                 human_gain: float = 1.05) -> dict[str, object]:
    """A 1 kHz closed loop of the exo link coupled to a walking knee through the cuff.

    ``safe`` (a SafeController, solving with OSQP) drives the link; the wearer's knee follows
    the gait reference ``human_lag_s`` late and ``human_gain`` larger (what the ILC corrects),
    coupled through a cuff of 150 N·m/rad and 1.5 N·m·s/rad (the bench's), with seeded sensor
    noise. ``twin`` (a closed-form TrackingController) solves every tick's same problem (same
    inputs, previous command and safety limit). Returns the OSQP statuses, the largest
    |OSQP - closed form| torque on solved ticks (N·m), the iteration counts, the faults.
    """
    rng = np.random.default_rng(seed)
    inp = safe.inputs()
    mon = safe.monitor
    ctrl = safe.controller
    data = model.create_data()
    q, qd = np.array([0.1, 0.1]), np.zeros(2)
    dt = 1e-3
    err_max = 0.0
    iters = []
    for k in range(ticks):
        t = k * dt
        hip, hipd, hipdd, kr, kdr, kddr = gait(t)
        _, _, _, kh, khd, _ = gait(t - human_lag_s)
        tau_int = -(150.0 * (q[1] - human_gain * kh) + 1.5 * (qd[1] - human_gain * khd))
        q[0], qd[0] = hip, hipd
        inp.q[:] = (q + rng.normal(0.0, 1e-4, 2)).tolist()
        inp.qd[:] = (qd + rng.normal(0.0, 5e-3, 2)).tolist()
        inp.q_ref[0], inp.qd_ref[0], inp.qdd_ref[0] = kr, kdr, kddr
        inp.interaction_nm[0] = tau_int + rng.normal(0.0, 0.05)
        inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = t
        prev, lim = mon.command_nm, mon.limits_nm(t)
        tau = safe.step(t, inp)[0]
        if k == 0:
            safe.enable(t)
        ref = twin.step(inp.q, inp.qd, inp.qdd_measured, inp.q_ref, inp.qd_ref, inp.qdd_ref,
                        inp.interaction_nm, tau_prev=prev, tau_limit_nm=lim)[0]
        if ctrl.last_status == "solved":
            err_max = max(err_max, abs(tau - float(ref)))
            iters.append(ctrl.stats.last_iterations)
        knee_plant_step(model, data, q, qd, hipdd, tau, tau_int, dt)
    return {"statuses": dict(ctrl.stats.status_counts), "solved": ctrl.stats.solved,
            "ticks": ctrl.stats.ticks, "err_max_nm": err_max, "iterations": iters,
            "faults": sorted(r.name for r in mon.faults), "state": mon.state.name}
