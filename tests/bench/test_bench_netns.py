"""Cross-process transport: bench and controller in two processes over udp_multicast, inside
a private network namespace (never on the host's network)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from exo_codmp.hw.bus import in_private_netns
from sim_bench.netns import netns_available, run_in_netns
from sim_bench.transports import TransportError, open_bench_bus

PEER = Path(__file__).with_name("bench_netns_peer.py")


def test_udp_multicast_is_refused_outside_a_private_namespace(monkeypatch: pytest.MonkeyPatch
                                                              ) -> None:
    if in_private_netns():
        pytest.skip("this machine has no interface but loopback: udp_multicast is allowed")
    with pytest.raises(TransportError, match="private network namespace"):
        open_bench_bus("udp_multicast", "239.74.163.2")


def test_cli_refuses_udp_multicast_with_one_line_and_exit_2() -> None:
    if in_private_netns():
        pytest.skip("this machine has no interface but loopback: udp_multicast is allowed")
    proc = subprocess.run([sys.executable, "-m", "exo_codmp", "sim", "actuator", "--profile",
                           "ak80-9_mit_v2", "--interface", "udp_multicast", "--channel",
                           "239.74.163.2"], capture_output=True, text=True,
                          timeout=60, check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "private network namespace" in lines[0]


def _peer(mode: str) -> dict:
    ok, why = netns_available()
    if not ok:
        pytest.skip(f"private network namespaces unavailable here: {why}")
    proc = run_in_netns([sys.executable, str(PEER), mode], timeout=180)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.netns
@pytest.mark.slow
def test_emulated_actuator_across_processes() -> None:
    out = _peer("actuator")
    assert out["answered"], out
    assert out["replies"] >= 270, out  # a few may be late on a loaded machine
    assert out["last_torque_nm"] == pytest.approx(2.0, abs=0.05)
    # the peer is stopped with SIGTERM (terminate()): a clean stop on SIGTERM is 143
    # (docs/runtime.md, "Exit status"); 0 if it reached its --duration first
    assert out["peer_rc"] in (0, 143), out


@pytest.mark.netns
@pytest.mark.slow
def test_whole_bench_across_processes() -> None:
    out = _peer("leg")
    assert out["answered"], out
    assert out["replies"] >= 200, out
    assert out["interaction_id"] in out["sensor_ids"], out
    assert out["last_torque_nm"] == pytest.approx(2.0, abs=0.1)


@pytest.mark.netns
@pytest.mark.slow
def test_bench_over_udp_multicast_prints_the_same_summary_checks_and_progress() -> None:
    """``exo-codmp bench --bus udp_multicast`` (two processes, real time) prints the summary
    header, one verdict line per expectation as every bus does, not-judged where a 3 s run
    cannot compute a metric, and a progress line per second on stderr (never on stdout)."""
    ok, why = netns_available()
    if not ok:
        pytest.skip(f"private network namespaces unavailable here: {why}")
    proc = subprocess.run([sys.executable, "-m", "exo_codmp", "bench", "nominal", "--bus",
                           "udp_multicast", "--duration", "3"], capture_output=True, text=True,
                          timeout=180, check=False)
    # 5: a loaded machine missed a check; 4 only for a stall of the machine (every device
    # stale at once), which the summary must still report in the same form
    stalled = proc.returncode == 4 and "fault latched" in proc.stderr and all(
        r.startswith("stale_") for r in re.findall(r"(\w+) at [0-9.]+ s", proc.stderr))
    assert proc.returncode in (0, 5) or stalled, proc.stderr[-2000:]
    out = proc.stdout.splitlines()
    assert out[0] == "bench nominal over udp_multicast"
    verdicts = {ln.split("]")[1].split(":")[0].strip(): ln.split("]")[0].strip(" [")
                for ln in out if ln.lstrip().startswith("[")}
    assert set(verdicts) == {"tracking_rmse_deg_max", "interaction_rms_last5_over_first5_max",
                             "torque_limit_violations_max", "realtime_factor_min"}
    assert verdicts["interaction_rms_last5_over_first5_max"] == "----"  # 3 s: < 10 cycles
    assert verdicts["realtime_factor_min"] == "----"  # judged on lockstep only
    progress = [ln for ln in proc.stderr.splitlines()
                if ln.startswith("bench nominal over udp_multicast (two processes): ")]
    assert progress, proc.stderr[-2000:]
    assert not any(ln.startswith("bench nominal over udp_multicast (") for ln in out)
