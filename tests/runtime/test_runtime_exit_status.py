"""Exit status that tells the truth: one real run per status (``exo_codmp.cli.exit_codes``).

Each test runs the real command (``main([...])`` in this process, a real bus, the bench as the
devices) and checks the status and that the last line printed names the reason.
"""

from __future__ import annotations

import os
import signal
import textwrap
import threading
from pathlib import Path

import pytest

from exo_codmp.cli import main
from exo_codmp.cli.exit_codes import ExitCode, session_exit
from exo_codmp.runtime.clock import MonotonicClock
from sim_bench import Bench, load_scenario
from sim_bench.bench_config import default_model_path
from sim_bench.faults import FaultSpec


def _last_line(text: str) -> str:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def test_the_table_is_distinct_and_keeps_the_conventions() -> None:
    codes = [int(c) for c in ExitCode]
    assert len(set(codes)) == len(codes)
    assert ExitCode.OK == 0 and ExitCode.USAGE == 2
    assert ExitCode.INTERRUPTED_SIGINT == 128 + signal.SIGINT == 130
    assert ExitCode.INTERRUPTED_SIGTERM == 128 + signal.SIGTERM == 143
    # precedence: enable failed, fault, check, signal, ok
    assert session_exit(stop_reason="signal SIGINT", enable_failed="x", faults=[("a", 1.0)],
                        checks_failed=["c"])[0] == ExitCode.ENABLE_FAILED
    assert session_exit(stop_reason="signal SIGINT", faults=[("a", 1.0)],
                        checks_failed=["c"])[0] == ExitCode.FAULT_LATCHED
    assert session_exit(stop_reason="signal SIGTERM",
                        checks_failed=["c"])[0] == ExitCode.CHECK_FAILED
    assert session_exit(stop_reason="signal SIGTERM")[0] == ExitCode.INTERRUPTED_SIGTERM
    assert session_exit(stop_reason="duration")[0] == ExitCode.OK
    code, detail = session_exit(stop_reason="duration", faults=[("stale_actuator", 10.044)],
                                t0_s=10.0)
    assert code == ExitCode.FAULT_LATCHED and detail == "stale_actuator at 0.044 s"


def _run_config(tmp_path: Path, channel: str) -> Path:
    p = tmp_path / "exo.toml"
    p.write_text(textwrap.dedent(f"""
        rate_hz = 1000.0
        realtime = false
        [bus]
        interface = "virtual"
        channel = "{channel}"
        [actuator]
        firmware_timeout_s = 0.025
        [reference]
        generator = "codmp"
        model = "{default_model_path()}"
        [reference.options]
        ilc_L = 0.5
        [controller]
        solver = "closed_form"
        [safety]
        interaction_max_nm = 60.0
        """))
    return p


class _Devices:
    """The bench's devices in real time in a thread (the controller runs in the main thread).

    ``signal_at_s``: send this process ``signum`` once the bench's own time passes it (what
    an operator's Ctrl-C or a supervisor's SIGTERM does)."""

    def __init__(self, channel: str, duration_s: float, faults: tuple[FaultSpec, ...] = (),
                 signum: int | None = None, signal_at_s: float = 0.0) -> None:
        sc = load_scenario("nominal").with_changes(duration_s=duration_s, faults=faults)
        self.bench = Bench(sc, channel=channel, lockstep=False)
        self.signum = signum
        self.signal_at_s = signal_at_s
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)

    def _serve(self) -> None:
        clock = MonotonicClock()
        b = self.bench
        t0 = clock.now()
        n = round(b.scenario.duration_s / b.dt_s)
        sent = False
        for k in range(n):
            if self.stop.is_set():
                return
            clock.sleep_until(t0 + k * b.dt_s)
            b.step()
            if self.signum is not None and not sent and b.t_s >= self.signal_at_s:
                sent = True
                os.kill(os.getpid(), self.signum)

    def __enter__(self) -> Bench:
        self.thread.start()
        return self.bench

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self.thread.join(timeout=30)
        self.bench.close()


@pytest.mark.slow
def test_run_with_nothing_answering_exits_enable_failed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", "--config", str(_run_config(tmp_path, "exit_nothing")),
               "--duration", "2"])
    last = _last_line(capsys.readouterr().err)
    assert rc == ExitCode.ENABLE_FAILED == 3, last
    assert last.startswith("exo-codmp run: stopped: enable failed (not ready within "
                           "enable.timeout_s = 0.5 s"), last
    for device in ("actuator ak80-9_mit_v2 (id 1)", "interaction sensor interaction_torque",
                   "imu sensor thigh_imu", "foot sensor foot_insole"):
        assert device in last
    assert last.endswith("[exit 3]")


