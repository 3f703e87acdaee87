"""The bench's scoring (sim_bench.scoring) and its progress line (sim_bench.orchestrate.Progress):
a metric that cannot be computed for a run's length is not judged, never failed; the progress
line is one rewritten line on a terminal and plain lines otherwise."""

from __future__ import annotations

import io
import json
from typing import Any

import pytest

from sim_bench import load_scenario
from sim_bench.orchestrate import Progress, run_bench
from sim_bench.scoring import bench_exit, checks


def _summary(**over: Any) -> dict[str, Any]:
    """A run's summary as :func:`sim_bench.scoring.summarize` writes it, every value given."""
    s: dict[str, Any] = {
        "duration_s": 60.0, "tracking_rmse_deg": 1.0, "interaction_rms_last5_over_first5": 0.3,
        "torque_limit_violations": 0, "realtime_factor": 12.0, "faults_injected": [],
        "faults_detected": [], "safe_stop_latency_ms": None, "final_state": "active",
        "frames_lost": 0, "enable_failed": False}
    s.update(over)
    return s


def _verdicts(name: str, s: dict[str, Any], **changes: Any) -> dict[str, bool | None]:
    sc = load_scenario(name).with_changes(**changes) if changes else load_scenario(name)
    return {k: c["pass"] for k, c in checks(sc, s).items()}


def test_nominal_checks_pass_fail_and_not_judged() -> None:
    assert _verdicts("nominal", _summary()) == {
        "tracking_rmse_deg_max": True, "interaction_rms_last5_over_first5_max": True,
        "torque_limit_violations_max": True, "realtime_factor_min": True}
    # fewer than 10 gait cycles: the ratio cannot be computed, not a failure
    v = _verdicts("nominal", _summary(interaction_rms_last5_over_first5=None))
    assert v["interaction_rms_last5_over_first5_max"] is None
    bad = _verdicts("nominal", _summary(tracking_rmse_deg=9.0, torque_limit_violations=3))
    assert bad["tracking_rmse_deg_max"] is False and bad["torque_limit_violations_max"] is False


def test_tracking_is_not_judged_only_when_the_run_ended_while_enabling() -> None:
    short = _verdicts("nominal", _summary(tracking_rmse_deg=None, final_state="enabling"))
    assert short["tracking_rmse_deg_max"] is None
    # never active because it faulted, or never enabled: a failure
    for over in ({"final_state": "fault"},
                 {"final_state": "disabled", "enable_failed": True}):
        v = _verdicts("nominal", _summary(tracking_rmse_deg=None, **over))
        assert v["tracking_rmse_deg_max"] is False, over


def test_fault_checks_before_the_fault_window_are_not_judged() -> None:
    # bus-silence: the silence starts at 10 s; a 5 s run never saw it
    v = _verdicts("bus-silence", _summary(duration_s=5.0), duration_s=5.0)
    assert v["fault_expected"] is None and v["safe_stop_latency_ms_max"] is None
    assert v["recovery"] is None
    # the full run, the fault injected but nothing detected: failures
    fault = load_scenario("bus-silence").faults[0].to_dict()
    v = _verdicts("bus-silence", _summary(duration_s=15.0, faults_injected=[fault],
                                          final_state="active"))
    assert v["fault_expected"] is False and v["safe_stop_latency_ms_max"] is False
    assert v["recovery"] is False


def test_bench_exit_counts_only_failed_checks() -> None:
    sc = load_scenario("bus-silence").with_changes(duration_s=5.0)
    s = _summary(duration_s=5.0)
    s["checks"] = checks(sc, s)
    code, detail = bench_exit(sc, s)
    assert int(code) == 0, detail


@pytest.mark.slow
@pytest.mark.parametrize("name", ["bus-silence", "sensor-nan", "sensor-stuck", "sensor-spike",
                                  "cadence-change", "frame-loss-10"])
def test_a_run_shorter_than_its_scenario_fails_no_check(name: str) -> None:
    """Each scenario cut to 2 s (before its fault or event, or too short to score it): every
    check passes or is not judged, and the exit status is 0."""
    sc = load_scenario(name).with_changes(duration_s=2.0)
    s = run_bench(sc, bus="virtual").summary  # virtual: the realtime factor is not judged
    failed = {k: c for k, c in s["checks"].items() if c["pass"] is False}
    assert not failed
    assert any(c["pass"] is None for c in s["checks"].values())
    code, detail = bench_exit(sc, s)
    assert int(code) == 0, detail


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_line_text() -> None:
    p = Progress(None, "nominal over lockstep", 60.0, lambda: 0.0)
    assert p.line(12.0, 1.2) == "bench nominal over lockstep: 12.0 / 60 s (20 %), 10.0x real time"
    assert p.line(0.0, 0.0) == "bench nominal over lockstep: 0.0 / 60 s (0 %)"


@pytest.mark.parametrize("stream_cls", [io.StringIO, _Tty])
def test_progress_writes_lines_or_one_rewritten_line(stream_cls: type[io.StringIO]) -> None:
    stream = stream_cls()
    with Progress(stream, "x", 10.0, lambda: 0.0) as p:
        p._write(p.line(1.0, 1.0))  # what the thread writes once a period
        p._write(p.line(12.5, 2.0))
    text = stream.getvalue()
    if stream_cls is _Tty:
        assert "\n" not in text and text.startswith("\rbench x: 1.0 / 10 s")
        assert text.endswith("\r")  # the line cleared for what follows
    else:
        assert text.splitlines() == ["bench x: 1.0 / 10 s (10 %), 1.0x real time",
                                     "bench x: 12.5 / 10 s (125 %), 6.2x real time"]


def test_progress_without_a_stream_starts_no_thread() -> None:
    with Progress(None, "x", 1.0, lambda: 0.0) as p:
        assert p._thread is None


def test_bench_json_stdout_stays_one_object(capsys: pytest.CaptureFixture[str]) -> None:
    from exo_codmp.cli import main

    code = main(["bench", "nominal", "--bus", "lockstep", "--duration", "1", "--json"])
    out, err = capsys.readouterr()
    s = json.loads(out)
    assert s["scenario"] == "nominal" and s["bus"] == "lockstep" and code in (0, 5)
    assert "exo-codmp bench:" in err.strip().splitlines()[-1]


def test_every_bench_option_says_its_default_without_backticks() -> None:
    import argparse

    from sim_bench.cli_bench import register

    root = argparse.ArgumentParser()
    register(root.add_subparsers())
    sub = next(a for a in root._actions if isinstance(a, argparse._SubParsersAction))
    bench = sub.choices["bench"]
    assert bench.description and "`" not in bench.description
    for action in bench._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        assert action.help and "`" not in action.help, action.dest
        assert "default" in action.help, action.dest
