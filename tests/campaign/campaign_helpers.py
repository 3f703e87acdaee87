"""Helpers of the campaign tests: run the client script, poll files with a deadline (a module
of its own name: every test folder has a conftest, so ``from conftest import`` is ambiguous)."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def python_path() -> list[str]:
    """What a client or worker process needs on its path: these tasks, and this checkout when
    exo_codmp is imported from it (not when an installed, e.g. compiled, build is tested)."""
    import exo_codmp

    here = [str(HERE)]
    if Path(exo_codmp.__file__).resolve().is_relative_to(REPO):
        here.append(str(REPO))
    return here


def script_env() -> dict[str, str]:
    """The environment of a client or worker process (:func:`python_path` first)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        python_path() + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def start_script(folder: Path, n: int, *extra: str) -> subprocess.Popen[str]:
    """The campaign client as its own process group (killed whole, pool workers included)."""
    return subprocess.Popen(
        [sys.executable, str(HERE / "campaign_script.py"), str(folder), str(n), *extra],
        env=script_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)


def run_script(folder: Path, n: int, *extra: str, timeout_s: float = 60.0
               ) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(HERE / "campaign_script.py"), str(folder), str(n), *extra],
        env=script_env(), capture_output=True, text=True, timeout=timeout_s)


def poll(predicate: Callable[[], bool], what: str, deadline_s: float = 30.0) -> None:
    """Wait until ``predicate()`` holds (checked every 10 ms), fail after ``deadline_s``."""
    end = time.monotonic() + deadline_s
    while not predicate():
        if time.monotonic() > end:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.01)


def records(folder: Path) -> dict[str, bytes]:
    """The campaign's finished task records, by file name."""
    tdir = folder / "tasks"
    return {p.name: p.read_bytes() for p in sorted(tdir.glob("*.json"))}
