"""Fuzz: the safety path that turns a tick's inputs into the actuator command (issue 13).

Run: ``python3 benchmarks/safety_fuzz.py [--inputs 1000000] [--seed 13]``

Drives the real public step function, ``SafeController.step`` (model update, tracking
QP or closed form, fallback, safety monitor, its final clip), through seeded-random episodes
of three controllers in turn:

- ``exo_closed_form``: the runtime's configuration (the bench's exo-only model, gains Kp 3000 /
  Kd 110, the closed form); half of the inputs;
- ``knee_osqp``: the anthropometric leg (participant 11 of Table I), knee actuated, OSQP;
- ``hip_knee_osqp``: hip and knee actuated, OSQP, per-joint limits (30/18 N·m).

Each tick is a plausible gait state (a random phase walk, with measured hip, reference and
interaction torque) that, with probability ``--p-bad`` (default 0.015), carries one bad input:
NaN, ±inf, ±1.7e308, 1e30, a value out of the joint's range (position, velocity, interaction
torque), a stale, future or missing timestamp, an over-temperature, an actuator/bus error, a
deadline miss, an operator stop, the clock going back, a string instead of a number, a wrong
list length, or a frozen interaction reading (stuck sensor). The episodes enable, stop and
reset at random (a reset tried every 60 ticks on average in FAULT, an enable every 20
while DISABLED), so ACTIVE, ENABLING, SAFE_STOP and both fault reactions are all exercised.

Oracle per tick, from the configurations' numbers only (not the package's classes):

- torque: the command is finite and ``|tau_i| <= tau_max_i`` of the safety configuration;
- torque rate: ``|tau_i - tau_prev_i| <= rate_i dt`` (+1e-12), except a drop to exactly 0,
  the documented ZERO_TORQUE reaction (counted apart; checked to happen only while the
  monitor reports that reaction);
- position: a tick whose actuated joint is outside ``[q_min, q_max]`` (or not finite) never
  leaves the monitor in ENABLING/ACTIVE/SAFE_STOP, and its command is within the damping
  bound ``damping_tau_max`` or on its way down to it at the rate limit.

Prints a table, then one JSON line (``name``, ``inputs``, ``violations`` by kind, counts of
bad inputs, ticks per state and case, the faults latched when a reset was tried,
``cpu_us_per_tick``: process CPU time, since the wall time on a shared machine is not ours).
"""

from __future__ import annotations

import argparse
import json
import math
import random
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from exo_codmp.config import ControllerConfig, SafetyConfig
from exo_codmp.control import SafeController
from exo_codmp.model import LegModel, winter_segments
from exo_codmp.runtime.exo_model import exo_only_urdf
from exo_codmp.safety import Reaction, SafetyState

DT = 1e-3
W = 2.0 * math.pi / 1.1
_MOVING = (SafetyState.ENABLING, SafetyState.ACTIVE, SafetyState.SAFE_STOP)


def exo_model() -> LegModel:
    """The bench's exo-only model (as ``benchmarks/control.py``)."""
    with tempfile.TemporaryDirectory(prefix="exo_codmp_fuzz_") as tmp:
        path = Path(tmp) / "exo_only.urdf"
        path.write_text(exo_only_urdf(thigh_length_m=winter_segments(1.75, 75.0).thigh.length_m,
                                      link_mass_kg=1.2, link_com_m=0.15,
                                      link_inertia_kgm2=0.012, armature_kgm2=6.0e-5 * 81.0))
        return LegModel.from_urdf(path)


@dataclass
class Case:
    """One controller under fuzz and its limits (from the safety configuration)."""

    name: str
    ctrl: SafeController
    safety: SafetyConfig
    hip_actuated: bool
    t: float = 0.0
    phase: float = 0.0
    prev: list[float] = field(default_factory=list)
    frozen: float | None = None
    frozen_left: int = 0

    def __post_init__(self) -> None:
        n = self.ctrl.model.n_act
        s = self.safety
        self.n = n
        self.tau_max = s.per_joint("tau_max_nm", n)
        self.step = tuple(r * s.dt_s for r in s.per_joint("tau_rate_max_nm_s", n))
        self.q_min = s.per_joint("q_min_rad", n)
        self.q_max = s.per_joint("q_max_rad", n)
        self.d_max = s.per_joint("damping_tau_max_nm", n)
        self.prev = [0.0] * n
        self.inp = self.ctrl.inputs()
        self.nv = self.ctrl.model.nv
        self.act = [int(i) for i in self.ctrl.model.actuated_idx]


