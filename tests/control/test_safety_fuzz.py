"""The safety path under fuzz (issue 13): ``benchmarks/safety_fuzz.py`` (the documented
command) on 20,000 seeded-random ticks over three controllers (closed form, OSQP
knee, OSQP hip + knee): 0 commands beyond the torque, torque-rate or position limits. The
10^6-input run is the benchmark's default (its figures are in docs/controller.md)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fuzz_counts import FUZZ

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.slow
def test_safety_path_fuzz_has_no_command_beyond_the_limits() -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / "safety_fuzz.py"),
                           "--inputs", "20000", "--seed", "5"],
                          capture_output=True, text=True, env=env, timeout=600, check=False)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    assert r["inputs"] == 20000 and r["violations_total"] == 0, r["examples"]
    # every kind of bad input was tried, and every state and controller was exercised
    assert len(r["bad_inputs"]) == 16 and r["bad_inputs_total"] >= 150
    assert set(r["ticks_per_state"]) == {"DISABLED", "ENABLING", "ACTIVE", "SAFE_STOP",
                                         "FAULT"}
    assert set(r["ticks_per_case"]) == {"exo_closed_form", "knee_osqp", "hip_knee_osqp"}
    assert r["zero_torque_drops"] > 0  # the ZERO_TORQUE reaction happened (and was allowed)
    FUZZ["safety path (SafeController.step)"] += r["inputs"]
    FUZZ["safety path: bad inputs among them"] += r["bad_inputs_total"]
    FUZZ["safety path: commands beyond a limit"] += r["violations_total"]
