"""The safety state machine: states, ramps, every fault reason, reactions, latching, reset."""

from __future__ import annotations

import math
from collections.abc import Callable

import pytest
from hypothesis import given
from hypothesis import strategies as st

from exo_codmp.config import SafetyConfig
from exo_codmp.errors import InputError
from exo_codmp.safety import (
    FAULT_REACTIONS,
    FaultReason,
    Reaction,
    SafetyInputs,
    SafetyMonitor,
    SafetyState,
)

DT = 1e-3
CFG = SafetyConfig(foot_timeout_s=0.05)  # every input in use, the foot sensor included


def fresh(now: float, request: float = 0.0, n: int = 1) -> SafetyInputs:
    """All inputs valid and just received at ``now``."""
    return SafetyInputs(n_joints=n, joint_q_rad=[0.5] * n, joint_qd_rad_s=[0.0] * n,
                        actuator_t_s=now, interaction_nm=[1.0] * n, interaction_t_s=now,
                        imu_t_s=now, foot_t_s=now, torque_request_nm=[request] * n,
                        other=[0.1, 0.2])


class Clock:
    def __init__(self) -> None:
        self.k = 0

    @property
    def now(self) -> float:
        return self.k * DT

    def tick(self) -> float:
        self.k += 1
        return self.now


def active_monitor(request: float = 0.0, cfg: SafetyConfig = CFG) -> tuple[SafetyMonitor, Clock]:
    mon, clk = SafetyMonitor(cfg), Clock()
    mon.step(clk.now, fresh(clk.now))
    assert mon.enable(clk.now)
    while mon.state is not SafetyState.ACTIVE:
        t = clk.tick()
        mon.step(t, fresh(t, request))
    return mon, clk


def test_starts_disabled_and_commands_nothing() -> None:
    mon = SafetyMonitor(CFG)
    assert mon.state is SafetyState.DISABLED
    assert mon.step(0.0, fresh(0.0, request=10.0)) == (0.0,)


def test_enable_refused_before_data_and_while_a_condition_is_active() -> None:
    mon = SafetyMonitor(CFG)
    assert not mon.enable(0.0)  # nothing seen yet
    inp = fresh(0.0)
    inp.actuator_t_s = -1.0
    mon.step(0.0, inp)
    assert not mon.enable(0.0)
    assert mon.refused_reasons == {FaultReason.STALE_ACTUATOR}
    assert mon.state is SafetyState.DISABLED  # conditions do not latch while disabled
    mon.step(0.001, fresh(0.001))
    assert mon.enable(0.001) and mon.state is SafetyState.ENABLING


def test_soft_start_ramps_the_torque_limit() -> None:
    mon, clk = SafetyMonitor(CFG), Clock()
    mon.step(0.0, fresh(0.0))
    mon.enable(0.0)
    seen = []
    while clk.now < 1.2:
        t = clk.tick()
        seen.append((t, mon.step(t, fresh(t, request=12.0))[0], mon.state))
    for t, cmd, _ in seen:
        assert cmd <= 18.0 * min(t / CFG.enable_ramp_s, 1.0) + 1e-12
        assert cmd <= 12.0
    t_half = next(c for t, c, _ in seen if abs(t - 0.5) < 1e-9)
    assert t_half == pytest.approx(9.0)
    assert seen[-1][1] == 12.0 and seen[-1][2] is SafetyState.ACTIVE
    assert [s for t, _, s in seen if t < 0.999] == [SafetyState.ENABLING] * len(
        [t for t, _, _ in seen if t < 0.999])


def test_safe_stop_fades_out_then_disables() -> None:
    mon, clk = active_monitor(request=10.0)
    t = clk.tick()
    assert mon.step(t, fresh(t, 10.0)) == (10.0,)
    mon.stop(t)
    t0 = t
    assert mon.state is SafetyState.SAFE_STOP
    out = []
    while mon.state is SafetyState.SAFE_STOP:
        t = clk.tick()
        out.append((t - t0, mon.step(t, fresh(t, 10.0))[0]))
    for dt, cmd in out:
        assert cmd <= 18.0 * max(0.0, 1.0 - dt / CFG.fade_out_s) + 1e-9
    assert dict((round(d, 6), c) for d, c in out)[0.25] == pytest.approx(9.0)
    assert mon.state is SafetyState.DISABLED and out[-1][1] == 0.0
    assert out[-1][0] == pytest.approx(CFG.fade_out_s, abs=2 * DT)


