"""The controller against the virtual bench, lockstep (short versions of issue 7's scenarios).

The full-length acceptance figures (60 s nominal, every scenario) come from
``benchmarks/acceptance.py``; these runs check the same mechanisms in a few seconds each.
"""

from __future__ import annotations

import json
import math

import can
import numpy as np
import pytest

from exo_codmp.cli import main
from exo_codmp.hw import load_actuator_profile
from exo_codmp.hw.codec import MotorCommand, parse_command
from sim_bench import load_scenario
from sim_bench.faults import FaultSpec
from sim_bench.orchestrate import run_bench

pytestmark = pytest.mark.slow

ISSUE_KEYS = {
    "scenario", "duration_s", "tracking_rmse_deg", "interaction_torque_rms_per_cycle_nm",
    "torque_limit_nm", "max_abs_torque_nm", "torque_limit_violations", "ticks",
    "deadline_misses", "tick_latency_us", "realtime_factor", "faults_injected",
    "faults_detected", "safe_stop_latency_ms", "frames_sent", "frames_received",
    "frames_lost", "final_state",
}


def _nominal(duration_s: float, **changes):  # type: ignore[no-untyped-def]
    return load_scenario("nominal").with_changes(duration_s=duration_s, **changes)


def test_bench_json_has_the_issue_keys_and_tracks(capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["bench", "nominal", "--duration", "3", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert ISSUE_KEYS <= set(out)
    assert set(out["tick_latency_us"]) == {"median", "p99", "max"}
    assert out["scenario"] == "nominal" and out["duration_s"] == 3.0
    assert out["ticks"] == 3000
    assert out["final_state"] == "active"  # soft start (1 s ramp) done
    assert out["tracking_rmse_deg"] < 2.0
    assert out["torque_limit_violations"] == 0
    assert 0 < out["max_abs_torque_nm"] <= out["torque_limit_nm"]
    assert out["faults_detected"] == [] and out["safe_stop_latency_ms"] is None
    assert out["frames_received"] > 2 * out["ticks"]  # reply + interaction + foot/imu
    assert len(out["interaction_torque_rms_per_cycle_nm"]) >= 2
    # only the expectations a 3 s run can meet are judged (the 60 s ones are n/a); the
    # lockstep realtime-factor target may fail on a loaded machine: check failed, 5
    assert rc in (0, 5)


def test_the_realtime_factor_is_judged_on_lockstep_only() -> None:
    """The >= 10 target is for the lockstep transport run as fast as possible: on python-can's
    virtual bus the factor is reported, not judged (its deep copies are not the controller)."""
    on_virtual = run_bench(_nominal(0.5), twin=False, bus="virtual").summary
    on_lockstep = run_bench(_nominal(0.5), twin=False, bus="lockstep").summary
    cv, cl = (s["checks"]["realtime_factor_min"] for s in (on_virtual, on_lockstep))
    assert cv["pass"] is None and cv["value"] == on_virtual["realtime_factor"] > 0
    assert cl["pass"] is (on_lockstep["realtime_factor"] >= cl["limit"])
    assert isinstance(on_lockstep["compiled_core"], bool)


def test_lockstep_runs_are_identical_for_a_seed() -> None:
    a = run_bench(_nominal(1.5)).arrays
    b = run_bench(_nominal(1.5)).arrays
    for k in ("knee_p1_deg", "knee_ref_deg", "tau_cmd_nm", "truth_interaction_nm"):
        np.testing.assert_array_equal(a[k], b[k])


def test_every_command_frame_is_pure_torque_inside_the_limit(tmp_path) -> None:  # type: ignore[no-untyped-def]
    log = tmp_path / "traffic.asc"
    s = run_bench(_nominal(2.0), can_log=str(log)).summary
    prof = load_actuator_profile(load_scenario("nominal").devices.actuator)
    n_cmd = 0
    with can.LogReader(str(log)) as reader:
        for msg in reader:
            if msg.is_error_frame or msg.arbitration_id != prof.command_id_base + 1:
                continue
            cmd = parse_command(prof, msg.arbitration_id, bytes(msg.data))
            if isinstance(cmd, MotorCommand):
                n_cmd += 1
                assert cmd.kp == 0.0 and cmd.kd == 0.0
                assert abs(cmd.tau_ff_nm) <= s["torque_limit_nm"]
    assert n_cmd >= 1900


def test_bus_silence_stops_safely_and_stays_latched() -> None:
    sc = _nominal(3.0, faults=(FaultSpec("bus_silence", 2.0, 2.1),))
    s = run_bench(sc).summary
    reasons = {f["reason"] for f in s["faults_detected"]}
    assert "stale_actuator" in reasons
    assert s["safe_stop_latency_ms"] is not None and s["safe_stop_latency_ms"] <= 25.0
    assert s["final_state"] == "fault"  # no automatic recovery from a silent bus
    assert s["frames_lost"] > 0 and s["torque_limit_violations"] == 0


def test_actuator_reboot_is_detected_and_re_enabled() -> None:
    sc = _nominal(4.5, faults=(FaultSpec("actuator_reboot", 2.0, 2.3),))
    r = run_bench(sc)
    s = r.summary
    assert [f["reason"] for f in s["faults_detected"]][:1] == ["stale_actuator"]
    assert s["reenables"] == 1 and s["final_state"] in ("enabling", "active")
    st = r.arrays["safety_state"]
    t = r.arrays["time_s"]
    assert np.all(r.arrays["tau_cmd_nm"][(st == 4)] == 0.0)  # zero torque while faulted
    assert t[np.nonzero(st == 4)[0][0]] < 2.02  # 10 ms actuator timeout after 2.0 s


def test_sensor_nan_faults_with_zero_torque() -> None:
    sc = _nominal(3.0, faults=(FaultSpec("sensor_nan", 2.0, 2.2,
                                         {"sensor": "interaction", "signal": "torque_nm"}),))
    r = run_bench(sc)
    s = r.summary
    first = s["faults_detected"][0]
    assert first["reason"] == "non_finite_input" and 2.0 <= first["t_s"] <= 2.003
    assert s["zero_torque_after_fault"] is True and s["final_state"] == "fault"


@pytest.mark.parametrize("counter", ["running", "frozen"])
def test_a_stuck_interaction_sensor_latches_sensor_stuck_with_damping(counter: str) -> None:
    """Issue 13: frames keep arriving, the value is frozen for 1 s while the wearer walks:
    SENSOR_STUCK within 0.4 s, the DAMPING reaction inside its limit, no violation."""
    sc = _nominal(4.5, faults=(FaultSpec("sensor_stuck", 3.0, 4.0,
                                         {"sensor": "interaction", "counter": counter}),))
    s = run_bench(sc).summary
    assert [f["reason"] for f in s["faults_detected"]] == ["sensor_stuck"]
    assert s["detect_latency_ms"] is not None and 200.0 <= s["detect_latency_ms"] <= 400.0
    assert s["reaction_within_limit"] is True and s["reaction_max_abs_torque_nm"] <= 5.0
    assert s["torque_limit_violations"] == 0 and s["final_state"] == "fault"


def test_a_stuck_sensor_while_standing_still_is_not_a_fault() -> None:
    """The control case: the same fault while the wearer stands still (the standing
    scenario, walking then standing from 10 s): a constant reading at rest is what a healthy
    sensor shows too, so nothing latches, and the rest of the run is unchanged."""
    base = load_scenario("standing").with_changes(duration_s=14.0)
    sc = base.with_changes(faults=(*base.faults, FaultSpec(
        "sensor_stuck", 12.0, 13.5, {"sensor": "interaction", "counter": "running"})))
    s = run_bench(sc).summary
    assert "sensor_stuck" not in {f["reason"] for f in s["faults_detected"]}
    assert s["final_state"] == "active" and s["torque_limit_violations"] == 0


def test_frame_loss_keeps_running_and_counts() -> None:
    sc = _nominal(3.0, faults=(FaultSpec("frame_loss", 1.5, 3.0,
                                         {"percent": 10.0, "direction": "both"}),))
    s = run_bench(sc).summary
    assert s["frames_lost"] > 100 and s["torque_limit_violations"] == 0
    assert s["final_state"] == "active" and s["faults_detected"] == []


def test_sensor_spike_moves_next_cycle_reference_less_than_1_deg() -> None:
    sc = _nominal(4.5, faults=(FaultSpec("sensor_spike", 2.5, 2.505, {
        "sensor": "interaction", "signal": "torque_nm", "magnitude": 40.0}),))
    s = run_bench(sc).summary
    assert s["reference_shift_deg"] is not None
    assert 0.0 <= s["reference_shift_deg"] <= 1.0
    assert s["faults_detected"] == [] and s["torque_limit_violations"] == 0


def test_bad_bench_arguments_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "no-such-scenario"]) == 2
    assert main(["bench", "nominal", "--duration", "-1"]) == 2
    assert main(["bench", "nominal", "--bus", "carrier-pigeon"]) == 2
    err = capsys.readouterr().err
    assert err.count("exo-codmp: error:") == 3 and "Traceback" not in err
    assert math.isfinite(1.0)