def make_cases() -> list[Case]:
    exo = exo_model()
    leg = LegModel.from_anthropometrics(1.58, 55.0)
    hk = LegModel.from_anthropometrics(1.58, 55.0, actuated=("hip", "knee"))
    exo_s = SafetyConfig(interaction_max_nm=(60.0,), imu_timeout_s=0.02, enable_ramp_s=0.05)
    exo_c = ControllerConfig(kp=(3000.0,), kd=(110.0,), solver="closed_form")
    knee_s = SafetyConfig(enable_ramp_s=0.05)
    hk_s = SafetyConfig(q_min_rad=(-0.8, -0.15), q_max_rad=(1.5, 2.2), tau_max_nm=(30.0, 18.0),
                        tau_rate_max_nm_s=(600.0, 500.0), imu_timeout_s=None,
                        enable_ramp_s=0.06, fade_out_s=0.06)
    hk_c = ControllerConfig(q_min_rad=(-0.6, -0.05), q_max_rad=(1.2, 2.0),
                            tau_max_nm=(30.0, 18.0), tau_rate_max_nm_s=(600.0, 500.0))
    return [Case("exo_closed_form", SafeController(exo, exo_c, exo_s), exo_s, False),
            Case("knee_osqp", SafeController(leg, ControllerConfig(), knee_s), knee_s, False),
            Case("hip_knee_osqp", SafeController(hk, hk_c, hk_s), hk_s, True)]


BAD_VALUES = (math.nan, math.inf, -math.inf, 1.7e308, -1.7e308, 1e30, -1e12)
BAD_KINDS = ("value", "joint_range", "velocity_range", "interaction_range", "stale",
             "future", "missing_time", "temperature", "actuator_error", "bus_error",
             "deadline", "operator_stop", "clock_back", "not_a_number", "wrong_length",
             "stuck")