# Each reason: a perturbation of the fresh inputs (and of the time) that causes it.
Perturb = Callable[[SafetyInputs, float], float]


def _set(attr: str, value: object) -> Perturb:
    def f(inp: SafetyInputs, now: float) -> float:
        setattr(inp, attr, value)
        return now
    return f


def _joint(attr: str, value: float) -> Perturb:
    def f(inp: SafetyInputs, now: float) -> float:
        getattr(inp, attr)[0] = value
        return now
    return f


def _age(attr: str) -> Perturb:
    def f(inp: SafetyInputs, now: float) -> float:
        setattr(inp, attr, now - 0.2)
        return now
    return f


def _stuck(inp: SafetyInputs, now: float) -> float:
    """A reading (1.25 N·m, fresh frames) that stops changing while the knee moves at
    2 rad/s; the fresh inputs' 1.0 N·m is a change, so it clears."""
    inp.interaction_nm[0] = 1.25
    inp.joint_qd_rad_s[0] = 2.0
    return now


def _clock_back(inp: SafetyInputs, now: float) -> float:
    for a in ("actuator_t_s", "interaction_t_s", "imu_t_s", "foot_t_s"):
        setattr(inp, a, now - 0.5)
    return now - 0.5


PERTURB: dict[FaultReason, Perturb] = {
    FaultReason.NON_FINITE_INPUT: _set("other", [0.0, math.nan]),
    FaultReason.STALE_ACTUATOR: _age("actuator_t_s"),
    FaultReason.STALE_INTERACTION_SENSOR: _age("interaction_t_s"),
    FaultReason.STALE_IMU: _age("imu_t_s"),
    FaultReason.STALE_FOOT: _age("foot_t_s"),
    FaultReason.POSITION_LIMIT: _joint("joint_q_rad", 2.5),
    FaultReason.VELOCITY_LIMIT: _joint("joint_qd_rad_s", -12.0),
    FaultReason.INTERACTION_TORQUE_LIMIT: _joint("interaction_nm", 55.0),
    FaultReason.OVER_TEMPERATURE: _set("actuator_temperature_c", 95.0),
    FaultReason.ACTUATOR_ERROR: _set("actuator_error", True),
    FaultReason.BUS_ERROR: _set("bus_error", True),
    FaultReason.DEADLINE_MISS: _set("deadline_missed", True),
    FaultReason.SOLVER_FAILURE_STREAK: _set("solver_ok", False),
    FaultReason.OPERATOR_STOP: _set("operator_stop", True),
    FaultReason.CLOCK_ERROR: _clock_back,
    FaultReason.SENSOR_STUCK: _stuck,
}


def test_every_reason_has_a_perturbation_and_a_reaction() -> None:
    assert set(PERTURB) == set(FaultReason) == set(FAULT_REACTIONS)


