"""Start-up without spurious faults: each device's first frame delayed by 0-200 ms.

The bench's ``device_silent`` fault keeps everything a device sends off the bus on
``[0, delay)``: its first frame arrives at ``delay`` (the actuator's first reply comes with the
first command it gets after that). Lockstep over the in-process transport: simulated time, no
sleeps. The oracle is the scenario itself (when each device's silence ends), not the
controller: torque only after the last device's first frame, no latched fault, ACTIVE after
the soft start; and past ``enable.timeout_s`` an enable failure that names the silent device.
"""

from __future__ import annotations

import numpy as np
import pytest

from exo_codmp.cli.exit_codes import ExitCode
from sim_bench import load_scenario
from sim_bench.faults import FaultSpec
from sim_bench.orchestrate import run_bench
from sim_bench.scoring import bench_exit

DEVICES = ("actuator", "interaction", "imu", "foot")
DT = 1e-3


def _delays(seed: int) -> dict[str, float]:
    """Seeded delays in [0, 200] ms on the 1 ms grid, per device."""
    rng = np.random.default_rng(seed)
    return {d: float(rng.integers(0, 201)) * DT for d in DEVICES}


#: the corners (all at once, none, each device alone at the maximum) and seeded draws
CASES = ([{d: 0.2 for d in DEVICES}, {d: 0.0 for d in DEVICES}]
         + [{d: (0.2 if d == one else 0.0) for d in DEVICES} for one in DEVICES]
         + [_delays(seed) for seed in range(4)])


def _run(delays: dict[str, float], duration_s: float = 1.5):  # type: ignore[no-untyped-def]
    faults = tuple(FaultSpec("device_silent", 0.0, d, {"target": dev})
                   for dev, d in delays.items() if d > 0.0)
    sc = load_scenario("nominal").with_changes(duration_s=duration_s, faults=faults)
    return sc, run_bench(sc, bus="lockstep", twin=False)


@pytest.mark.parametrize("delays", CASES, ids=lambda d: "-".join(
    f"{k[:3]}{round(v * 1e3)}" for k, v in d.items()))
def test_delayed_first_frames_give_no_fault_and_no_early_torque(
        delays: dict[str, float]) -> None:
    sc, res = _run(delays)
    s, a = res.summary, res.arrays
    assert s["faults_detected"] == [], s["faults_detected"]
    assert s["enable_failed"] is None
    t = a["time_s"]
    tau = a["tau_cmd_nm"]
    state = a["safety_state"]
    last_first_frame = max(delays.values())
    moving = np.nonzero(np.abs(tau) > 0.0)[0]
    assert moving.size, "the controller never produced torque"
    # torque and the enable only once every device has sent its first frame
    assert t[moving[0]] >= last_first_frame
    enabling = np.nonzero(state >= 1)[0]
    assert t[enabling[0]] >= last_first_frame
    assert not np.any(state == 4)  # never FAULT
    # and not much later: every device streams at >= 100 Hz, so ready within 15 ms of the last
    # first frame (the actuator answers the first command after its silence)
    assert s["startup"]["ready_after_s"] <= last_first_frame + 0.015
    # ACTIVE once the 1 s soft start is over (the recording goes on through the stop sequence)
    assert state[np.searchsorted(t, last_first_frame + 1.05)] == 2
    assert bench_exit(sc, s)[0] in (ExitCode.OK, ExitCode.CHECK_FAILED)  # no fault, enabled


@pytest.mark.parametrize("device", DEVICES)
def test_a_device_silent_past_the_enable_timeout_fails_the_enable_by_name(device: str) -> None:
    sc, res = _run({device: 0.8}, duration_s=1.0)
    s, a = res.summary, res.arrays
    assert s["faults_detected"] == []  # not ready is not a fault
    why = s["enable_failed"]
    name = {"actuator": "actuator ak80-9_mit_v2", "interaction": "interaction sensor",
            "imu": "imu sensor", "foot": "foot sensor"}[device]
    assert why is not None and name in why and "enable.timeout_s = 0.5 s" in why, why
    others = [d for d in DEVICES if d != device]
    assert not any(f"{d} sensor" in why for d in others if d != "actuator")
    assert float(np.max(np.abs(a["tau_cmd_nm"]))) == 0.0
    assert not np.any(a["safety_state"] >= 1)
    code, detail = bench_exit(sc, s)
    assert code == ExitCode.ENABLE_FAILED and name in detail


def test_data_that_was_fresh_and_went_stale_still_latches() -> None:
    """The control case: a silence AFTER the start is a stale input, latched as before."""
    faults = (FaultSpec("device_silent", 1.2, 1.3, {"target": "interaction"}),)
    sc = load_scenario("nominal").with_changes(duration_s=1.5, faults=faults)
    s = run_bench(sc, bus="lockstep", twin=False).summary
    reasons = {f["reason"] for f in s["faults_detected"]}
    assert reasons == {"stale_interaction_sensor"}
    t = [f["t_s"] for f in s["faults_detected"]]
    assert 1.2 + 0.005 <= min(t) <= 1.2 + 0.015  # interaction_timeout_s = 10 ms
    assert bench_exit(sc, s)[0] == ExitCode.FAULT_LATCHED