@pytest.mark.slow
def test_run_with_a_fault_injected_mid_run_exits_fault_latched(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    faults = (FaultSpec("actuator_error", 0.8, 10.0, {"code": 1}),)
    with _Devices("exit_fault", 4.0, faults):
        rc = main(["run", "--config", str(_run_config(tmp_path, "exit_fault")),
                   "--duration", "1.6"])
    last = _last_line(capsys.readouterr().err)
    assert rc == ExitCode.FAULT_LATCHED == 4, last
    assert last.startswith("exo-codmp run: stopped: fault latched (actuator_error at "), last
    assert last.endswith("[exit 4]")


@pytest.mark.slow
def test_a_clean_run_exits_0(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with _Devices("exit_clean", 4.0):
        rc = main(["run", "--config", str(_run_config(tmp_path, "exit_clean")),
                   "--duration", "1.2"])
    err = capsys.readouterr().err
    last = _last_line(err)
    # a real-time run on a shared machine: a stall of the device thread longer than the
    # 10 ms timeouts latches a (true) stale fault; then the status must say so
    if "fault latched" in last:
        assert rc == ExitCode.FAULT_LATCHED
        pytest.skip(f"the machine stalled the emulated devices: {last}")
    assert rc == 0, err
    assert last == "exo-codmp run: stopped: ok (duration, no fault) [exit 0]"


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "code"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_cleanly_with_its_documented_status(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], signum: int, code: int) -> None:
    name = signal.Signals(signum).name
    with _Devices(f"exit_{name}", 6.0, signum=signum, signal_at_s=1.0):
        rc = main(["run", "--config", str(_run_config(tmp_path, f"exit_{name}"))])
    err = capsys.readouterr().err
    last = _last_line(err)
    if "fault latched" in last:
        assert rc == ExitCode.FAULT_LATCHED
        pytest.skip(f"the machine stalled the emulated devices: {last}")
    assert rc == code, err
    assert f"stopped (signal {name})" in err and "motor mode exit acknowledged: True" in err
    assert last == (f"exo-codmp run: stopped: interrupted by {name} (stopped cleanly, no "
                    f"fault) [exit {code}]")


def test_run_check_with_nothing_answering_exits_check_failed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["run", "--config", str(_run_config(tmp_path, "exit_check")), "--check",
               "--listen", "0.05"])
    cap = capsys.readouterr()
    assert rc == ExitCode.CHECK_FAILED == 5
    assert "check: FAILED" in cap.out
    last = _last_line(cap.err)
    assert last.startswith("exo-codmp run --check: check failed (no reply from actuator "
                           "ak80-9_mit_v2"), last


def _scenario(tmp_path: Path, expectations: str, faults: str = "") -> Path:
    p = tmp_path / "sc.toml"
    p.write_text(textwrap.dedent(f"""
        [scenario]
        name = "exit-status"
        duration_s = 1.5
        seed = 3
        {faults}
        [expectations]
        {expectations}
        """))
    return p


def test_bench_clean_run_exits_0(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sc = _scenario(tmp_path, "torque_limit_violations_max = 0")
    assert main(["bench", str(sc), "--bus", "lockstep"]) == 0
    assert _last_line(capsys.readouterr().err) == (
        "exo-codmp bench: ok (exit-status: 1 checks passed, no fault) [exit 0]")


def test_bench_failing_check_exits_check_failed(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    sc = _scenario(tmp_path, "tracking_rmse_deg_max = 1e-6\ntorque_limit_violations_max = 0")
    assert main(["bench", str(sc), "--bus", "lockstep"]) == ExitCode.CHECK_FAILED
    cap = capsys.readouterr()
    assert "[FAIL] tracking_rmse_deg_max" in cap.out
    assert _last_line(cap.err) == ("exo-codmp bench: check failed (exit-status: "
                                   "tracking_rmse_deg_max) [exit 5]")


def test_bench_unexpected_fault_exits_fault_latched(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    faults = ('[[faults]]\nkind = "actuator_error"\nstart_s = 1.2\nend_s = 1.4\n'
              'params = { code = 1 }\n')
    sc = _scenario(tmp_path, "torque_limit_violations_max = 0", faults)
    assert main(["bench", str(sc), "--bus", "lockstep", "--json"]) == ExitCode.FAULT_LATCHED
    cap = capsys.readouterr()
    assert cap.out.count("\n") == 1 and cap.out.startswith("{")  # --json: stdout stays JSON
    last = _last_line(cap.err)
    assert last.startswith("exo-codmp bench: fault latched (exit-status: actuator_error at 1.2")
    # the same fault, expected by the scenario, is a pass
    sc = _scenario(tmp_path, 'fault_expected = ["actuator_error"]', faults)
    assert main(["bench", str(sc), "--bus", "lockstep"]) == 0
    assert "expected faults latched: actuator_error" in _last_line(capsys.readouterr().err)


def test_record_with_no_rig_answering_exits_enable_failed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from exo_codmp.dataset import write_dataset

    ds = tmp_path / "ds"
    write_dataset(ds, name="ds", participants=[
        {"id": "P1", "pair": 1, "role": "P1", "tied_leg": "R"},
        {"id": "P2", "pair": 1, "role": "P2", "tied_leg": "L"}], trials=[])
    before = sorted(p.name for p in ds.iterdir())
    cfg = tmp_path / "rig.toml"
    cfg.write_text("[bus]\ninterface = 'virtual'\nchannel = 'exit_record_nothing'\n")
    rc = main(["record", "--config", str(cfg), "--out", str(ds), "--pair", "1", "--trial", "1",
               "--timeout", "0.1"])
    assert rc == ExitCode.ENABLE_FAILED
    assert _last_line(capsys.readouterr().err) == (
        "exo-codmp record: stopped: enable failed (no frame from the rig (timeout); nothing "
        "written) [exit 3]")
    assert sorted(p.name for p in ds.iterdir()) == before


def test_sim_actuator_run_to_its_duration_exits_0(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "actuator", "--profile", "ak80-9_mit_v2", "--interface", "virtual",
                 "--channel", "exit_sim", "--duration", "0.05"]) == 0
    last = _last_line(capsys.readouterr().err)
    assert last.startswith("exo-codmp sim actuator: stopped: ok (0.")
    assert last.endswith("[exit 0]")
