"""The documented coupling benchmark report (``benchmarks/coupling.py --report``, docs/fitting.md)
runs, on one development and one held-out seed: every line is well formed, the controls stay
within 1 % of the uncoupled learner and the stumble cannot make the coupled reference much
worse than the uncoupled one. Not timed (the numbers live in the benchmark)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_coupling_benchmark_report_runs_and_keeps_the_controls_and_the_spike_bounded(
        tmp_path: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "coupling.py"), "--report", "--dev", "0",
         "--held-out", "1", "--out", str(tmp_path)],
        capture_output=True, text=True, env=env, cwd=REPO, timeout=600, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [json.loads(x) for x in proc.stdout.splitlines() if x.strip()]
    summaries = [x for x in lines if "generator" in x]
    spikes = [x for x in lines if "spike_case" in x]
    assert {(x["generator"], x["setting"], x["seeds"]) for x in summaries} == {
        (g, s, k) for g in ("synth", "dyad2") for s in ("informative", "control")
        for k in ("dev", "held_out")}
    for x in summaries:
        assert "refused" in x or x["cells"] == 12
        if x["setting"] == "control" and "codmp" in x:
            assert x["control_within_1pct"] is True, x
    assert len(spikes) == 4
    for x in spikes:
        # measured: informative 1.26 vs 1.10 and 1.13 vs 0.87 deg; default: equal
        assert x["codmp"] <= x["uncoupled"] + 0.5, x