@pytest.mark.parametrize("reason", list(FaultReason), ids=lambda r: r.name)
def test_every_fault_latches_reacts_and_needs_a_reset(reason: FaultReason) -> None:
    mon, clk = active_monitor(request=4.0)
    # SENSOR_STUCK: the first frozen tick plus interaction_stuck_s of moving ticks (the
    # moving time is a sum of tick intervals: one tick of rounding either way)
    stuck_ticks = round(CFG.interaction_stuck_s / DT) + 1  # type: ignore[operator]
    needed = {FaultReason.DEADLINE_MISS: CFG.max_deadline_misses,
              FaultReason.SOLVER_FAILURE_STREAK: CFG.max_solver_failures,
              FaultReason.SENSOR_STUCK: stuck_ticks + 1}.get(reason, 1)
    tolerated = needed - (3 if reason is FaultReason.SENSOR_STUCK else 1)
    for i in range(needed):
        t = clk.tick()
        inp = fresh(t, 4.0)
        cmd = mon.step(PERTURB[reason](inp, t), inp)
        if i < tolerated:
            assert mon.state is SafetyState.ACTIVE  # a streak below its threshold is tolerated
    assert mon.state is SafetyState.FAULT
    assert mon.fault is reason and mon.faults == {reason}
    assert mon.reaction is FAULT_REACTIONS[reason]
    assert mon.counts[reason] == 1
    if FAULT_REACTIONS[reason] is Reaction.ZERO_TORQUE:
        assert cmd == (0.0,)
    else:  # damping: rate-limited from 4 N·m towards clip(-b qd, ±5)
        target = max(-5.0, min(5.0, -2.0 * inp.joint_qd_rad_s[0]))
        assert cmd == (pytest.approx(4.0 + max(-0.5, min(0.5, target - 4.0))),)
    # the cause persists: reset refused
    t = clk.tick()
    inp = fresh(t)
    mon.step(PERTURB[reason](inp, t), inp)
    assert not mon.reset(t)
    assert reason in mon.refused_reasons and mon.state is SafetyState.FAULT
    # the cause is gone, but the fault stays latched until reset
    for _ in range(3):
        t = clk.tick()
        mon.step(t, fresh(t, 4.0))
    assert mon.state is SafetyState.FAULT and mon.fault is reason
    assert mon.reset(t)
    assert mon.state is SafetyState.DISABLED and mon.fault is None
    v = mon.verdict()
    assert v.state is SafetyState.DISABLED and v.faults == frozenset()
    # and it can be enabled again
    t = clk.tick()
    mon.step(t, fresh(t))
    assert mon.enable(t)


def test_damping_reaction_is_bounded_and_rate_limited() -> None:
    mon, clk = active_monitor(request=10.0)
    out = []
    for _ in range(60):
        t = clk.tick()
        inp = fresh(t, 10.0)
        inp.joint_qd_rad_s[0] = 4.0  # damping target -2 * 4 = -8, bounded to -5
        inp.interaction_t_s = t - 1.0  # STALE_INTERACTION_SENSOR -> DAMPING
        out.append(mon.step(t, inp)[0])
    assert mon.reaction is Reaction.DAMPING
    steps = [abs(b - a) for a, b in zip([10.0, *out[:-1]], out, strict=True)]
    assert max(steps) <= 0.5 + 1e-12
    assert out[-1] == -5.0 and min(out) >= -5.0


def test_zero_torque_wins_over_damping() -> None:
    mon, clk = active_monitor(request=6.0)
    t = clk.tick()
    inp = fresh(t, 6.0)
    inp.joint_q_rad[0] = 3.0  # POSITION_LIMIT (damping)
    mon.step(t, inp)
    assert mon.reaction is Reaction.DAMPING
    t = clk.tick()
    inp = fresh(t, 6.0)
    inp.bus_error = True  # BUS_ERROR (zero torque) appears while in FAULT: latched too
    assert mon.step(t, inp) == (0.0,)
    assert mon.faults == {FaultReason.POSITION_LIMIT, FaultReason.BUS_ERROR}
    assert mon.fault is FaultReason.POSITION_LIMIT and mon.reaction is Reaction.ZERO_TORQUE


def test_timestamps_from_the_future_count_as_stale() -> None:
    mon, clk = active_monitor()
    t = clk.tick()
    inp = fresh(t)
    inp.imu_t_s = t + 1.0
    mon.step(t, inp)
    assert mon.fault is FaultReason.STALE_IMU


def test_missing_optional_input_when_required_is_stale() -> None:
    mon, clk = active_monitor()
    t = clk.tick()
    inp = fresh(t)
    inp.foot_t_s = None
    mon.step(t, inp)
    assert mon.fault is FaultReason.STALE_FOOT


def test_inputs_not_fitted_are_not_checked() -> None:
    cfg = SafetyConfig(interaction_timeout_s=None, imu_timeout_s=None)
    mon = SafetyMonitor(cfg)
    inp = fresh(0.0)
    inp.interaction_t_s, inp.imu_t_s, inp.foot_t_s = -math.inf, None, None
    mon.step(0.0, inp)
    assert mon.active_conditions == frozenset() and mon.enable(0.0)
    for k in range(1, 1100):
        inp.actuator_t_s = k * DT
        inp.torque_request_nm[0] = 3.0
        cmd = mon.step(k * DT, inp)
    assert mon.state is SafetyState.ACTIVE and cmd == (3.0,)
    # the fitted ones still are
    inp.actuator_t_s = 0.0
    mon.step(1.1, inp)
    assert mon.fault is FaultReason.STALE_ACTUATOR


