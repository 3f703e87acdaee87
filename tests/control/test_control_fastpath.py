"""The 1-DoF closed-form fast path of ``SafeController.step_values`` against the general path.

``SafeController.fast`` (on for one actuated joint with the closed form, the runtime's
configuration) takes the common tick (ACTIVE, every input fresh, finite and within limits) in
straight-line floats and leaves every other tick to the general path (``TrackingController``
+ ``SafetyMonitor``). Two controllers, one with ``fast = False``, are driven through the same
closed gait loop with hypothesis-chosen faults (NaN, inf, absurd magnitudes, stale times,
flags, a clock going back, stop and reset requests): every command and every piece of state
the two keep must be bit-identical, tick by tick.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from control_helpers import EXO_KD, EXO_KP, exo_only_model, gait, knee_plant_step
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.config import ControllerConfig, SafetyConfig
from exo_codmp.control import SafeController, TrackingController
from exo_codmp.control.qp import constant_joint_inertia
from exo_codmp.model import LegModel
from exo_codmp.safety import FaultReason, SafetyState

DT = 1e-3
TICKS = 260
ANTHRO = LegModel.from_anthropometrics(1.58, 55.0)

KINDS = ("q_hip", "q_knee", "qd_hip", "qd_knee", "qdd_hip", "q_ref", "qd_ref", "qdd_ref",
         "interaction", "actuator_t", "interaction_t", "imu_t", "temperature",
         "actuator_error", "bus_error", "deadline_missed", "operator_stop", "clock_back",
         "stop", "reset")
VALUES = (math.nan, math.inf, -math.inf, 1e300, -1e300, 1e9, -3.0, 2.5, 0.0)
#: within a few 1e-5 of the controller's limits, where its acceleration bounds bind
NEAR = (-0.05, -0.04999, -0.04995, -0.0501, 2.0, 1.99999, 1.99995, 2.0001, 8.0, 7.999, -7.999,
        -8.001)


@pytest.fixture(scope="module")
def exo_model(tmp_path_factory: pytest.TempPathFactory) -> LegModel:
    return exo_only_model(Path(tmp_path_factory.mktemp("exo")))


def _pair(model: LegModel, kp: tuple[float, ...], kd: tuple[float, ...]) -> tuple[
        SafeController, SafeController]:
    cc = ControllerConfig(kp=kp, kd=kd, solver="closed_form")
    sc = SafetyConfig(enable_ramp_s=0.05, interaction_max_nm=(60.0,), imu_timeout_s=0.02,
                      foot_timeout_s=0.05)
    fast = SafeController(model, cc, sc)
    slow = SafeController(model, cc, sc)
    slow.fast = False
    assert fast.fast
    return fast, slow


def _snapshot(ctrl: SafeController) -> tuple[object, ...]:
    mon, tc = ctrl.monitor, ctrl.controller
    s = tc.stats
    return (mon.state, tuple(mon._faults), mon.active_conditions, mon.command_nm,
            mon._last_now, mon._deadline_streak, mon._solver_streak, mon.counts,
            mon.limits_nm(mon._last_now), s.ticks, s.solved, s.non_finite, s.fallbacks,
            dict(s.status_counts), tc.last_status, tc.last_ok, tc.last_fallback,
            tuple(tc._last))


def _run(model: LegModel, fast: SafeController, slow: SafeController,
         events: list[tuple[int, str, float]], measured_accel: bool) -> int:
    """The closed loop; returns how many ticks the fast path served."""
    by_tick: dict[int, list[tuple[str, float]]] = {}
    for k, kind, value in events:
        by_tick.setdefault(k, []).append((kind, value))
    inp_f, inp_s = fast.inputs(), slow.inputs()
    data = model.create_data()
    q, qd = np.array([0.1, 0.3]), np.zeros(2)
    served = 0
    t_prev = 0.0
    for k in range(TICKS):
        t = k * DT
        hip, hipd, hipdd, kr, kdr, kddr = gait(t)
        q[0], qd[0] = hip, hipd
        vals = {"q": [hip, float(q[1])], "qd": [hipd, float(qd[1])],
                "qdd": [hipdd if measured_accel else 0.0, 0.0],
                "refs": [kr, kdr, kddr], "ti": [2.0 * math.sin(3.0 * t)]}
        times = {"actuator_t": t, "interaction_t": t, "imu_t": t}
        temp, flags = 30.0, dict.fromkeys(("actuator_error", "bus_error", "deadline_missed",
                                           "operator_stop"), False)
        now = t
        for kind, value in by_tick.get(k, []):
            if kind in ("q_hip", "q_knee", "qd_hip", "qd_knee", "qdd_hip"):
                key = kind.split("_")[0]
                vals[key][0 if kind.endswith("hip") else 1] = value
            elif kind in ("q_ref", "qd_ref", "qdd_ref"):
                vals["refs"][("q_ref", "qd_ref", "qdd_ref").index(kind)] = value
            elif kind == "interaction":
                vals["ti"][0] = value
            elif kind in times:
                times[kind] = t - 1.0 if value == 0.0 else value  # stale or absurd
            elif kind == "temperature":
                temp = value
            elif kind in flags:
                flags[kind] = True
            elif kind == "clock_back":
                now = t_prev - 0.5
            elif kind == "stop":
                fast.stop(t)
                slow.stop(t)
            elif kind == "reset":
                assert fast.reset(t) == slow.reset(t)
        for inp in (inp_f, inp_s):
            inp.actuator_t_s = times["actuator_t"]
            inp.interaction_t_s = times["interaction_t"]
            inp.imu_t_s = times["imu_t"]
            inp.foot_t_s = t
            inp.temperature_c = temp
            for name, flag in flags.items():
                setattr(inp, name, flag)
        before = fast.controller.stats.ticks
        was_active = fast.monitor.state is SafetyState.ACTIVE
        cmd_f = fast.step_values(now, inp_f, list(vals["q"]), list(vals["qd"]),
                                 list(vals["qdd"]), list(vals["refs"]), list(vals["ti"]))
        cmd_s = slow.step_values(now, inp_s, list(vals["q"]), list(vals["qd"]),
                                 list(vals["qdd"]), list(vals["refs"]), list(vals["ti"]))
        assert cmd_f == cmd_s, (k, cmd_f, cmd_s)
        assert _snapshot(fast) == _snapshot(slow), k
        assert fast.controller.stats.ticks == before + 1
        served += was_active and not fast.monitor.active_conditions
        if k == 0:
            assert fast.enable(t) == slow.enable(t)
        t_prev = now
        tau = cmd_f[0]
        assert math.isfinite(tau) and abs(tau) <= 18.0
        knee_plant_step(model, data, q, qd, hipdd, tau, 2.0 * math.sin(3.0 * t), DT)
    return served


#: absurd values, and values near the limits (the controller's position limits -0.05 / 2.0 rad
#: and velocity limit 8 rad/s lie inside the monitor's -0.15 / 2.2 rad and 10 rad/s)
EVENTS = st.lists(st.tuples(st.integers(60, TICKS - 1), st.sampled_from(KINDS),
                            st.one_of(st.sampled_from(VALUES), st.sampled_from(NEAR),
                                      st.floats(-0.2, 2.3), st.floats(-11.0, 11.0))),
                  max_size=6)


@settings(max_examples=60, deadline=None)
@given(events=EVENTS, measured_accel=st.booleans())
def test_fast_path_equals_the_general_path_exo_model(exo_model: LegModel,
                                                     events: list[tuple[int, str, float]],
                                                     measured_accel: bool) -> None:
    fast, slow = _pair(exo_model, EXO_KP, EXO_KD)
    _run(exo_model, fast, slow, events, measured_accel)


@settings(max_examples=40, deadline=None)
@given(events=EVENTS, measured_accel=st.booleans())
def test_fast_path_equals_the_general_path_anthropometric(
        events: list[tuple[int, str, float]], measured_accel: bool) -> None:
    fast, slow = _pair(ANTHRO, (100.0,), (20.0,))
    _run(ANTHRO, fast, slow, events, measured_accel)


def test_fast_path_serves_the_nominal_tick(exo_model: LegModel) -> None:
    fast, slow = _pair(exo_model, EXO_KP, EXO_KD)
    served = _run(exo_model, fast, slow, [], measured_accel=False)
    assert served >= TICKS - 60  # ACTIVE after the 50 ms ramp: every tick from then on


def test_fast_path_leaves_faults_to_the_general_path(exo_model: LegModel) -> None:
    fast, slow = _pair(exo_model, EXO_KP, EXO_KD)
    _run(exo_model, fast, slow, [(100, "q_knee", math.nan)], measured_accel=False)
    assert fast.monitor.state is SafetyState.FAULT
    assert fast.monitor.fault is FaultReason.NON_FINITE_INPUT
    assert fast.monitor.command_nm == (0.0,)
    fast, slow = _pair(exo_model, EXO_KP, EXO_KD)
    _run(exo_model, fast, slow, [(100, "q_knee", math.nan), (150, "reset", 0.0)],
         measured_accel=False)
    assert fast.monitor.state is SafetyState.DISABLED  # reset once the cause was gone
    assert fast.monitor.counts[FaultReason.NON_FINITE_INPUT] == 1


def test_step_values_equals_step_on_arrays(exo_model: LegModel) -> None:
    cc = ControllerConfig(kp=EXO_KP, kd=EXO_KD, solver="closed_form")
    a = TrackingController(exo_model, cc)
    b = TrackingController(exo_model, cc)
    rng = np.random.default_rng(5)
    for _ in range(300):
        q, qd, qdd = rng.normal(0, 1, 2), rng.normal(0, 3, 2), rng.normal(0, 10, 2)
        refs = rng.normal(0, 1, 3)
        ti = rng.normal(0, 5, 1)
        if rng.random() < 0.1:
            q[rng.integers(2)] = rng.choice([math.nan, math.inf, 1e300])
        prev, lim = (float(rng.normal(0, 5)),), (float(abs(rng.normal(10, 5))),)
        x = a.step(q, qd, qdd, refs[:1], refs[1:2], refs[2:], ti, tau_prev=prev,
                   tau_limit_nm=lim)[0]
        y = b.step_values(q.tolist(), qd.tolist(), qdd.tolist(), refs.tolist(), ti.tolist(),
                          tau_prev=prev, tau_limit_nm=lim)[0]
        assert x == y and a.last_status == b.last_status
    for args in (([0.0], [0.0]), (["x", 0.0], [0.0, 0.0])):  # wrong size, not numbers
        before = b.stats.non_finite
        assert math.isfinite(b.step_values(*args, None, [0.0] * 3, [0.0])[0])
        assert b.last_status == "non_finite_input" and b.stats.non_finite == before + 1


def test_constant_joint_inertia(exo_model: LegModel) -> None:
    data = exo_model.create_data()
    m = constant_joint_inertia(exo_model, data, 1)  # the knee: a leaf joint
    assert m is not None and m == pytest.approx(0.04386, rel=1e-3)
    for q in np.random.default_rng(1).uniform(-3, 3, (20, 2)):
        assert float(exo_model.mass_matrix(data, q)[1, 1]) == m
    assert constant_joint_inertia(exo_model, data, 0) is None  # the hip carries the knee
    hip = LegModel.from_anthropometrics(1.58, 55.0, actuated=("hip",))
    assert TrackingController(hip, ControllerConfig()).constant_inertia is None


def test_fast_path_equals_the_general_path_at_the_limits(exo_model: LegModel) -> None:
    """A grid of ticks where the controller's position and velocity bounds bind (inside the
    monitor's limits, so the fast path serves them)."""
    fast, slow = _pair(exo_model, EXO_KP, EXO_KD)
    _run(exo_model, fast, slow, [], measured_accel=False)  # now ACTIVE
    inp_f, inp_s = fast.inputs(), slow.inputs()
    k = TICKS
    served = 0
    for qk in (-0.0501, -0.05, -0.04999, -0.0499, 0.5, 1.9999, 1.99999, 2.0, 2.0001):
        for qdk in (-7.999, -1.0, -0.1, 0.0, 0.1, 1.0, 7.999):
            for qr in (-0.05, 0.0, 1.0, 2.0):
                for qdr in (0.0, -5.0, 5.0):
                    t = k * DT
                    for inp in (inp_f, inp_s):
                        inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = inp.foot_t_s = t
                    # the interaction reading alternates by 1e-4 N·m: a reading frozen
                    # while the knee moves would (rightly) latch SENSOR_STUCK
                    args = ([0.2, qk], [0.1, qdk], [0.0, 0.0], [qr, qdr, 0.0],
                            [1.5 + 1e-4 * (k % 2)])
                    served += fast.monitor.state is SafetyState.ACTIVE
                    a = fast.step_values(t, inp_f, *(list(x) for x in args))
                    b = slow.step_values(t, inp_s, *(list(x) for x in args))
                    assert a == b, (qk, qdk, qr, qdr)
                    assert _snapshot(fast) == _snapshot(slow)
                    k += 1
    assert fast.monitor.state is SafetyState.ACTIVE and served == k - TICKS


def test_no_measured_acceleration_is_zero(exo_model: LegModel) -> None:
    fast, slow = _pair(exo_model, EXO_KP, EXO_KD)
    _run(exo_model, fast, slow, [], measured_accel=False)  # now ACTIVE
    inp_f, inp_s = fast.inputs(), slow.inputs()
    for k in range(TICKS, TICKS + 50):
        t = k * DT
        for inp in (inp_f, inp_s):
            inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = inp.foot_t_s = t
        args = ([0.2, 0.6 + 0.001 * (k - TICKS)], [0.1, 0.5], None, [0.62, 0.4, 1.0], [1.5])
        a = fast.step_values(t, inp_f, *args)
        b = slow.step_values(t, inp_s, *args)
        assert a == b and _snapshot(fast) == _snapshot(slow)
    assert fast.monitor.state is SafetyState.ACTIVE and fast.monitor.fault is None
