"""The synthetic three-legged dataset generator (sim_bench.synth, ``exo-codmp synth``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.cli import main
from exo_codmp.dataset import load_dataset
from sim_bench.synth import (
    GROUND_TRUTH_FILE,
    SynthConfig,
    SynthDataset,
    TrialEvents,
    WalkerParams,
    simulate_trial,
    synthesize,
)
from sim_bench.synth.gait import ankle_excursion, knee_shape


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def test_knee_curve_is_a_normal_gait_shape() -> None:
    u = np.linspace(0.0, 1.0, 1000, endpoint=False)
    k = 4.0 + 58.0 * knee_shape(u)
    swing = int(np.argmax(k))
    stance = int(np.argmax(k[:400]))
    assert 0.68 <= u[swing] <= 0.80 and 60.0 <= k[swing] <= 63.0
    assert 0.10 <= u[stance] <= 0.22 and 15.0 <= k[stance] <= 25.0
    assert abs(k[0] - k[-1]) < 0.5  # periodic
    x, dx = ankle_excursion(u)
    assert np.allclose(np.gradient(x, u)[5:-5], dx[5:-5], atol=0.01)


def test_same_seed_same_dataset_other_seed_differs() -> None:
    cfg = SynthConfig(pairs=1, trials=1, seed=7, duration_s=6.0)
    a, b = synthesize(cfg), synthesize(cfg)
    c = synthesize(SynthConfig(pairs=1, trials=1, seed=8, duration_s=6.0))
    for name, col in a.trials[0]["columns"].items():
        assert np.array_equal(col, b.trials[0]["columns"][name]), name
    assert a.ground_truth == b.ground_truth
    assert not np.array_equal(a.trials[0]["columns"]["knee_p1_deg"],
                              c.trials[0]["columns"]["knee_p1_deg"])


def test_written_files_are_byte_identical_for_a_seed(tmp_path: Path) -> None:
    for name in ("a", "b"):
        assert main(["synth", str(tmp_path / name), "--pairs", "1", "--trials", "1",
                     "--seed", "5", "--duration", "5"]) == 0
    files = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert files == sorted([".exo-codmp-manifest.json", "dataset.toml", "pair1_trial1.csv",
                            GROUND_TRUTH_FILE])
    for f in files[1:]:  # the manifest carries the time it was written
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f


@settings(max_examples=15)
@given(seed=st.integers(0, 10_000), offset=st.floats(-2.5, 2.5),
       ratio=st.floats(0.85, 1.15), spike=st.booleans())
def test_cable_force_is_tension_only(seed: int, offset: float, ratio: float,
                                     spike: bool) -> None:
    w = 2.0 * math.pi / 1.1
    p1 = WalkerParams(55.0, w, 0.3, 4.0, 58.0, 0.03, 0.015, 0.1, 0.0)
    p2 = WalkerParams(60.0, w * ratio, 0.32, 3.0, 56.0, 0.03, 0.015, 0.1, offset)
    sim = simulate_trial((p1, p2), duration_s=3.0, fs_hz=100.0,
                         rng=np.random.default_rng(seed),
                         events=TrialEvents(spike_s=1.5 if spike else None))
    assert np.all(sim.force_true_n >= 0.0)
    assert np.all(sim.force_n >= 0.0)
    assert np.all(np.isfinite(sim.force_n)) and np.all(np.isfinite(sim.yaw_deg))
    assert np.all(np.diff(sim.time_s) > 0.0)
    # Eq. 1 holds for the true quantities: |F_N| <= F.
    assert np.all(np.abs(sim.force_sagittal_true_n) <= sim.force_true_n + 1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rms_force_falls_from_trial_1_to_3(seed: int) -> None:
    ds = synthesize(SynthConfig(seed=seed))
    for pair in (1, 2):
        rms = [_rms(ds.sims[(pair, k)].force_sagittal_true_n) for k in (1, 2, 3)]
        assert rms[0] > rms[1] > rms[2], (pair, rms)
        assert rms[0] > 2.0 * rms[2]


def test_table_i_participants(default_synth: tuple[Path, SynthDataset]) -> None:
    out, _ = default_synth
    ds = load_dataset(out)
    got = {(p.pair, p.id, p.role, p.tied_leg, p.height_cm, p.mass_kg) for p in ds.participants}
    assert got == {(1, "11", "P1", "R", 158, 55), (1, "12", "P2", "L", 165, 58),
                   (2, "21", "P1", "R", 159, 56), (2, "22", "P2", "L", 158, 58)}


def test_reader_accepts_output_and_heel_strikes_match_truth(
    default_synth: tuple[Path, SynthDataset],
) -> None:
    out, _ = default_synth
    ds = load_dataset(out)
    gt = json.loads((out / GROUND_TRUTH_FILE).read_text())
    assert len(gt["trials"]) == len(ds.trials) == 6
    for tr in gt["trials"]:
        pt = ds.process_trial(tr["pair"], tr["trial"])
        assert pt.problems == [] and abs(pt.fs_hz - 100.0) < 1e-9
        assert pt.force_sagittal_n is not None
        # The Eq. 1 projection of the measured channels follows the true sagittal force.
        true_fn = np.interp(pt.t_s, tr["time_s"], tr["force_sagittal_true_n"])
        assert np.corrcoef(pt.force_sagittal_n, true_fn)[0, 1] > 0.95
        for role in ("P1", "P2"):
            found = np.asarray(pt.heel_strikes_s[role])
            truth = np.asarray(tr["participants"][role]["heel_strikes_s"])
            assert len(pt.cycles[role]) >= 6
            err = np.array([np.min(np.abs(truth - t)) for t in found])
            assert np.median(err) <= 0.010 and np.max(err) <= 0.020
            # None missed once the walk is under way (the first may fall before arming).
            later = truth[truth > 1.5]
            assert all(np.min(np.abs(found - t)) <= 0.020 for t in later)


@pytest.mark.slow
def test_events_cadence_change_and_force_spike() -> None:
    ds = synthesize(SynthConfig(seed=0, duration_s=10.0, cadence_change=True, force_spike=True))
    ev = {(t["pair"], t["trial"]): t["events"] for t in ds.ground_truth["trials"]}
    assert ev[(2, 2)]["cadence_change_s"] == 5.0
    assert all(e["cadence_change_s"] is None for k, e in ev.items() if k != (2, 2))
    spike_s = ev[(1, 3)]["spike_s"]
    assert spike_s is not None and all(e["spike_s"] is None for k, e in ev.items() if k != (1, 3))
    sim = ds.sims[(2, 2)]
    f = sim.freq_hz["P1"]
    before = float(np.mean(f[(sim.time_s > 3.0) & (sim.time_s < 5.0)]))
    after = float(np.mean(f[sim.time_s > 7.0]))
    assert after > 1.05 * before
    s = ds.sims[(1, 3)]
    near = np.abs(s.time_s - spike_s) < 0.1
    assert s.force_n[near].max() > 3.0 * s.force_n[~near].max() * 0.5
    assert s.force_n[near].max() > 40.0
    # The stumble shows in the force, not in the gait: knees match the run without it.
    plain = synthesize(SynthConfig(seed=0, duration_s=10.0))
    k0 = plain.sims[(1, 3)].knee_true_deg["P1"]
    assert np.max(np.abs(s.knee_true_deg["P1"] - k0)) < 1e-9


def test_synth_config_is_validated() -> None:
    with pytest.raises(ValueError):
        SynthConfig(pairs=0)
    with pytest.raises(ValueError):
        SynthConfig(duration_s=1.0)


def test_synth_cli_bad_argument_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                        ) -> None:
    assert main(["synth", str(tmp_path / "x"), "--pairs", "0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pairs" in err
    assert not (tmp_path / "x").exists()