def fuzz(inputs: int, seed: int = 13, p_bad: float = 0.015) -> dict[str, Any]:
    """Run ``inputs`` ticks over the three cases; returns the counts (module docstring)."""
    rng = random.Random(seed)
    cases = make_cases()
    viol: Counter[str] = Counter()
    bad: Counter[str] = Counter()
    states: Counter[str] = Counter()
    per_case: Counter[str] = Counter()
    faults: Counter[str] = Counter()
    zero_drops = 0
    examples: list[dict[str, Any]] = []
    uniform, rnd = rng.uniform, rng.random
    t0 = time.perf_counter()
    c0 = time.process_time()
    k = 0
    while k < inputs:
        case = cases[0] if rnd() < 0.5 else cases[1 + (rnd() < 0.4)]
        ctrl, mon, inp = case.ctrl, case.ctrl.monitor, case.inp
        # a burst of ticks on one controller (its warm starts and streaks carry over)
        for _ in range(min(rng.randint(20, 400), inputs - k)):
            k += 1
            case.t += DT
            t = case.t
            case.phase += W * DT * uniform(0.8, 1.25)
            ph = case.phase
            s1, c1, s2, c2 = math.sin(ph), math.cos(ph), math.sin(2 * ph), math.cos(2 * ph)
            hip, hipd, hipdd = 0.1 + 0.35 * s1, 0.35 * W * c1, -0.35 * W * W * s1
            kr = 0.6 - 0.5 * c1 + 0.15 * s2
            kdr = 0.5 * W * s1 + 0.3 * W * c2
            kddr = 0.5 * W * W * c1 - 0.6 * W * W * s2
            knee = kr + uniform(-0.05, 0.05)
            kneed = kdr + uniform(-0.5, 0.5)
            ti = 3.0 * math.sin(3.0 * ph) + uniform(-0.5, 0.5)
            if case.hip_actuated:
                q, qd = [hip, knee], [hipd, kneed]
                refs = [hip, kr, hipd, kdr, hipdd, kddr]
                tis = [0.0, ti]
                qms: list[Any] | None = [0.0, 0.0]
            else:
                q, qd = [hip, knee], [hipd, kneed]
                refs = [kr, kdr, kddr]
                tis = [ti]
                qms = [hipdd, 0.0]
            inp.actuator_t_s = inp.interaction_t_s = t - uniform(0.0, 0.002)
            inp.imu_t_s = t - uniform(0.0, 0.004)
            inp.foot_t_s = None
            inp.actuator_temperature_c = 35.0
            inp.actuator_error = inp.bus_error = inp.deadline_missed = False
            inp.operator_stop = False
            now = t
            if case.frozen_left > 0:  # a stuck sensor: the same reading, frames fresh
                tis[-1] = case.frozen  # type: ignore[assignment]
                case.frozen_left -= 1
            kind = None
            if rnd() < p_bad:
                kind = BAD_KINDS[rng.randrange(len(BAD_KINDS))]
                bad[kind] += 1
                v = BAD_VALUES[rng.randrange(len(BAD_VALUES))]
                a = case.act[rng.randrange(case.n)]
                if kind == "value":
                    target = rng.choice([q, qd, refs, tis] + ([qms] if qms else []))
                    target[rng.randrange(len(target))] = v
                elif kind == "joint_range":
                    q[a] = rng.choice([-0.5, -0.16, 2.21, 3.0, 40.0])
                elif kind == "velocity_range":
                    qd[a] = rng.choice([-30.0, 10.5, 25.0])
                elif kind == "interaction_range":
                    tis[-1] = rng.choice([-200.0, 61.0, 300.0])
                elif kind == "stale":
                    setattr(inp, rng.choice(["actuator_t_s", "interaction_t_s", "imu_t_s"]),
                            t - uniform(0.011, 1.0))
                elif kind == "future":
                    inp.actuator_t_s = t + uniform(0.011, 1.0)
                elif kind == "missing_time":
                    inp.imu_t_s = None
                    inp.interaction_t_s = -math.inf
                elif kind == "temperature":
                    inp.actuator_temperature_c = rng.choice([95.0, math.nan, math.inf])
                elif kind in ("actuator_error", "bus_error", "operator_stop"):
                    setattr(inp, kind, True)
                elif kind == "deadline":
                    inp.deadline_missed = True
                elif kind == "clock_back":
                    now = t - uniform(0.001, 0.5)
                elif kind == "not_a_number":
                    rng.choice([q, qd, refs, tis])[0] = "0.5"  # type: ignore[call-overload]
                elif kind == "wrong_length":
                    rng.choice([q, qd, refs, tis]).append(0.0)
                elif kind == "stuck":
                    case.frozen = float(tis[-1]) if isinstance(tis[-1], float) else 0.0
                    case.frozen_left = rng.randint(100, 600)
            prev = case.prev
            n = case.n
            inp.q, inp.qd, inp.qdd_measured, inp.interaction_nm = q, qd, qms, tis
            inp.q_ref, inp.qd_ref, inp.qdd_ref = refs[:n], refs[n:2 * n], refs[2 * n:]
            cmd = ctrl.step(now, inp)
            st = mon.state
            states[st.name] += 1
            per_case[case.name] += 1
            # ---- the oracle (configuration numbers only)
            ok = len(cmd) == case.n
            for i in range(case.n if ok else 0):
                c = cmd[i]
                if not (isinstance(c, float) and math.isfinite(c)) or abs(c) > case.tau_max[i]:
                    viol["torque"] += 1
                    ok = False
                    continue
                if abs(c - prev[i]) > case.step[i] * (1 + 1e-12) + 1e-12:
                    if c == 0.0 and mon.reaction is Reaction.ZERO_TORQUE:
                        zero_drops += 1
                    else:
                        viol["torque_rate"] += 1
                        ok = False
                j = case.act[i]
                qj = q[j] if j < len(q) else math.nan
                out = not (isinstance(qj, float) and case.q_min[i] <= qj <= case.q_max[i])
                if out and (st in _MOVING or abs(c) > max(
                        case.d_max[i], abs(prev[i]) - case.step[i]) + 1e-12):
                    viol["position"] += 1
                    ok = False
            if not ok and len(examples) < 5:
                examples.append({"case": case.name, "tick": k, "bad": kind, "cmd": list(cmd),
                                 "prev": list(prev), "state": st.name})
            if len(cmd) == case.n:
                case.prev = list(cmd)
            # ---- the episode: enable, stop, reset at random
            if st is SafetyState.DISABLED and rnd() < 0.05:
                ctrl.enable(now)
            elif st is SafetyState.FAULT:
                if rnd() < 1 / 60:
                    for r in mon.faults:
                        faults[r.name] += 1
                    ctrl.reset(now)
            elif st is SafetyState.ACTIVE and rnd() < 1 / 1000:
                ctrl.stop(now)
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {"name": "safety_fuzz", "inputs": k, "seed": seed, "p_bad": p_bad,
            "violations": {"torque": viol["torque"], "torque_rate": viol["torque_rate"],
                           "position": viol["position"]},
            "violations_total": sum(viol.values()), "examples": examples,
            "zero_torque_drops": zero_drops, "bad_inputs": dict(sorted(bad.items())),
            "bad_inputs_total": sum(bad.values()), "ticks_per_case": dict(per_case),
            "ticks_per_state": dict(states), "faults_at_reset_by_reason": dict(faults),
            "wall_s": round(wall, 2), "cpu_s": round(cpu, 2),
            "cpu_us_per_tick": round(cpu / max(k, 1) * 1e6, 2)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--inputs", type=int, default=1_000_000)
    p.add_argument("--seed", type=int, default=13)
    p.add_argument("--p-bad", type=float, default=0.015)
    a = p.parse_args(argv)
    if a.inputs < 1 or not 0.0 <= a.p_bad <= 1.0:
        p.error("--inputs must be >= 1 and --p-bad in [0, 1]")
    r = fuzz(a.inputs, a.seed, a.p_bad)
    print(f"inputs {r['inputs']:,}  bad inputs {r['bad_inputs_total']:,}  "
          f"violations torque {r['violations']['torque']} rate "
          f"{r['violations']['torque_rate']} position {r['violations']['position']}  "
          f"zero-torque drops {r['zero_torque_drops']:,}  {r['cpu_us_per_tick']} us/tick (CPU)")
    print(f"states {r['ticks_per_state']}")
    print(f"cases {r['ticks_per_case']}")
    print(json.dumps(r), flush=True)
    return 0 if r["violations_total"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
