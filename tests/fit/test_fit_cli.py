"""``exo-codmp fit`` end to end: JSON shape, output folder, refusals."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fit_helpers import write_variant  # type: ignore[import-not-found]

from exo_codmp.cli import main
from exo_codmp.evaluation import RMSE_COLUMNS, load_model
from sim_bench.synth import SynthDataset

ROW_KEYS = {"pair": int, "trial": int, "participant": str, "role": str,
            "rmse_codmp_deg": float, "rmse_baseline_deg": float, "cycles_used": int}


def _check_doc(doc: dict, dataset: str, cycles: int, n_rows: int) -> None:
    assert set(doc) == {"dataset", "cycles", "rows"}
    assert doc["dataset"] == dataset and doc["cycles"] == cycles
    assert isinstance(doc["cycles"], int) and len(doc["rows"]) == n_rows
    for row in doc["rows"]:
        assert set(row) == set(ROW_KEYS)
        for k, kind in ROW_KEYS.items():
            assert type(row[k]) is kind, (k, row[k])
        assert row["role"] in ("P1", "P2")
        assert 1 <= row["cycles_used"] <= cycles


def test_fit_json_stdout_is_exactly_the_document(
    small_synth: tuple[Path, SynthDataset], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data, _ = small_synth
    out = tmp_path / "out"
    rc = main(["fit", str(data), "--out", str(out), "--cycles", "3", "--json", "--no-plots"])
    captured = capsys.readouterr()
    assert rc == 0
    assert captured.out.count("\n") == 1
    doc = json.loads(captured.out)
    _check_doc(doc, str(data), 3, 4)
    assert [(r["pair"], r["trial"], r["role"], r["participant"]) for r in doc["rows"]] == [
        (1, 1, "P1", "11"), (1, 1, "P2", "12"), (1, 2, "P1", "11"), (1, 2, "P2", "12")]
    assert all(r["cycles_used"] == 3 for r in doc["rows"])
    # rmse.csv carries the same numbers in the Table II layout.
    lines = (out / "rmse.csv").read_text().splitlines()
    assert lines[0] == ",".join(RMSE_COLUMNS) and len(lines) == 3
    first = lines[1].split(",")
    assert first[:2] == ["1", "1"]
    assert float(first[2]) == pytest.approx(doc["rows"][0]["rmse_codmp_deg"], abs=5e-4)
    assert float(first[5]) == pytest.approx(doc["rows"][1]["rmse_baseline_deg"], abs=5e-4)
    assert json.loads((out / "results.json").read_text()) == doc


@pytest.mark.slow
def test_fit_subprocess_writes_models_and_plots(
    small_synth: tuple[Path, SynthDataset], tmp_path: Path
) -> None:
    data, _ = small_synth
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "exo_codmp", "fit", str(data), "--out", str(out),
         "--method", "improved", "--json"],
        capture_output=True, text=True, check=False, env=dict(os.environ, MPLBACKEND="Agg"))
    assert proc.returncode == 0, proc.stderr
    _check_doc(json.loads(proc.stdout), str(data), 5, 4)
    names = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    written = sorted([
        "model.json", "results.json", "rmse.csv",
        "models/pair1_trial1_11.json", "models/pair1_trial1_12.json",
        "models/pair1_trial2_11.json", "models/pair1_trial2_12.json",
        "plots/pair1_trial1_knee.png", "plots/pair1_trial2_knee.png",
        "plots/pair1_force_rms.png"])
    assert names == sorted([*written, ".exo-codmp-manifest.json"])
    manifest = json.loads((out / ".exo-codmp-manifest.json").read_text())
    assert manifest["command"] == "fit" and sorted(manifest["files"]) == written
    for png in out.glob("plots/*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    model = load_model(out / "model.json")
    assert model.method == "improved" and model.cycles == 5
    assert model.learner["regression"] == "global"


def _assert_untouched(out: Path) -> None:
    assert sorted(p.name for p in out.iterdir()) == ["precious.txt"]
    assert (out / "precious.txt").read_text() == "keep"
    assert sorted(p.name for p in out.parent.iterdir()) == [out.name]


@pytest.mark.parametrize("variant", ["nan_run", "one_cycle"])
def test_fit_refuses_unusable_trials_and_leaves_output_alone(
    small_synth: tuple[Path, SynthDataset], tmp_path: Path,
    capsys: pytest.CaptureFixture[str], variant: str,
) -> None:
    _, base = small_synth
    data = tmp_path / "data"
    if variant == "nan_run":
        write_variant(data, base, nan_rows=(300, 340))
    else:
        write_variant(data, base, keep_s=1.6)
    outdir = tmp_path / "o"
    out = outdir / "out"
    out.mkdir(parents=True)
    (out / "precious.txt").write_text("keep")
    # --force passes the output check; the bad trial still leaves the folder as it was
    rc = main(["fit", str(data), "--out", str(out), "--json", "--force"])
    captured = capsys.readouterr()
    assert rc == 2
    assert captured.out == ""
    assert captured.err.count("\n") == 1 and "Traceback" not in captured.err
    assert "pair1_trial1.csv" in captured.err
    _assert_untouched(out)


def test_fit_bad_dataset_and_arguments_exit_2(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fit", str(tmp_path / "absent"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "absent" in err
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "dataset.toml").write_text("format = [\n")
    assert main(["fit", str(tmp_path / "d"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "dataset.toml" in err
    assert main(["fit", str(tmp_path / "d"), "--out", str(tmp_path / "o"), "--cycles", "0"]) == 2
    assert "cycles" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
