"""Benchmark of the campaign layer (exo_codmp.campaign): tasks per second and per-task overhead,
local processes against Dask on this machine, for a trivial task and for a real sweep task;
and the CPU cost of one 60 s bench run, for the sizing table of docs/campaigns.md.

    python3 benchmarks/campaign.py [--trivial 2000] [--workers 2] [--no-sweep] [--no-bench]

Dask runs on a LocalCluster of ``--workers`` worker processes (one thread each) on 127.0.0.1,
started by the benchmark (its start-up, and the workers' first import of the sweep's
modules, are reported apart: a long-lived worker pays them once). ``trivial_dask_alone`` is
Dask's own floor on the same cluster (client.map and gather, without the campaign layer).

Prints one JSON object per line: ``name``, ``mode`` (local / dask), ``workers``, ``tasks``,
``wall_s``, ``tasks_per_s`` and ``overhead_ms_per_task``, the core time per task beyond the
task's own compute: ``(wall_s * workers - compute_s) / tasks``, where ``compute_s`` is the
same tasks' time in this process without a pool (0 for the trivial task). Also
``load_avg`` (the machine is shared: read the figures with it). The ``bench_run`` row: CPU
seconds (user + system of the child) of ``exo-codmp bench nominal --bus lockstep --json``
and of an interpreter start-up with the same imports; the difference is what one run costs
inside a long-lived worker.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from exo_codmp.campaign import CampaignFolder, Task, run_campaign


def trivial(inputs: dict[str, Any], settings: dict[str, Any], seed: int) -> dict[str, Any]:
    """The cheapest task: its result is its input."""
    return {"i": inputs["i"]}


def warm(inputs: dict[str, Any], settings: dict[str, Any], seed: int) -> int:
    """Import what a sweep task imports (a long-lived worker has done so once)."""
    import exo_codmp.dataset
    import exo_codmp.dmp
    import exo_codmp.evaluation.sweep  # noqa: F401

    return os.getpid()


def _raw(i: int) -> int:
    return i


def _emit(rows: list[dict[str, Any]], row: dict[str, Any]) -> None:
    rows.append(row)
    print(json.dumps(row), flush=True)


def _row(name: str, mode: str, workers: int, tasks: int, wall: float, compute: float,
         **extra: Any) -> dict[str, Any]:
    return {"name": name, "mode": mode, "workers": workers, "tasks": tasks,
            "wall_s": round(wall, 3), "tasks_per_s": round(tasks / wall, 1),
            "overhead_ms_per_task": round((wall * workers - compute) / tasks * 1e3, 3),
            "compute_s": round(compute, 3), "load_avg": round(os.getloadavg()[0], 2), **extra}


def _timed(fn: Any, tasks: list[Task], settings: Any, **kw: Any) -> float:
    t0 = time.perf_counter()
    res = run_campaign(fn, tasks, settings, **kw)
    wall = time.perf_counter() - t0
    assert res.ok, res.failures
    return wall


def _sweep_tasks(tmp: Path) -> tuple[Any, list[Task], dict[str, Any], int]:
    """The 1,000-point grid of benchmarks/sweep.py on 2 pairs x 3 trials, as campaign tasks."""
    from exo_codmp.campaign import file_sha256
    from exo_codmp.dataset import load_dataset
    from exo_codmp.evaluation.sweep import CHUNK_POINTS, grid_points, parse_range, sweep_task
    from sim_bench.synth import SynthConfig, write_synth

    data = tmp / "synth"
    write_synth(data, SynthConfig(pairs=2, trials=3, seed=0))
    ds = load_dataset(data)
    q, ll, c = grid_points(parse_range("0.5:0.95:0.05", "Q"), parse_range("0.02:0.2:0.02", "L"),
                           parse_range("0.0:0.45:0.05", "c"))
    tasks = []
    for t in sorted(ds.trials, key=lambda e: (e.pair, e.trial)):
        for a in range(0, q.size, CHUNK_POINTS):
            b = min(a + CHUNK_POINTS, q.size)
            tasks.append(Task(inputs={"dataset": str(data.resolve()),
                                      "data_sha256": file_sha256(data / t.file),
                                      "pair": t.pair, "trial": t.trial, "Q": q[a:b].tolist(),
                                      "L": ll[a:b].tolist(), "c": c[a:b].tolist()}))
    return sweep_task, tasks, {"cycles": 5, "method": "paper", "learner": None}, int(q.size)


def _bench_cpu(command: list[str]) -> tuple[float, int]:
    """CPU seconds (user + system) of a child process, and its exit status (the bench's
    verdict does not matter here, only what the run cost)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    rc = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime), rc


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trivial", type=int, default=2000, help="trivial tasks per mode")
    ap.add_argument("--workers", type=int, default=2, help="local processes / Dask workers")
    ap.add_argument("--no-sweep", action="store_true", help="skip the real sweep task")
    ap.add_argument("--no-bench", action="store_true", help="skip the bench run's CPU cost")
    args = ap.parse_args()
    rows: list[dict[str, Any]] = []
    W, N = args.workers, args.trivial
    triv = [Task(inputs={"i": i}) for i in range(N)]
    with tempfile.TemporaryDirectory(prefix="exo-codmp-campaign-bench-") as tmpdir:
        tmp = Path(tmpdir)
        _emit(rows, _row("trivial", "local", 1, N, _timed(trivial, triv, {}, jobs=1), 0.0))
        _emit(rows, _row("trivial", "local", W, N, _timed(trivial, triv, {}, jobs=W), 0.0))
        folder = CampaignFolder.open(tmp / "camp", command="bench-campaign")
        wall = _timed(trivial, triv[: N // 4], {}, jobs=1, folder=folder)
        _emit(rows, _row("trivial_resumable_folder", "local", 1, N // 4, wall, 0.0,
                         note="each result written and fsynced to the campaign folder"))
        sweep = None if args.no_sweep else _sweep_tasks(tmp)
        compute = 0.0
        if sweep is not None:
            fn, stasks, settings, points = sweep
            compute = _timed(fn, stasks, settings, jobs=1)  # in this process: the compute
            _emit(rows, _row("sweep_task", "local", 1, len(stasks), compute, compute,
                             grid_points=points, trials=6))
            _emit(rows, _row("sweep_task", "local", W, len(stasks),
                             _timed(fn, stasks, settings, jobs=W), compute,
                             grid_points=points, trials=6))
        from distributed import LocalCluster

        t0 = time.perf_counter()
        cluster = LocalCluster(host="127.0.0.1", processes=True, n_workers=W,
                               threads_per_worker=1, dashboard_address=None, silence_logs=50)
        startup = time.perf_counter() - t0
        try:
            addr = cluster.scheduler_address
            t0 = time.perf_counter()
            _timed(trivial, triv[:W], {}, scheduler=addr)  # warm: imports on the workers
            first = time.perf_counter() - t0
            t0 = time.perf_counter()
            _timed(warm, [Task(inputs={"i": i}) for i in range(4 * W)], {}, scheduler=addr)
            imports = time.perf_counter() - t0
            _emit(rows, {"name": "dask_startup", "mode": "dask", "workers": W,
                         "cluster_start_s": round(startup, 3),
                         "first_campaign_s": round(first, 3),
                         "worker_imports_s": round(imports, 3),
                         "load_avg": round(os.getloadavg()[0], 2)})
            from distributed import Client

            with Client(addr, set_as_default=False) as client:  # Dask alone: the floor
                t0 = time.perf_counter()
                client.gather(client.map(_raw, range(N), pure=False))
                _emit(rows, _row("trivial_dask_alone", "dask", W, N, time.perf_counter() - t0,
                                 0.0, note="client.map + gather, no campaign layer"))
            _emit(rows, _row("trivial", "dask", W, N, _timed(trivial, triv, {}, scheduler=addr),
                             0.0))
            if sweep is not None:
                fn, stasks, settings, points = sweep
                _emit(rows, _row("sweep_task", "dask", W, len(stasks),
                                 _timed(fn, stasks, settings, scheduler=addr), compute,
                                 grid_points=points, trials=6))
        finally:
            cluster.close()
    if not args.no_bench:
        exe = [sys.executable, "-m", "exo_codmp.cli"]
        run, rc = _bench_cpu([*exe, "bench", "nominal", "--bus", "lockstep", "--json"])
        start, _ = _bench_cpu([sys.executable, "-c", "import exo_codmp.cli, sim_bench.cli, "
                               "sim_bench.bench"])
        _emit(rows, {"name": "bench_run", "command": "exo-codmp bench nominal --bus lockstep "
                     "--json", "sim_duration_s": 60.0, "cpu_s": round(run, 2),
                     "startup_cpu_s": round(start, 2), "per_run_in_worker_cpu_s":
                     round(run - start, 2), "exit_status": rc,
                     "load_avg": round(os.getloadavg()[0], 2)})
    print(f"{'benchmark':<26} {'mode':<6} {'W':>2} {'tasks':>6} {'wall s':>8} {'tasks/s':>9} "
          f"{'overhead ms/task':>16}", file=sys.stderr)
    for r in rows:
        if "tasks" in r:
            print(f"{r['name']:<26} {r['mode']:<6} {r['workers']:>2} {r['tasks']:>6} "
                  f"{r['wall_s']:8.2f} {r['tasks_per_s']:9.1f} {r['overhead_ms_per_task']:16.3f}",
                  file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
