"""One full controller step (model + QP + safety): faults instead of torques for bad input."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from control_helpers import EXO_KD, EXO_KP, exo_only_model, gait, knee_plant_step
from hypothesis import given
from hypothesis import strategies as st

from exo_codmp.config import ControllerConfig, OsqpConfig, SafetyConfig
from exo_codmp.control import ControlInputs, SafeController, TrackingController
from exo_codmp.control.qp import constant_joint_inertia
from exo_codmp.errors import InputError
from exo_codmp.model import LegModel
from exo_codmp.safety import FaultReason, Reaction, SafetyState

DT = 1e-3
MODEL = LegModel.from_anthropometrics(1.58, 55)


def fill(inp: ControlInputs, k: int, q: np.ndarray, qd: np.ndarray) -> float:
    t = k * DT
    hip, hipd, hipdd, kr, kdr, kddr = gait(t)
    q[0], qd[0] = hip, hipd
    inp.q[:] = q.tolist()
    inp.qd[:] = qd.tolist()
    inp.qdd_measured = [hipdd, 0.0]
    inp.q_ref[0], inp.qd_ref[0], inp.qdd_ref[0] = kr, kdr, kddr
    inp.interaction_nm[0] = 2.0 * math.sin(3 * t)
    inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = t
    return t


def run_active(ctrl: SafeController, ticks: int = 1300):
    inp = ctrl.inputs()
    data = MODEL.create_data()
    q, qd = np.array([0.1, 0.1]), np.zeros(2)
    cmds = []
    for k in range(ticks):
        t = fill(inp, k, q, qd)
        cmd = ctrl.step(t, inp)[0]
        cmds.append(cmd)
        if k == 0:
            assert ctrl.enable(t)
        knee_plant_step(MODEL, data, q, qd, inp.qdd_measured[0], cmd,
                        float(inp.interaction_nm[0]), DT)
    return inp, q, qd, cmds, ticks


def test_full_step_enables_tracks_and_stays_in_limits() -> None:
    ctrl = SafeController(MODEL, ControllerConfig(), SafetyConfig())
    _inp, q, _qd, cmds, k = run_active(ctrl, 2500)
    assert ctrl.monitor.state is SafetyState.ACTIVE and ctrl.monitor.fault is None
    c = np.array([0.0, *cmds])
    assert np.all(np.abs(c) <= 18.0) and np.all(np.abs(np.diff(c)) <= 0.5 + 1e-12)
    assert abs(q[1] - gait((k - 1) * DT)[3]) < 0.05
    assert ctrl.controller.stats.ticks == 2500


FIELDS = ["q", "qd", "qdd_measured", "q_ref", "qd_ref", "qdd_ref", "interaction_nm",
          "actuator_t_s", "interaction_t_s", "imu_t_s", "actuator_temperature_c"]


@given(name=st.sampled_from(FIELDS), index=st.integers(0, 1),
       value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_input_is_a_fault_not_a_torque(name: str, index: int, value: float) -> None:
    ctrl, (inp, q, qd, k) = _active()
    t = fill(inp, k, q, qd)
    target = getattr(inp, name)
    if isinstance(target, list):
        target[index % len(target)] = value
    else:
        setattr(inp, name, value)
    cmd = ctrl.step(t, inp)
    assert cmd == (0.0,)
    assert ctrl.monitor.state is SafetyState.FAULT
    assert FaultReason.NON_FINITE_INPUT in ctrl.monitor.faults
    assert all(math.isfinite(c) for c in cmd)


_ACTIVE: dict[str, tuple] = {}


def _active() -> tuple[SafeController, tuple]:  # type: ignore[type-arg]
    """A controller in ACTIVE after a short gait run (rebuilt from scratch each time), and
    its ``(inputs, q, qd, k)``."""
    ctrl = SafeController(MODEL, ControllerConfig(), SafetyConfig(enable_ramp_s=0.05))
    inp, q, qd, _, k = run_active(ctrl, 80)
    assert ctrl.monitor.state is SafetyState.ACTIVE
    return ctrl, (inp, q, qd, k)


@given(values=st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                 st.sampled_from([1e300, -1e300, 1e9])),
                       min_size=10, max_size=10))
def test_any_input_keeps_the_command_within_limits(values: list[float]) -> None:
    ctrl, (inp, q, qd, k) = _active()
    prev = ctrl.monitor.command_nm[0]
    t = fill(inp, k, q, qd)
    inp.q[:] = values[0:2]
    inp.qd[:] = values[2:4]
    inp.qdd_measured = list(values[4:6])
    inp.q_ref[0], inp.qd_ref[0], inp.qdd_ref[0], inp.interaction_nm[0] = values[6:10]
    cmd = ctrl.step(t, inp)[0]
    assert math.isfinite(cmd) and abs(cmd) <= 18.0
    if ctrl.monitor.state is SafetyState.FAULT:
        assert cmd == 0.0 or abs(cmd - prev) <= 0.5 + 1e-12
    else:
        assert abs(cmd - prev) <= 0.5 + 1e-12
    if not all(math.isfinite(v) for v in values):
        assert ctrl.monitor.fault is FaultReason.NON_FINITE_INPUT


def test_solver_failure_streak_faults() -> None:
    cfg = ControllerConfig(osqp=dataclasses.replace(OsqpConfig(), max_iter=1, time_limit_s=1.0))
    ctrl = SafeController(MODEL, cfg, SafetyConfig(max_solver_failures=5))
    inp = ctrl.inputs()
    q, qd = np.array([0.1, 0.1]), np.zeros(2)
    t = fill(inp, 0, q, qd)
    ctrl.step(t, inp)
    assert ctrl.enable(t)
    for k in range(1, 6):
        t = fill(inp, k, q, qd)
        ctrl.step(t, inp)
    assert ctrl.monitor.fault is FaultReason.SOLVER_FAILURE_STREAK
    assert ctrl.controller.stats.fallbacks == 6
    # the documented reset sets the solver up again and clears the streak ...
    rebuilds = ctrl.controller.solver_rebuilds
    assert ctrl.reset(t) and ctrl.monitor.state is SafetyState.DISABLED
    assert ctrl.controller.solver_rebuilds == rebuilds + 1
    # ... but a solver that still fails (max_iter = 1) latches it again: enable refused
    for k in range(6, 11):
        t = fill(inp, k, q, qd)
        assert ctrl.step(t, inp) == (0.0,)
    assert not ctrl.enable(t)
    assert ctrl.monitor.refused_reasons == {FaultReason.SOLVER_FAILURE_STREAK}


def _walk(ctrl: SafeController, inp: ControlInputs, k: int, absurd: dict[int, float]) -> float:
    """One tick of a kinematic walk (the knee on its reference, no plant: no limit is
    reached), with the interaction torque replaced at the ticks in ``absurd``."""
    hip, hipd, hipdd, kr, kdr, kddr = gait(k * DT)
    t = k * DT
    inp.q[:] = (hip, kr)
    inp.qd[:] = (hipd, kdr)
    inp.qdd_measured = [hipdd, 0.0]
    inp.q_ref[0], inp.qd_ref[0], inp.qdd_ref[0] = kr, kdr, kddr
    inp.interaction_nm[0] = absurd.get(k, 2.0 * math.sin(3 * t))
    inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = t
    cmd = ctrl.step(t, inp)[0]
    assert abs(cmd) <= 18.0
    return t


@pytest.mark.parametrize("gate", [True, False])
@pytest.mark.parametrize("value", [1.7e308, -1.7e308, 1e30, 1e12])
def test_solver_recovers_after_one_absurd_tick_and_reset_clears_it(gate: bool,
                                                                     value: float) -> None:
    """Issue 13: one tick with a finite but absurd interaction torque used to leave OSQP at
    max_iter for every later tick (SOLVER_FAILURE_STREAK latched, no reset could clear it).
    Now the QP data are range-checked before OSQP (``gate``) and a failed solve restarts the
    warm start; with the gate off (``qp_data_max = inf``) the restart alone recovers."""
    ctrl = SafeController(MODEL, ControllerConfig(osqp=dataclasses.replace(
        OsqpConfig(), time_limit_s=1.0)), SafetyConfig(enable_ramp_s=0.05))
    assert ctrl.controller.solver == "osqp"
    if not gate:
        ctrl.controller.qp_data_max = math.inf
    inp = ctrl.inputs()
    t = _walk(ctrl, inp, 0, {})
    assert ctrl.enable(t)
    statuses = []
    for k in range(1, 400):
        t = _walk(ctrl, inp, k, {200: value})
        statuses.append(ctrl.controller.last_status)
    assert ctrl.monitor.faults == {FaultReason.INTERACTION_TORQUE_LIMIT}  # the safe reaction
    # the solver is back within 3 ticks of the absurd one and stays solved
    assert statuses[202:] == ["solved"] * len(statuses[202:]), statuses[198:210]
    assert FaultReason.SOLVER_FAILURE_STREAK not in ctrl.monitor.active_conditions
    assert ctrl.reset(t) and ctrl.monitor.state is SafetyState.DISABLED
    for k in range(400, 403):
        t = _walk(ctrl, inp, k, {})
    assert ctrl.enable(t)
    for k in range(403, 600):
        t = _walk(ctrl, inp, k, {})
    assert ctrl.monitor.state is SafetyState.ACTIVE and ctrl.controller.last_status == "solved"


def test_stale_imu_and_operator_stop_through_the_full_step() -> None:
    ctrl, (inp, q, qd, k) = _active()
    t = fill(inp, k, q, qd)
    inp.imu_t_s = t - 1.0
    ctrl.step(t, inp)
    assert ctrl.monitor.fault is FaultReason.STALE_IMU
    t = fill(inp, k + 1, q, qd)
    inp.operator_stop = True
    assert ctrl.step(t, inp) == (0.0,)
    assert not ctrl.reset(t)
    inp.operator_stop = False
    t = fill(inp, k + 2, q, qd)
    ctrl.step(t, inp)
    assert ctrl.reset(t) and ctrl.monitor.state is SafetyState.DISABLED


def test_controller_limits_must_fit_the_safety() -> None:
    with pytest.raises(InputError):
        SafeController(MODEL, ControllerConfig(qd_max_rad_s=(20.0,)), SafetyConfig())


# ------------------------------------------------------------------ the runtime's configuration
@pytest.fixture(scope="module")
def exo_model(tmp_path_factory: pytest.TempPathFactory) -> LegModel:
    return exo_only_model(Path(tmp_path_factory.mktemp("exo")))


def _exo_active(model: LegModel, stuck_s: float = 0.05) -> tuple[SafeController, ControlInputs]:
    """The runtime's configuration (exo-only link, Kp 3000 / Kd 110, closed form), ACTIVE
    after 60 ticks of a knee at rest with a changing interaction reading."""
    cc = ControllerConfig(kp=EXO_KP, kd=EXO_KD, solver="closed_form")
    sc = SafetyConfig(enable_ramp_s=0.05, interaction_max_nm=(60.0,), imu_timeout_s=0.02,
                      interaction_stuck_s=stuck_s)
    ctrl = SafeController(model, cc, sc)
    inp = ctrl.inputs()
    inp.q[:] = [0.2, 0.6]
    inp.q_ref[0] = 0.6
    for k in range(60):
        t = k * DT
        inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = t
        inp.interaction_nm[0] = 1.0 + 1e-3 * (k % 2)
        ctrl.step(t, inp)
        if k == 0:
            assert ctrl.enable(t)
    assert ctrl.monitor.state is SafetyState.ACTIVE
    return ctrl, inp


def test_a_frozen_reading_latches_when_its_moving_time_reaches_the_limit(
        exo_model: LegModel) -> None:
    """Through the full step (the runtime's tick): the interaction reading freezes while the
    knee moves at 2 rad/s; SENSOR_STUCK latches on the first tick whose frozen moving time
    (the sum of the intervals since the reading last changed, the documented rule) reaches
    ``interaction_stuck_s``, not a tick later."""
    stuck_s = 0.05
    ctrl, inp = _exo_active(exo_model, stuck_s)
    inp.qd[1] = 2.0
    moving = 0.0
    prev_t = math.nan
    expected = None
    for k in range(60, 200):
        t = k * DT
        inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = t
        inp.q[1] = 0.6 + 2.0 * (t - 0.06)  # the knee moves at 2 rad/s
        inp.q_ref[0] = inp.q[1]
        if k < 100:  # the reading changes every tick, the last time at tick 99
            inp.interaction_nm[0] = 1.0 + 1e-3 * (k % 2)
        else:  # frozen since tick 99
            moving += t - prev_t
            if expected is None and moving >= stuck_s:
                expected = k
        prev_t = t
        ctrl.step(t, inp)
        if FaultReason.SENSOR_STUCK in ctrl.monitor.faults:
            assert k == expected, (k, expected)
            break
    else:
        raise AssertionError("SENSOR_STUCK never latched")
    assert ctrl.monitor.reaction is Reaction.DAMPING


def test_no_measured_acceleration_is_zero(exo_model: LegModel) -> None:
    """``qdd_measured = None`` and a list of zeros give the same commands."""
    a, inp_a = _exo_active(exo_model)
    b, inp_b = _exo_active(exo_model)
    inp_a.qdd_measured = None
    for k in range(60, 120):
        t = k * DT
        for inp in (inp_a, inp_b):
            inp.actuator_t_s = inp.interaction_t_s = inp.imu_t_s = t
            inp.q[1] = 0.6 + 0.001 * (k - 60)
            inp.qd[:] = [0.1, 0.5]
            inp.interaction_nm[0] = 1.5 + 1e-3 * (k % 2)
        assert a.step(t, inp_a) == b.step(t, inp_b)
    assert a.monitor.state is SafetyState.ACTIVE and a.monitor.fault is None


def test_constant_joint_inertia(exo_model: LegModel) -> None:
    """The knee of the exo-only model is a leaf joint: its M_ii is a constant (checked here
    against Pinocchio's CRBA at random configurations); the hip carries the knee."""
    data = exo_model.create_data()
    m = constant_joint_inertia(exo_model, data, 1)
    assert m is not None and m == pytest.approx(0.04386, rel=1e-3)
    for q in np.random.default_rng(1).uniform(-3, 3, (20, 2)):
        assert float(exo_model.mass_matrix(data, q)[1, 1]) == m
    assert constant_joint_inertia(exo_model, data, 0) is None
    hip = LegModel.from_anthropometrics(1.58, 55.0, actuated=("hip",))
    assert TrackingController(hip, ControllerConfig()).constant_inertia is None
