"""The public API of exo_codmp.dmp (its __all__), and the quick-start example."""

from __future__ import annotations

import ast
import inspect
import subprocess
import sys
from pathlib import Path

import exo_codmp
import exo_codmp.dmp as dmp_pkg


def _source_docstring(repo_root: Path, obj: object) -> str | None:
    """The docstring of ``obj``'s top-level definition in the checkout's source (the compiled
    core's native classes and functions carry no ``__doc__`` at run time)."""
    module = getattr(obj, "__module__", "")
    tree = ast.parse((repo_root / (module.replace(".", "/") + ".py")).read_text())
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)) and node.name == obj.__name__:
            return ast.get_docstring(node)
    return None


def test_dmp_public_names_exist_and_are_documented(repo_root: Path) -> None:
    assert exo_codmp.PeriodicDMP is dmp_pkg.PeriodicDMP
    for name in dmp_pkg.__all__:  # each public name documents itself (not the package)
        assert hasattr(dmp_pkg, name), name
        obj = getattr(dmp_pkg, name)
        if callable(obj):
            assert inspect.getdoc(obj) or _source_docstring(repo_root, obj), \
                f"{name} has no docstring"
    sig = inspect.signature(dmp_pkg.PeriodicDMP.fit)
    assert list(sig.parameters) == ["self", "t_s", "y", "period_s", "method", "check_whole"]
    assert sig.parameters["check_whole"].kind is inspect.Parameter.KEYWORD_ONLY
    assert sig.parameters["method"].default == "lwr"
    sig = inspect.signature(dmp_pkg.PeriodicDMP.step)
    assert list(sig.parameters)[:4] == ["self", "dt", "C", "C_dot"]
    sig = inspect.signature(dmp_pkg.baseline_predict)
    assert list(sig.parameters)[:4] == ["t_s", "y", "cycles", "method"]
    sig = inspect.signature(dmp_pkg.CoDMPLearner.run_grid)
    assert list(sig.parameters)[-3:] == ["Q", "L", "c"]


def test_dmp_quickstart_example_runs(repo_root, tmp_path) -> None:
    proc = subprocess.run(
        [sys.executable, str(repo_root / "docs" / "examples" / "dmp_quickstart.py")],
        capture_output=True, text=True, timeout=120, cwd=tmp_path, check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert "global: period 1.1000 s" in proc.stdout and "RMSE 0.0095 deg" in proc.stdout
    assert "lwr   :" in proc.stdout and "reloaded bit-exact: True" in proc.stdout
