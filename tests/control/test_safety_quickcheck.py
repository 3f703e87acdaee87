"""The safety monitor's one-pass check (``SafetyMonitor.step`` -> ``active_conditions``)
against an independent oracle written from the documented rules, condition by condition with
no sum trick (``reference_conditions`` below), for any input (NaN, inf, absurd magnitudes,
None times, wrong sizes, flags, a clock going back), one and two joints, with and without the
optional sensors' timeouts."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.config import SafetyConfig
from exo_codmp.safety import FaultReason, SafetyInputs, SafetyMonitor

_NUM = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, 0.5]),
                 st.floats(-3.0, 3.0), st.floats(-50.0, 50.0))
_TIME = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 0.99, 1.01, 0.98]),
                  st.floats(0.9, 1.1))  # now is 1.0: fresh within ±10 ms, stale beyond
CONFIGS = [SafetyConfig(), SafetyConfig(foot_timeout_s=0.05),
           SafetyConfig(interaction_timeout_s=None, imu_timeout_s=None),
           SafetyConfig(q_min_rad=(-0.8, -0.15), q_max_rad=(1.5, 2.2), tau_max_nm=(30.0, 18.0),
                        tau_rate_max_nm_s=(600.0, 500.0))]


def reference_conditions(c: SafetyConfig, n: int, now: float, last_now: float,
                         inp: SafetyInputs) -> set[FaultReason]:
    """Every condition docs/safety.md names for one tick of a monitor that has seen no
    deadline miss or solver failure before: each judged on its own, term by term."""
    isf = math.isfinite
    if not isf(now) or now < last_now:
        return {FaultReason.CLOCK_ERROR}
    q, qd, ti, req = inp.joint_q_rad, inp.joint_qd_rad_s, inp.interaction_nm, inp.torque_request_nm
    if not (len(q) == n and len(qd) == n and len(ti) == n and len(req) == n):
        return {FaultReason.NON_FINITE_INPUT}
    found: set[FaultReason] = set()
    values = [*q, *qd, *ti, *req, *inp.other, inp.actuator_t_s, inp.actuator_temperature_c]
    if c.interaction_timeout_s is not None:
        values.append(inp.interaction_t_s)
    for t, to in ((inp.imu_t_s, c.imu_timeout_s), (inp.foot_t_s, c.foot_timeout_s)):
        if to is not None and t is not None:
            values.append(t)
    if not all(isf(v) for v in values):
        found.add(FaultReason.NON_FINITE_INPUT)
    if not abs(now - inp.actuator_t_s) <= c.actuator_timeout_s:
        found.add(FaultReason.STALE_ACTUATOR)
    to = c.interaction_timeout_s
    if to is not None and not abs(now - inp.interaction_t_s) <= to:
        found.add(FaultReason.STALE_INTERACTION_SENSOR)
    for t, to, reason in ((inp.imu_t_s, c.imu_timeout_s, FaultReason.STALE_IMU),
                          (inp.foot_t_s, c.foot_timeout_s, FaultReason.STALE_FOOT)):
        if to is not None and (t is None or not abs(now - t) <= to):
            found.add(reason)
    pj = c.per_joint
    for i in range(n):
        if not pj("q_min_rad", n)[i] <= q[i] <= pj("q_max_rad", n)[i]:
            found.add(FaultReason.POSITION_LIMIT)
        if not abs(qd[i]) <= pj("qd_max_rad_s", n)[i]:
            found.add(FaultReason.VELOCITY_LIMIT)
        if not abs(ti[i]) <= pj("interaction_max_nm", n)[i]:
            found.add(FaultReason.INTERACTION_TORQUE_LIMIT)
    if not inp.actuator_temperature_c <= c.temperature_max_c:
        found.add(FaultReason.OVER_TEMPERATURE)
    for flag, reason in ((inp.actuator_error, FaultReason.ACTUATOR_ERROR),
                         (inp.bus_error, FaultReason.BUS_ERROR),
                         (inp.operator_stop, FaultReason.OPERATOR_STOP),
                         (inp.deadline_missed and c.max_deadline_misses <= 1,
                          FaultReason.DEADLINE_MISS),
                         (not inp.solver_ok and c.max_solver_failures <= 1,
                          FaultReason.SOLVER_FAILURE_STREAK)):
        if flag:
            found.add(reason)
    return found


FIELDS = ("joint_q_rad", "joint_qd_rad_s", "interaction_nm", "torque_request_nm", "other",
          "actuator_t_s", "interaction_t_s", "imu_t_s", "foot_t_s", "actuator_temperature_c",
          "actuator_error", "bus_error", "deadline_missed", "operator_stop", "solver_ok",
          "now", "last_now", "size")


@pytest.mark.parametrize("cfg_i", range(len(CONFIGS)))
@settings(max_examples=300)
@given(data=st.data(), changes=st.lists(st.sampled_from(FIELDS), max_size=3))
def test_conditions_are_the_documented_rules(
        cfg_i: int, data: st.DataObject, changes: list[str]) -> None:
    cfg = CONFIGS[cfg_i]
    n = len(cfg.tau_max_nm)
    # a valid tick, then up to three fields changed to anything (often still valid)
    vals: dict[str, object] = {
        "joint_q_rad": [0.5] * n, "joint_qd_rad_s": [1.0] * n, "interaction_nm": [2.0] * n,
        "torque_request_nm": [3.0] * n, "other": [0.1, 0.2], "actuator_t_s": 1.0,
        "interaction_t_s": 0.999, "imu_t_s": 0.995, "foot_t_s": 0.99,
        "actuator_temperature_c": 30.0, "actuator_error": False, "bus_error": False,
        "deadline_missed": False, "operator_stop": False, "solver_ok": True}
    now, last_now = 1.0, 0.5
    valid = dict(vals)
    for name in changes:
        if name in ("joint_q_rad", "joint_qd_rad_s", "interaction_nm", "torque_request_nm",
                    "other"):
            v = list(vals[name])  # type: ignore[call-overload]
            if v:
                v[data.draw(st.integers(0, len(v) - 1))] = data.draw(_NUM)
            vals[name] = v
        elif name == "size":
            key = data.draw(st.sampled_from(["joint_q_rad", "joint_qd_rad_s", "interaction_nm",
                                             "torque_request_nm"]))
            vals[key] = [0.5] * data.draw(st.sampled_from([0, n - 1, n + 1]))
        elif name.endswith("_t_s"):
            vals[name] = data.draw(st.one_of(_TIME, st.none()) if name in (
                "imu_t_s", "foot_t_s") else _TIME)
        elif name == "actuator_temperature_c":
            vals[name] = data.draw(st.one_of(_NUM, st.floats(20.0, 100.0)))
        elif name == "now":
            now = data.draw(st.one_of(st.sampled_from([math.nan, math.inf, 0.4]), _TIME))
        elif name == "last_now":
            last_now = data.draw(st.sampled_from([-math.inf, 1.0, 1.0 + 1e-9, 2.0]))
        else:
            vals[name] = not vals[name]
    inp = SafetyInputs(n_joints=n, **vals)  # type: ignore[arg-type]
    mon = SafetyMonitor(cfg, n)
    if last_now > -math.inf:  # a valid tick at last_now sets the monitor's clock
        mon.step(last_now, SafetyInputs(n_joints=n, **{**valid, "actuator_t_s": last_now,
                                                       "interaction_t_s": last_now,
                                                       "imu_t_s": last_now,
                                                       "foot_t_s": last_now}))
        assert mon.active_conditions == frozenset()
    mon.step(now, inp)
    assert mon.active_conditions == reference_conditions(cfg, n, now, last_now, inp)
    assert changes or mon.active_conditions == frozenset()  # the valid tick is clear


def test_the_nominal_tick_is_clear() -> None:
    cfg = SafetyConfig(foot_timeout_s=0.05)
    mon = SafetyMonitor(cfg)
    inp = SafetyInputs(joint_q_rad=[0.5], joint_qd_rad_s=[1.0], interaction_nm=[2.0],
                       torque_request_nm=[3.0], other=[0.1, 0.2, 0.3], actuator_t_s=1.0,
                       interaction_t_s=0.999, imu_t_s=0.995, foot_t_s=0.99)
    mon.step(1.0, inp)
    assert mon.active_conditions == frozenset()
    assert reference_conditions(cfg, 1, 1.0, -math.inf, inp) == set()
