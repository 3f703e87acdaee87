"""``exo-codmp phase DATASET [--json]`` (issue 16 item 3): real data written in the dataset
format with thigh columns, a cadence step, a dataset without thigh, bad input (exit 2)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from exo_codmp.cli import main
from exo_codmp.dataset import write_dataset

PARTS = [{"id": "a", "pair": 1, "role": "P1", "tied_leg": "L"},
         {"id": "b", "pair": 1, "role": "P2", "tied_leg": "R"}]
REC_KEYS = {"pair", "trial", "participant", "thigh", "truth", "strides", "samples", "coverage",
            "rmse_pct", "steady_rmse_pct", "steady_samples", "cadence_changes",
            "after_change_rmse_pct", "after_change_samples", "recovery_strides",
            "recovery_strides_max", "cost_us_per_sample"}


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def moore_dataset(tmp_path_factory: pytest.TempPathFactory, moore2015_dir: Path) -> Path:
    """The Moore 2015 block in the dataset format: P1 the left leg, P2 the right; hip flexion
    as thigh_pK_deg, the belts' vertical GRF as grf_pK_n (a loader here, not the importer)."""
    d = np.genfromtxt(moore2015_dir / "UnpertPre_data.csv", delimiter=",", names=True)
    t = np.arange(0.0, float(d["time"][-1]), 0.01)
    cols = {"time_s": t}
    for k, side in ((1, "Left"), (2, "Right")):
        cols[f"knee_p{k}_deg"] = np.degrees(np.interp(t, d["time"], d[f"{side}KneeFlexionAngle"]))
        cols[f"grf_p{k}_n"] = np.interp(t, d["time"], d[f"{side}GRF_y"])
        cols[f"thigh_p{k}_deg"] = np.degrees(np.interp(t, d["time"], d[f"{side}HipFlexionAngle"]))
    root = tmp_path_factory.mktemp("phase") / "moore"
    write_dataset(root, name="moore2015 subject 15", participants=PARTS,
                  trials=[{"pair": 1, "trial": 1, "columns": cols}])
    return root


def _step_columns(thigh: bool = True) -> dict[str, np.ndarray]:
    """60 s at 100 Hz, stride 1.1 s then 0.88 s from 30 s (+25 % cadence), both walkers."""
    t = np.arange(0.0, 60.0, 0.01)
    rate = np.where(t < 30.0, 1.0 / 1.1, 1.0 / 0.88)
    frac = np.concatenate([[0.0], np.cumsum(rate[:-1] * 0.01)]) % 1.0
    ph = 2 * math.pi * frac
    s = frac / 0.6
    grf = np.where(frac < 0.6, 700.0 * np.maximum(np.sin(np.pi * s), 0.0), 0.0)
    cols = {"time_s": t}
    rng = np.random.default_rng(3)
    for k in (1, 2):
        cols[f"knee_p{k}_deg"] = 30.0 + 25.0 * np.cos(ph)
        cols[f"grf_p{k}_n"] = grf + rng.normal(0.0, 2.0, t.size)
        if thigh:
            cols[f"thigh_p{k}_deg"] = (10.0 + 15.0 * np.cos(ph) + 3.0 * np.cos(2 * ph + 0.4)
                                       + rng.normal(0.0, 0.2, t.size))
    return cols


def test_phase_json_on_real_data(moore_dataset: Path, capsys: pytest.CaptureFixture[str]
                                 ) -> None:
    rc, out, err = _run(["phase", str(moore_dataset), "--json"], capsys)
    assert rc == 0, err
    doc = json.loads(out)
    assert set(doc) == {"dataset", "period_s", "recordings", "skipped", "overall"}
    assert [r["participant"] for r in doc["recordings"]] == ["P1", "P2"]
    for r in doc["recordings"]:
        assert set(r) == REC_KEYS
        assert r["thigh"] is True and r["truth"] == "detected" and r["strides"] >= 40
        assert r["steady_rmse_pct"] < 4.0  # loose: a broken estimator fails it
        assert r["cadence_changes"] == 0 and r["after_change_rmse_pct"] is None
    o = doc["overall"]
    assert set(o) == {"rmse_pct", "steady_rmse_pct", "after_change_rmse_pct", "cadence_changes",
                      "recovery_strides_max", "cost_us_per_sample"}
    lo, hi = sorted(r["steady_rmse_pct"] for r in doc["recordings"])
    assert lo <= o["steady_rmse_pct"] <= hi  # pooled over the two legs
    assert doc["skipped"] == []


def test_phase_table_and_cadence_step(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                      ) -> None:
    root = tmp_path / "step"
    write_dataset(root, name="step", participants=PARTS,
                  trials=[{"pair": 1, "trial": 1, "columns": _step_columns()},
                          {"pair": 1, "trial": 2, "columns": _step_columns(thigh=False)}])
    rc, out, _ = _run(["phase", str(root), "--json"], capsys)
    assert rc == 0
    recs = json.loads(out)["recordings"]
    assert [r["thigh"] for r in recs] == [True, True, False, False]
    for r in recs:
        assert r["cadence_changes"] == 1 and len(r["recovery_strides"]) == 1
        assert r["after_change_rmse_pct"] is not None
    with_thigh, heel_only = recs[0], recs[2]
    # the thigh follows the step within the stride; heel strikes alone only a stride later
    assert with_thigh["after_change_rmse_pct"] < heel_only["after_change_rmse_pct"]
    assert with_thigh["recovery_strides_max"] is not None
    rc, out, _ = _run(["phase", str(root)], capsys)  # the table (docs/phase.md)
    assert rc == 0
    assert out.splitlines()[0].split()[:4] == ["pair", "trial", "who", "thigh"]
    assert "overall: rmse" in out and out.count("\n") == 6


@pytest.mark.parametrize("argv, words", [
    (["missing-dir"], "not found"),
    (["DS", "--period-s", "0"], "--period-s"),
    (["DS", "--period-s", "nan"], "--period-s"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                          argv: list[str], words: str) -> None:
    root = tmp_path / "DS"
    write_dataset(root, name="x", participants=PARTS,
                  trials=[{"pair": 1, "trial": 1, "columns": _step_columns()}])
    argv = [str(tmp_path / a) if a in ("missing-dir", "DS") else a for a in argv]
    rc, out, err = _run(["phase", *argv], capsys)
    assert rc == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and words in err


def test_no_heel_force_to_estimate_from(tmp_path: Path) -> None:
    """Heel-strike flags only (no force): nothing to run the estimator on: exit 2, one line
    naming the dataset (a subprocess: the real exit status and stderr)."""
    t = np.arange(0.0, 10.0, 0.01)
    flags = np.zeros(t.size)
    flags[::110] = 1.0
    cols = {"time_s": t, "knee_p1_deg": 20.0 + 0 * t, "knee_p2_deg": 20.0 + 0 * t,
            "heel_strike_p1": flags, "heel_strike_p2": flags}
    root = tmp_path / "flags"
    write_dataset(root, name="flags", participants=PARTS,
                  trials=[{"pair": 1, "trial": 1, "columns": cols}])
    proc = subprocess.run([sys.executable, "-m", "exo_codmp", "phase", str(root)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "no recording to score" in lines[0] and str(root) in lines[0]