def test_two_joints_and_bad_sizes() -> None:
    cfg = SafetyConfig(tau_max_nm=(30.0, 18.0), tau_rate_max_nm_s=(600.0, 500.0),
                       q_min_rad=(-0.5, -0.15), q_max_rad=(1.5, 2.2),
                       damping_tau_max_nm=(5.0, 5.0))
    mon = SafetyMonitor(cfg, n_joints=2)
    mon.step(0.0, fresh(0.0, n=2))
    mon.enable(0.0)
    for k in range(1, 1200):
        cmd = mon.step(k * DT, fresh(k * DT, request=25.0, n=2))
    assert cmd == (25.0, 18.0)
    bad = fresh(1.2, n=2)
    bad.joint_q_rad = [0.1]  # wrong length: not a torque, a fault
    assert mon.step(1.2, bad) == (0.0, 0.0)
    assert mon.fault is FaultReason.NON_FINITE_INPUT
    with pytest.raises(InputError):
        SafetyMonitor(cfg, n_joints=0)


# ---------------------------------------------------------------- invariants, any inputs
WILD = st.one_of(st.floats(-30, 30), st.sampled_from([math.nan, math.inf, -math.inf, 1e300]))
EVENT = st.sampled_from(["tick", "tick", "tick", "tick", "enable", "stop", "reset", "late",
                         "nan", "back"])


@given(events=st.lists(st.tuples(EVENT, WILD, st.floats(-12, 12), st.floats(-0.3, 2.5)),
                       min_size=1, max_size=400))
def test_command_always_within_torque_and_rate_limits(events) -> None:
    mon = SafetyMonitor(CFG)
    k = 0
    prev = 0.0
    for ev, request, qd, q in events:
        k += 1
        t = k * DT
        if ev == "enable":
            mon.enable(t)
        elif ev == "stop":
            mon.stop(t)
        elif ev == "reset":
            mon.reset(t)
        inp = fresh(t, request)
        inp.joint_qd_rad_s[0] = qd
        inp.joint_q_rad[0] = q
        now = t
        if ev == "late":
            inp.actuator_t_s = t - 0.05
        elif ev == "nan":
            inp.interaction_nm[0] = math.nan
        elif ev == "back":
            now = t - 0.01
        cmd = mon.step(now, inp)[0]
        assert math.isfinite(cmd) and abs(cmd) <= 18.0
        if mon.state is SafetyState.FAULT and mon.reaction is Reaction.ZERO_TORQUE:
            assert cmd == 0.0
        else:
            assert abs(cmd - prev) <= 0.5 + 1e-12
        if mon.state is SafetyState.DISABLED:
            assert abs(cmd) <= abs(prev)
        prev = cmd


# ------------------------------------------------------------------ stuck interaction sensor
def _gait_qd(t: float) -> float:
    """A walking knee's velocity (rad/s): 1.1 s stride, peaks ~4 rad/s, two reversals."""
    w = 2.0 * math.pi / 1.1
    return 0.5 * w * math.sin(w * t) + 0.3 * w * math.cos(2 * w * t)


def _run_stuck(reading: Callable[[float], float], qd: Callable[[float], float],
               seconds: float, cfg: SafetyConfig = CFG) -> tuple[SafetyMonitor, float | None]:
    """ACTIVE monitor fed ``reading(t)`` and ``qd(t)``; the time SENSOR_STUCK latched."""
    mon, clk = active_monitor(cfg=cfg)
    t0 = clk.now
    latched = None
    while clk.now - t0 < seconds:
        t = clk.tick()
        inp = fresh(t)
        inp.interaction_nm[0] = reading(t - t0)
        inp.joint_qd_rad_s[0] = qd(t - t0)
        mon.step(t, inp)
        if latched is None and FaultReason.SENSOR_STUCK in mon.faults:
            latched = t - t0
    return mon, latched


