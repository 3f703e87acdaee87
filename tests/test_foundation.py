"""The package foundation: errors, atomic writes, the CLI shell, and the layering."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from exo_codmp._atomic import atomic_write_text
from exo_codmp.cli import main
from exo_codmp.errors import ExoCodmpError, InputError
from exo_codmp.output_contract import MANIFEST_NAME, output_dir

REPO = Path(__file__).resolve().parents[1]


def test_input_error_is_one_line_and_names_the_place() -> None:
    err = InputError("not a number:\n 'abc'", source="d/t.csv", line=12, column="time_s")
    assert str(err) == "d/t.csv:12: column 'time_s': not a number: 'abc'"
    assert isinstance(err, ExoCodmpError) and isinstance(err, ValueError)
    assert str(InputError("bad", key="a.b")) == "key 'a.b': bad"


def test_atomic_write_replaces_whole_file(tmp_path: Path) -> None:
    target = tmp_path / "x.json"
    target.write_text("old")
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["x.json"]


def test_output_dir_keeps_old_folder_on_failure(tmp_path: Path) -> None:
    out = tmp_path / "out"
    with pytest.raises(RuntimeError), output_dir(out, command="t") as tmp:
        (tmp / "half.txt").write_text("partial")
        raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    with output_dir(out, command="t") as tmp:
        (tmp / "first.txt").write_text("complete")
    with pytest.raises(RuntimeError), output_dir(out, command="t") as tmp:
        (tmp / "half.txt").write_text("partial")
        raise RuntimeError("boom")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST_NAME, "first.txt"]
    with output_dir(out, command="t") as tmp:
        (tmp / "new.txt").write_text("complete")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST_NAME, "new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_cli_without_command_exits_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 2


def test_cli_version() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "exo_codmp", "--version"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0 and proc.stdout.startswith("exo-codmp ")


# Each layer, imported alone in a fresh interpreter, must not pull in what is above it.
LAYERS = {
    "exo_codmp.dmp": ["can", "pinocchio", "osqp", "exo_codmp.hw", "exo_codmp.model",
                      "exo_codmp.control", "exo_codmp.runtime", "sim_bench"],
    "exo_codmp.signals": ["can", "pinocchio", "osqp", "exo_codmp.hw", "exo_codmp.runtime",
                          "sim_bench"],
    "exo_codmp.model": ["can", "exo_codmp.hw", "exo_codmp.runtime", "sim_bench"],
    "exo_codmp.control": ["can", "exo_codmp.hw", "exo_codmp.runtime", "sim_bench"],
    "exo_codmp.safety": ["can", "pinocchio", "osqp", "exo_codmp.hw", "exo_codmp.runtime",
                         "sim_bench"],
    "exo_codmp.hw": ["pinocchio", "osqp", "exo_codmp.dmp", "exo_codmp.model",
                     "exo_codmp.control", "exo_codmp.runtime", "sim_bench"],
    "exo_codmp.runtime": ["sim_bench"],
    "exo_codmp.cli": ["sim_bench", "can", "pinocchio", "osqp", "matplotlib"],
}


@pytest.mark.parametrize("module", sorted(LAYERS))
def test_layering(module: str) -> None:
    try:
        __import__(module)
    except ModuleNotFoundError as err:
        if err.name == module:
            pytest.fail(f"layer {module} does not exist")
        raise
    forbidden = LAYERS[module]
    code = (
        f"import sys, {module}\n"
        f"bad = [m for m in {forbidden!r} if m in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, check=True)
    assert proc.stdout.strip() == "", f"{module} imports {proc.stdout.strip()}"


def test_only_the_runtime_reads_the_wall_clock() -> None:
    patterns = ("time.time(", "time.monotonic(", "time.perf_counter(", "datetime.now(",
                "time.sleep(", "monotonic_ns(", "perf_counter_ns(")
    offenders = []
    for path in (REPO / "exo_codmp").rglob("*.py"):
        rel = path.relative_to(REPO / "exo_codmp")
        if rel.parts[0] == "runtime":
            continue
        text = path.read_text()
        offenders += [f"{rel}: {p}" for p in patterns if p in text]
    assert offenders == []


def test_package_never_imports_sim_bench() -> None:
    hits = [str(p.relative_to(REPO)) for p in (REPO / "exo_codmp").rglob("*.py")
            if "import sim_bench" in p.read_text() or "from sim_bench" in p.read_text()]
    assert hits == []