@pytest.mark.netns
def test_bench_over_udp_multicast_runs_two_processes(capsys: pytest.CaptureFixture[str]) -> None:
    from sim_bench.netns import netns_available

    ok, why = netns_available()
    if not ok:
        pytest.skip(f"no private network namespace: {why}")
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "exo_codmp", "bench", "nominal", "--bus",
                           "udp_multicast", "--duration", "3", "--json"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert ISSUE_KEYS <= set(out) and out["bus"] == "udp_multicast"
    # Real time on a shared 2-core machine: late periods are skipped, not queued, so the tick
    # count depends on load. This checks function (it ran, stayed in limits, stopped); the
    # timing figures are measured by benchmarks/realtime_udp.py.
    assert out["ticks"] > 1000 and out["torque_limit_violations"] == 0
    assert out["frames_received"] > 2 * out["ticks"]
    assert out["stopped"]["exit_motor_mode_acknowledged"] is True


def test_bench_over_socketcan_when_a_vcan_is_named() -> None:
    import os

    ch = os.environ.get("EXO_CAN_TEST_CHANNEL")
    if not ch:
        pytest.skip("EXO_CAN_TEST_CHANNEL does not name a live vcan interface")
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-m", "exo_codmp", "bench", "nominal", "--bus",
                           f"socketcan:{ch}", "--duration", "3", "--json"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["ticks"] > 2500 and out["torque_limit_violations"] == 0
