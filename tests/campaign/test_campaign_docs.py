"""The commands of docs/campaigns.md, run as documented: a ``dask scheduler`` and a
``dask worker`` as processes on 127.0.0.1 (a free port in place of 8786; torn down by the
test), a cohort fit submitted to them, and the resumable sweep on local processes."""

from __future__ import annotations

import os
import shlex
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("distributed", reason="dask.distributed not installed (the cluster extra)")

from campaign_helpers import REPO, poll, script_env  # type: ignore[import-not-found]

DOC = REPO / "docs" / "campaigns.md"


def _doc_lines(prefix: str) -> list[str]:
    return [ln.strip() for ln in DOC.read_text().splitlines() if ln.startswith(prefix)]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _listening(port: int) -> bool:
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.2):
            return True
    except OSError:
        return False


@pytest.fixture
def documented_cluster() -> Iterator[str]:
    (sched_line,) = _doc_lines("dask scheduler --host 127.0.0.1")
    (worker_line,) = _doc_lines("dask worker tcp://127.0.0.1:8786")
    port = _free_port()
    procs: list[subprocess.Popen[bytes]] = []

    def start(line: str) -> None:
        argv = shlex.split(line.replace("8786", str(port)))
        procs.append(subprocess.Popen([sys.executable, "-m", *argv], env=script_env(),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                      start_new_session=True))

    try:
        start(sched_line)
        poll(lambda: _listening(port), "the scheduler", deadline_s=60.0)
        start(worker_line)
        from distributed import Client

        with Client(f"tcp://127.0.0.1:{port}", set_as_default=False) as c:
            c.wait_for_workers(2, timeout=90)
        yield f"tcp://127.0.0.1:{port}"
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def _exo(argv: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "exo_codmp.cli", *argv], cwd=cwd,
                          env=script_env(), capture_output=True, text=True, timeout=180)


@pytest.mark.slow
def test_the_documented_cluster_commands_run(
    documented_cluster: str, two_datasets: tuple[Path, Path], tmp_path: Path
) -> None:
    a, b = two_datasets
    (cohort,) = [ln for ln in _doc_lines("exo-codmp fit DATASET_A DATASET_B --out cohort")
                 if "--scheduler" in ln]
    argv = shlex.split(cohort.replace("tcp://10.0.0.5:8786", documented_cluster))[1:]
    argv = [str(a) if w == "DATASET_A" else str(b) if w == "DATASET_B" else w for w in argv]
    out = _exo(argv, tmp_path)
    assert out.returncode == 0, out.stderr
    assert "2 datasets, 0 reused, 2 computed, 0 failed" in out.stderr
    assert len((tmp_path / "cohort" / "cohort.csv").read_text().splitlines()) == 9
    (sweep,) = _doc_lines("exo-codmp sweep DATASET")
    argv = [str(a) if w == "DATASET" else w for w in shlex.split(sweep)[1:]]
    out = _exo(argv, tmp_path)
    assert out.returncode == 0, out.stderr
    assert "2 tasks, 0 reused, 2 computed, 0 failed" in out.stderr
    assert len((tmp_path / "sweep-run" / "surface.csv").read_text().splitlines()) == 1 + 32
