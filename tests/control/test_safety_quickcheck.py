"""The safety monitor's one-pass check (``SafetyMonitor._all_clear``) against its full check
(``_all_conditions``): "all clear" only when the full check finds no condition at all, for
any input (NaN, inf, absurd magnitudes, None times, wrong sizes, flags, a clock going back),
one and two joints, with and without the optional sensors' timeouts."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.config import SafetyConfig
from exo_codmp.safety import SafetyInputs, SafetyMonitor

_NUM = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0.0, 0.5]),
                 st.floats(-3.0, 3.0), st.floats(-50.0, 50.0))
_TIME = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 0.99, 1.01, 0.98]),
                  st.floats(0.9, 1.1))  # now is 1.0: fresh within ±10 ms, stale beyond
CONFIGS = [SafetyConfig(), SafetyConfig(foot_timeout_s=0.05),
           SafetyConfig(interaction_timeout_s=None, imu_timeout_s=None),
           SafetyConfig(q_min_rad=(-0.8, -0.15), q_max_rad=(1.5, 2.2), tau_max_nm=(30.0, 18.0),
                        tau_rate_max_nm_s=(600.0, 500.0))]


FIELDS = ("joint_q_rad", "joint_qd_rad_s", "interaction_nm", "torque_request_nm", "other",
          "actuator_t_s", "interaction_t_s", "imu_t_s", "foot_t_s", "actuator_temperature_c",
          "actuator_error", "bus_error", "deadline_missed", "operator_stop", "solver_ok",
          "now", "last_now", "size")


@pytest.mark.parametrize("cfg_i", range(len(CONFIGS)))
@settings(max_examples=300)
@given(data=st.data(), changes=st.lists(st.sampled_from(FIELDS), max_size=3))
def test_quick_check_only_clears_what_the_full_check_clears(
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
    quick, full = SafetyMonitor(cfg, n), SafetyMonitor(cfg, n)
    quick._last_now = full._last_now = last_now
    try:
        clear = quick._all_clear(now, inp)
    except (TypeError, ValueError, ArithmeticError):
        clear = False
    found = full._all_conditions(now, inp)
    if clear:  # the quick check may refuse more (e.g. one deadline miss, an overflow)
        assert found == set(), found
    assert clear or changes  # the valid tick is cleared
    # the public path gives the full check's answer either way
    assert quick._conditions(now, inp) == found


def test_quick_check_clears_the_nominal_tick() -> None:
    mon = SafetyMonitor(SafetyConfig(foot_timeout_s=0.05))
    inp = SafetyInputs(joint_q_rad=[0.5], joint_qd_rad_s=[1.0], interaction_nm=[2.0],
                       torque_request_nm=[3.0], other=[0.1, 0.2, 0.3], actuator_t_s=1.0,
                       interaction_t_s=0.999, imu_t_s=0.995, foot_t_s=0.99)
    assert mon._all_clear(1.0, inp)
    assert mon._all_conditions(1.0, inp) == set()
