"""The commands on the campaign layer, locally: a cohort fit gives what fit gives dataset by
dataset and resumes; a sweep's campaign folder holds the surface a plain sweep writes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from exo_codmp.cli import main


def test_cohort_fit_equals_fit_of_each_dataset_and_resumes(
    two_datasets: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a, b = two_datasets
    out = tmp_path / "cohort"
    assert main(["fit", str(a), str(b), "--out", str(out), "--jobs", "2", "--json"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert "2 datasets, 0 reused, 2 computed, 0 failed" in cap.err
    assert [d["dataset"] for d in doc["datasets"]] == [str(a.resolve()), str(b.resolve())]
    for ds, got in zip((a, b), doc["datasets"], strict=True):
        assert main(["fit", str(ds), "--out", str(tmp_path / f"one-{ds.name}"), "--json",
                     "--no-plots"]) == 0
        single = json.loads(capsys.readouterr().out)
        assert got["rows"] == single["rows"]  # the same numbers, bit for bit
    csv = (out / "cohort.csv").read_text().splitlines()
    assert csv[0].startswith("dataset,pair,trial,role,participant,rmse_codmp_deg")
    assert len(csv) == 1 + 8  # 2 datasets x 2 trials x 2 participants
    assert len(list((out / "tasks").glob("*.json"))) == 2
    before = (out / "cohort.csv").read_bytes()
    # the rerun computes nothing and writes the same table
    assert main(["fit", str(a), str(b), "--out", str(out), "--quiet"]) == 0
    cap = capsys.readouterr()
    assert "2 datasets, 2 reused, 0 computed" in cap.err
    assert (out / "cohort.csv").read_bytes() == before
    # a cohort of one
    assert main(["fit", str(a), "--cohort", "--out", str(tmp_path / "c1"), "--quiet"]) == 0
    assert "1 datasets, 0 reused, 1 computed" in capsys.readouterr().err


def test_single_dataset_fit_refuses_campaign_options(
    two_datasets: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a, _ = two_datasets
    assert main(["fit", str(a), "--out", str(tmp_path / "x"), "--jobs", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--cohort" in err
    assert not (tmp_path / "x").exists()


def test_a_cohort_fit_never_replaces_a_single_fit_or_a_foreign_folder(
    two_datasets: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a, b = two_datasets
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "NOTES.txt").write_text("my notes\n")
    assert main(["fit", str(a), str(b), "--out", str(mine)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--force" in err
    assert (mine / "NOTES.txt").read_text() == "my notes\n" and len(list(mine.iterdir())) == 1
    # a single fit's own output is fit's: a cohort fit replaces it, nothing of it is left
    single = tmp_path / "single"
    assert main(["fit", str(a), "--out", str(single), "--no-plots"]) == 0
    assert (single / "models").is_dir()
    assert main(["fit", str(a), str(b), "--out", str(single), "--quiet"]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in single.iterdir()) == [
        ".exo-codmp-manifest.json", "campaign.json", "cohort.csv", "cohort.json",
        "summary.json", "tasks"]


def test_sweep_campaign_folder_holds_the_plain_surface(
    two_datasets: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a, _ = two_datasets
    grid = ["--Q", "0.8:0.9:0.1", "--L", "0.1", "--c", "0.1:0.2:0.1", "--quiet"]
    assert main(["sweep", str(a), *grid, "--out", str(tmp_path / "plain.csv")]) == 0
    assert main(["sweep", str(a), *grid, "--jobs", "2", "--campaign", str(tmp_path / "c")]) == 0
    capsys.readouterr()
    assert (tmp_path / "c" / "surface.csv").read_bytes() == (tmp_path / "plain.csv").read_bytes()
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summary["tasks"] == 2 and summary["failed"] == [] and summary["best"]["Q"] in (0.8, 0.9)
    # the rerun reuses every chunk (on one process this time: the same keys)
    assert main(["sweep", str(a), *grid, "--campaign", str(tmp_path / "c")]) == 0
    assert "2 tasks, 2 reused, 0 computed" in capsys.readouterr().err
    # another grid: other chunks, other keys; the old records (ours) are removed
    grid[5] = "0.1:0.3:0.1"
    assert main(["sweep", str(a), *grid, "--campaign", str(tmp_path / "c")]) == 0
    assert "2 tasks, 0 reused, 2 computed" in capsys.readouterr().err
    assert len(list((tmp_path / "c" / "tasks").iterdir())) == 2
    assert len((tmp_path / "c" / "surface.csv").read_text().splitlines()) == 1 + 6


def test_ctrl_c_keeps_the_finished_tasks_and_the_rerun_completes(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT to the whole process group: the client and its pool workers) while
    tasks run: exit 130, the finished records stay, the rerun computes only the rest. The
    running tasks wait on a gate, so the interrupt lands mid-campaign on any machine (a
    sweep of a few chunks ran to its end before the signal on a quiet one)."""
    import os
    import signal

    from campaign_helpers import (  # type: ignore[import-not-found]
        poll,
        records,
        run_script,
        start_script,
    )

    folder, gate = tmp_path / "c", tmp_path / "gate"
    args = ("--jobs", "2", "--gated-from", "2", "--gate", str(gate))
    proc = start_script(folder, 6, *args)
    try:
        poll(lambda: (folder / "tasks").is_dir() and len(records(folder)) >= 2,
             "the two ungated results", deadline_s=120.0)
    finally:
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the terminal signals the whole group
        # the tasks already queued to the pool's workers still run after a Ctrl-C (the
        # client waits for them: docs/campaigns.md); open their gate so they end now
        gate.write_text("open\n")
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert err.splitlines()[-1] == "exo-codmp: interrupted"
    kept = len(records(folder))
    assert 2 <= kept < 6  # the finished ones, no more than were done before the interrupt
    done = run_script(folder, 6, *args, timeout_s=120.0)
    assert done.returncode == 0, done.stderr
    assert f"reused {kept} computed {6 - kept} failed 0" in done.stderr
    assert len(records(folder)) == 6
