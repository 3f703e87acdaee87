"""The campaign layer on a real Dask cluster: a scheduler and two worker processes on
127.0.0.1 (LocalCluster, torn down at the end). Identity with the local run (the bytes of the
results, for test tasks and for the sweep), resume after the client was killed, a worker
killed mid-task, a raising task, an unreachable scheduler."""

from __future__ import annotations

import json
import os
import signal
import socket
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed", reason="dask.distributed not installed (the cluster extra)")

from campaign_helpers import (  # type: ignore[import-not-found]
    HERE,
    poll,
    python_path,
    records,
    run_script,
    start_script,
)
from campaign_tasks import work  # type: ignore[import-not-found]

from exo_codmp.campaign import CampaignFolder, Task, run_campaign
from exo_codmp.cli import main

SETTINGS = {"scale": 1.5, "gate": ""}


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    from distributed import LocalCluster

    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([*python_path(), *filter(None, [old])])
    sys.path.insert(0, str(HERE))
    cluster = LocalCluster(host="127.0.0.1", processes=True, n_workers=2, threads_per_worker=1,
                           dashboard_address=None, silence_logs=50)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old


def _tasks(n: int) -> list[Task]:
    return [Task(inputs={"i": i}, seed=100 + i) for i in range(n)]


def test_dask_gives_the_bytes_of_the_local_run(scheduler: str, tmp_path: Path) -> None:
    local = CampaignFolder.open(tmp_path / "local", command="test-campaign")
    a = run_campaign(work, _tasks(10), SETTINGS, jobs=2, folder=local)
    dask = CampaignFolder.open(tmp_path / "dask", command="test-campaign")
    b = run_campaign(work, list(reversed(_tasks(10))), SETTINGS, scheduler=scheduler,
                     folder=dask)
    assert a.ok and b.ok and b.mode == "dask" and b.workers == 2
    assert records(tmp_path / "local") == records(tmp_path / "dask")
    assert len(records(tmp_path / "local")) == 10
    assert a.ordered() == [b.results[k] for k in a.keys]


def test_sweep_on_dask_matches_the_local_sweep(scheduler: str, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from sim_bench.synth import SynthConfig, write_synth

    data = tmp_path / "data"
    write_synth(data, SynthConfig(pairs=1, trials=2, seed=3, duration_s=8.0))
    args = ["sweep", str(data), "--Q", "0.8:0.9:0.05", "--L", "0.1:0.2:0.1", "--c", "0.1",
            "--json", "--quiet"]
    assert main([*args, "--jobs", "2", "--campaign", str(tmp_path / "local")]) == 0
    loc = json.loads(capsys.readouterr().out)
    assert main([*args, "--scheduler", scheduler, "--campaign", str(tmp_path / "dask")]) == 0
    cap = capsys.readouterr()
    dsk = json.loads(cap.out)
    assert loc["best"] == dsk["best"] and dsk["tasks"] == 2
    assert "2 tasks, 0 reused, 2 computed, 0 failed" in cap.err
    assert (tmp_path / "local" / "surface.csv").read_bytes() == (
        tmp_path / "dask" / "surface.csv").read_bytes()
    assert records(tmp_path / "local") == records(tmp_path / "dask")
    surface = np.loadtxt(tmp_path / "dask" / "surface.csv", delimiter=",", skiprows=1)
    assert surface.shape == (6, 8) and np.isfinite(surface).all()
    # the rerun reuses every task
    assert main([*args, "--scheduler", scheduler, "--campaign", str(tmp_path / "dask")]) == 0
    assert "2 tasks, 2 reused, 0 computed" in capsys.readouterr().err


def test_cohort_fit_on_dask_matches_the_local_one(
    scheduler: str, two_datasets: tuple[Path, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    a, b = two_datasets
    assert main(["fit", str(a), str(b), "--out", str(tmp_path / "local"), "--quiet"]) == 0
    assert main(["fit", str(b), str(a), "--out", str(tmp_path / "dask"), "--quiet",
                 "--scheduler", scheduler]) == 0
    capsys.readouterr()
    assert records(tmp_path / "local") == records(tmp_path / "dask")
    rows = sorted((tmp_path / "local" / "cohort.csv").read_text().splitlines())
    assert rows == sorted((tmp_path / "dask" / "cohort.csv").read_text().splitlines())


def test_bench_population_on_dask_matches_the_local_one(
    scheduler: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    """``bench --population`` is the third campaign: the same walkers' scores on Dask as in
    this process, and the campaign folders hold the same records."""
    args = ["bench", "--population", "2", "--seed", "4", "--duration", "1.5", "--json"]
    assert main([*args, "--campaign", str(tmp_path / "local")]) in (0, 5)
    local = json.loads(capsys.readouterr().out)
    assert main([*args, "--campaign", str(tmp_path / "dask"), "--scheduler", scheduler]) in (0, 5)
    dask = json.loads(capsys.readouterr().out)
    assert len(local["walkers"]) == 2 and local["walkers"] == dask["walkers"]
    assert records(tmp_path / "local") == records(tmp_path / "dask")


def test_resume_on_dask_after_the_client_is_killed(scheduler: str, tmp_path: Path) -> None:
    folder, gate = tmp_path / "camp", tmp_path / "gate"
    proc = start_script(folder, 8, "--scheduler", scheduler, "--gated-from", "3",
                        "--gate", str(gate))
    try:
        poll(lambda: len(records(folder)) >= 3 if (folder / "tasks").is_dir() else False,
             "3 results on disk")
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
    assert len(records(folder)) == 3
    gate.write_text("open\n")  # (the killed client's gated tasks finish on the workers too)
    done = run_script(folder, 8, "--scheduler", scheduler, "--gated-from", "3",
                      "--gate", str(gate))
    assert done.returncode == 0, done.stderr
    assert "reused 3 computed 5 failed 0" in done.stderr
    local = run_script(tmp_path / "ref", 8, "--jobs", "2", "--gated-from", "3",
                       "--gate", str(gate))
    assert local.returncode == 0
    assert records(folder) == records(tmp_path / "ref")


def test_a_worker_killed_mid_task_on_dask_is_retried(scheduler: str, tmp_path: Path) -> None:
    marker = tmp_path / "died"
    tasks = [*_tasks(4), Task(inputs={"i": 4, "die_once": str(marker)}, seed=104)]
    res = run_campaign(work, tasks, SETTINGS, scheduler=scheduler)
    assert marker.exists()  # a worker did die mid-task (its nanny restarted it)
    assert res.ok and len(res.results) == 5
    ref = run_campaign(work, tasks, SETTINGS, jobs=1)  # the marker exists: no death here
    assert ref.results == res.results


def test_a_raising_task_on_dask_is_reported(scheduler: str, tmp_path: Path) -> None:
    out = run_script(tmp_path / "camp", 5, "--scheduler", scheduler, "--raise-at", "1")
    assert out.returncode == 1
    assert any('"i":1' in ln and "ValueError: task 1 refuses its input" in ln
               for ln in out.stderr.splitlines())
    assert len(records(tmp_path / "camp")) == 4
    summary = json.loads((tmp_path / "camp" / "campaign.json").read_text())
    assert summary["tasks"] == 5


def test_an_unreachable_scheduler_is_one_line_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with socket.socket() as s:  # a port nothing listens on (bound, never listening)
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        rc = main(["sweep", str(tmp_path / "nope"), "--Q", "0.9", "--L", "0.1", "--c", "0.1",
                   "--scheduler", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "s.csv")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert f"cannot reach the Dask scheduler at tcp://127.0.0.1:{port}" in err
    assert not (tmp_path / "s.csv").exists()
