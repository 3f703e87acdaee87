"""Fuzzing the model-file, runtime-config, learner, CAN-profile and scenario loaders.

Every input is a valid file with structural mutations (wrong types, extra or deleted keys,
400-digit numbers, nesting 40 or 1000 deep, a 20 000-entry array) or byte damage
(truncation, a flipped or non-UTF-8 byte, BOM, CRLF, U+2028). Each target asserts: a valid
load, or the package's input error with one line naming the file; never another exception.
The model file and the runtime config go through the CLI in-process (``exo-codmp run --check``
on python-can's virtual bus: exit status 2 with exactly one line on stderr, or the check
runs); the others call their loader. ``slow`` runs the same targets on more inputs.
"""

from __future__ import annotations

import json
import random
import sys
import tempfile
from pathlib import Path
from typing import Any

import pytest
from fuzz_helpers import (
    NASTY_JSON,
    NASTY_TOML,
    RANDOMS,
    check_call,
    check_cli,
    dump_json,
    dump_toml,
    mutate_bytes,
    mutate_tree,
    write,
)
from hypothesis import given, settings

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "sim_bench" / "default_model.json"
FAST, SLOW = 40, 80


def _mutated(doc: Any, rnd: random.Random, nasty: list[Any], dump: Any) -> bytes:
    """Structural mutations, then (one time in three) byte damage as well."""
    text = dump(mutate_tree(doc, rnd, nasty, rnd.randint(1, 3)))
    raw = text.encode("utf-8")
    return mutate_bytes(raw, rnd) if rnd.random() < 0.35 else raw


# ------------------------------------------------------------------ model file, CLI
def _config_text(model: Path, channel: str) -> str:
    return f"""rate_hz = 1000.0
realtime = false
[bus]
interface = "virtual"
channel = "{channel}"
[actuator]
firmware_timeout_s = 0.025
[reference]
generator = "codmp"
model = {json.dumps(str(model))}
[controller]
solver = "closed_form"
[safety]
interaction_max_nm = 60.0
"""


def _model_target(rnd: random.Random) -> None:
    doc = json.loads(MODEL.read_text())
    with tempfile.TemporaryDirectory() as tmp:
        model = write(Path(tmp) / "model.json", _mutated(doc, rnd, NASTY_JSON, dump_json))
        cfg = write(Path(tmp) / "exo.toml", _config_text(model, "fuzz_model"))
        check_cli("model file (run --check)", ["run", "--config", str(cfg), "--check",
                                               "--listen", "0.01"], ["model.json"])


@settings(max_examples=FAST)
@given(rnd=RANDOMS)
def test_fuzz_model_file_through_the_cli(rnd: random.Random) -> None:
    _model_target(rnd)


@pytest.mark.slow
@settings(max_examples=SLOW)
@given(rnd=RANDOMS)
def test_fuzz_model_file_through_the_cli_slow(rnd: random.Random) -> None:
    _model_target(rnd)


# ------------------------------------------------------------------ runtime config, CLI
def _runtime_doc() -> dict[str, Any]:
    doc = tomllib.loads((REPO / "docs" / "examples" / "exo.toml").read_text())
    doc["realtime"] = False
    doc["bus"] = {"interface": "virtual", "channel": "fuzz_config"}
    doc["reference"]["model"] = str(MODEL)
    doc["model"]["urdf"] = str(REPO / "docs" / "examples" / "exo_only.urdf")
    return doc


def _config_target(rnd: random.Random) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        cfg = write(Path(tmp) / "exo.toml", _mutated(_runtime_doc(), rnd, NASTY_TOML,
                                                     dump_toml))
        check_cli("runtime config (run --check)", ["run", "--config", str(cfg), "--check",
                                                   "--listen", "0.01"], ["exo.toml"])


@settings(max_examples=FAST)
@given(rnd=RANDOMS)
def test_fuzz_runtime_config_through_the_cli(rnd: random.Random) -> None:
    _config_target(rnd)


@pytest.mark.slow
@settings(max_examples=SLOW)
@given(rnd=RANDOMS)
def test_fuzz_runtime_config_through_the_cli_slow(rnd: random.Random) -> None:
    _config_target(rnd)


# ------------------------------------------------------------------ library loaders
def _learner_target(rnd: random.Random) -> None:
    from exo_codmp.dmp import LearnerConfig

    cfg = LearnerConfig.improved()
    doc = {k: v for k, v in vars(cfg).items() if v is not None}
    with tempfile.TemporaryDirectory() as tmp:
        p = write(Path(tmp) / "learner.toml", _mutated(doc, rnd, NASTY_TOML, dump_toml))
        check_call("learner TOML", lambda: LearnerConfig.from_toml(p), "learner.toml")


def _profile_target(rnd: random.Random) -> None:
    from exo_codmp.hw.profiles import load_profile

    name = rnd.choice(["ak80-9_mit_v2", "interaction_torque", "thigh_imu", "foot_insole"])
    doc = tomllib.loads((REPO / "hw" / "can_profiles" / f"{name}.toml").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        p = write(Path(tmp) / "prof.toml", _mutated(doc, rnd, NASTY_TOML, dump_toml))
        check_call("CAN profile TOML", lambda: load_profile(p), "prof.toml")


def _scenario_target(rnd: random.Random) -> None:
    from sim_bench.scenario import load_scenario

    name = rnd.choice(["cadence-change", "stumble", "sensor-nan", "bus-off", "nominal"])
    doc = tomllib.loads((REPO / "sim_bench" / "scenarios" / f"{name}.toml").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        p = write(Path(tmp) / "scn.toml", _mutated(doc, rnd, NASTY_TOML, dump_toml))
        check_call("scenario TOML", lambda: load_scenario(p), "scn.toml")


def _dmp_target(rnd: random.Random) -> None:
    from exo_codmp.dmp import PeriodicDMP

    doc = json.loads(MODEL.read_text())["pairs"][0]["participants"]["P1"]["dmp"]
    with tempfile.TemporaryDirectory() as tmp:
        p = write(Path(tmp) / "dmp.json", _mutated(doc, rnd, NASTY_JSON, dump_json))
        check_call("DMP JSON", lambda: PeriodicDMP.load(p), "dmp.json")


LIBRARY_TARGETS = {"learner": _learner_target, "profile": _profile_target,
                   "scenario": _scenario_target, "dmp": _dmp_target}


@pytest.mark.parametrize("name", sorted(LIBRARY_TARGETS))
def test_fuzz_library_loaders(name: str) -> None:
    settings(max_examples=FAST)(given(rnd=RANDOMS)(LIBRARY_TARGETS[name]))()


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(LIBRARY_TARGETS))
def test_fuzz_library_loaders_slow(name: str) -> None:
    settings(max_examples=SLOW)(given(rnd=RANDOMS)(LIBRARY_TARGETS[name]))()