def test_a_reading_frozen_while_the_knee_walks_latches_sensor_stuck() -> None:
    """Frozen at 2.0 s (frames still arriving: fresh times) while the knee walks: latched
    once the knee has moved faster than 0.5 rad/s for 0.2 s in total, i.e. within 0.2-0.3 s
    of the freeze (the slow phases around a reversal add no moving time)."""
    def reading(t: float) -> float:
        return 3.0 * math.sin(7.0 * min(t, 2.0)) + 0.01

    mon, latched = _run_stuck(reading, _gait_qd, 4.0)
    assert latched is not None and 2.2 - 1e-9 <= latched <= 2.3, latched
    assert mon.reaction is Reaction.DAMPING
    assert mon.verdict().limits_nm == CFG.damping_tau_max_nm
    # the cause persists while the reading stays frozen: reset refused ...
    assert not mon.reset(4.0) and FaultReason.SENSOR_STUCK in mon.refused_reasons
    # ... and clears once the reading changes again
    t = 10.0
    inp = fresh(t)
    inp.interaction_nm[0] = 0.5
    inp.joint_qd_rad_s[0] = 3.0
    mon.step(t, inp)
    assert mon.reset(t) and mon.state is SafetyState.DISABLED


def test_a_constant_reading_at_rest_or_creeping_never_latches() -> None:
    """A genuinely constant reading (a wearer standing still; a knee creeping at 0.3 rad/s,
    below the 0.5 rad/s threshold) for 10 s: no SENSOR_STUCK."""
    for qd in (lambda t: 0.0, lambda t: 0.3 * math.sin(t), lambda t: 0.49):
        mon, latched = _run_stuck(lambda t: 1.0, qd, 10.0)
        assert latched is None and mon.state is SafetyState.ACTIVE


def test_a_live_reading_during_gait_never_latches() -> None:
    """A reading that changes (quantised to the profile's 0.01 N·m, so it repeats for a few
    ticks at a time) while the knee walks for 10 s: no SENSOR_STUCK."""
    mon, latched = _run_stuck(lambda t: round(3.0 * math.sin(7.0 * t), 2), _gait_qd, 10.0)
    assert latched is None and mon.state is SafetyState.ACTIVE


def test_the_stuck_check_can_be_turned_off() -> None:
    off = SafetyConfig(foot_timeout_s=0.05, interaction_stuck_s=None)
    mon, latched = _run_stuck(lambda t: 1.0, _gait_qd, 2.0, off)
    assert latched is None and mon.state is SafetyState.ACTIVE
    no_sensor = SafetyConfig(interaction_timeout_s=None)
    assert not SafetyMonitor(no_sensor).interaction_stuck(1.0, [1.0], [5.0])


@pytest.mark.parametrize("bad", [{"interaction_stuck_s": 0.0}, {"interaction_stuck_s": -1.0},
                                 {"interaction_stuck_s": math.nan},
                                 {"stuck_joint_speed_rad_s": 0.0},
                                 {"stuck_joint_speed_rad_s": math.inf}])
def test_stuck_settings_are_checked(bad: dict[str, float]) -> None:
    with pytest.raises(InputError) as err:
        SafetyConfig(**bad)  # type: ignore[arg-type]
    assert err.value.key == next(iter(bad))


def test_a_joint_that_never_read_non_zero_has_no_sensor_but_a_later_zero_freeze_counts() -> None:
    """Two joints: the hip's reading is always exactly 0 (no sensor there), the knee's is live
    and then freezes at 0.0: only the knee's freeze latches, and only once it moved 0.2 s."""
    cfg = SafetyConfig(q_min_rad=(-0.8, -0.15), q_max_rad=(1.5, 2.2), tau_max_nm=(30.0, 18.0),
                       tau_rate_max_nm_s=(600.0, 500.0), foot_timeout_s=0.05)
    mon = SafetyMonitor(cfg, 2)
    t = 0.0
    for k in range(1500):
        t = k * DT
        inp = fresh(t, n=2)
        inp.joint_qd_rad_s[:] = [_gait_qd(t), _gait_qd(t + 0.3)]
        inp.interaction_nm[:] = [0.0, 2.0 * math.sin(7 * t) if t < 1.0 else 0.0]
        mon.step(t, inp)
        if k == 0:
            assert mon.enable(t)
        if t < 1.15:
            assert FaultReason.SENSOR_STUCK not in mon.active_conditions, t
    assert mon.faults == {FaultReason.SENSOR_STUCK}
