"""The two builds: pure Python (the default) and the compiled core (``EXO_CODMP_COMPILE=1``).

The whole suite runs against both in CI (.ci/run); these tests check the build itself: the
list of compiled modules, that a run is wholly one build or the other, and the build
backend's switches.
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import os
import re
from pathlib import Path

import pytest

from exo_codmp.build_info import compiled_core, compiled_modules

REPO = Path(__file__).resolve().parents[1]


def _listed() -> list[str]:
    """``MYPYC_MODULES`` of setup.py, as module names."""
    tree = ast.parse((REPO / "setup.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "MYPYC_MODULES" for t in node.targets):
            paths = ast.literal_eval(node.value)
            return [p.removesuffix(".py").replace("/", ".") for p in paths]
    raise AssertionError("setup.py has no MYPYC_MODULES")


def _backend():  # type: ignore[no-untyped-def]
    spec = importlib.util.spec_from_file_location(
        "exo_codmp_backend_under_test", REPO / "_build" / "exo_codmp_backend.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_compiled_modules_exist_and_can_be_compiled() -> None:
    names = _listed()
    assert len(names) == len(set(names)) and "exo_codmp.runtime.controller" in names
    for name in names:
        path = REPO / (name.replace(".", "/") + ".py")
        assert path.is_file(), name
        # mypyc cannot compile a runtime-checkable Protocol (runtime/clock.py keeps Clock)
        assert not re.search(r"^@runtime_checkable", path.read_text(), re.M), name


def test_a_run_is_wholly_one_build() -> None:
    names = _listed()
    for name in names:
        importlib.import_module(name)
    compiled = set(compiled_modules(("exo_codmp", "sim_bench")))
    assert compiled <= set(names)  # nothing compiled that is not listed
    assert compiled in (set(), set(names)), "a partial build: some listed modules are .py"
    assert compiled_core() == bool(compiled)
    expect = os.environ.get("EXO_CODMP_EXPECT_COMPILED")
    if expect is not None:  # CI says which build it installed
        assert bool(compiled) == (expect == "1")


@pytest.mark.parametrize(("value", "on"), [("1", True), ("yes", True), (" ON ", True),
                                           ("", False), ("0", False), ("no", False)])
def test_the_compile_switch(monkeypatch: pytest.MonkeyPatch, value: str, on: bool) -> None:
    backend = _backend()
    monkeypatch.setenv("EXO_CODMP_COMPILE", value)
    assert backend.compile_requested() is on
    assert (backend.MYPYC_REQUIREMENT in backend._extra()) is on
    assert all((req in backend._extra()) is on for req in backend.COMPILE_TYPE_REQUIREMENTS)


def test_the_compiled_build_asks_for_the_runtime_pins_it_takes_types_from() -> None:
    """The isolated build environment gets numpy and python-can at the runtime's specifiers.

    Without numpy there, mypyc rejects ``NDArray`` aliases and a fresh ``EXO_CODMP_COMPILE=1
    pip install .`` fails; with a different specifier, the compiled core could be checked
    against types the runtime never installs.
    """
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10
        import tomli as tomllib  # type: ignore[no-redef]

    deps = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["dependencies"]
    runtime = {d.split(";")[0].split("#")[0].strip().replace(" ", "") for d in deps}
    wanted = _backend().COMPILE_TYPE_REQUIREMENTS
    assert wanted and set(wanted) <= runtime, (wanted, runtime)
    assert any(req.startswith("numpy") for req in wanted)


def test_an_editable_compiled_install_is_refused(monkeypatch: pytest.MonkeyPatch,
                                                 tmp_path: Path) -> None:
    backend = _backend()
    monkeypatch.setenv("EXO_CODMP_COMPILE", "1")
    with pytest.raises(SystemExit, match="editable"):
        backend.build_editable(str(tmp_path))
    assert list(tmp_path.iterdir()) == []


def test_the_sdist_carries_the_build_backend(monkeypatch: pytest.MonkeyPatch,
                                             tmp_path: Path) -> None:
    """pyproject.toml names an in-tree backend: without it an sdist could not be built from."""
    import tarfile

    backend = _backend()
    monkeypatch.delenv("EXO_CODMP_COMPILE", raising=False)
    monkeypatch.chdir(REPO)
    name = backend.build_sdist(str(tmp_path))
    with tarfile.open(tmp_path / name) as tar:
        members = {m.split("/", 1)[1] for m in tar.getnames() if "/" in m}
    assert {"_build/exo_codmp_backend.py", "setup.py", "pyproject.toml",
            "hw/can_profiles/ak80-9_mit_v2.toml"} <= members
