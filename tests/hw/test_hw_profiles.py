"""The profile loader: every shipped profile loads; a corpus of bad profiles is rejected with
a one-line message naming the file and the key; lookup by path, by name, by env path."""

from __future__ import annotations

import copy
import dataclasses
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import tomli_w

from exo_codmp.errors import InputError
from exo_codmp.hw import (
    ActuatorProfile,
    ProfileError,
    SensorProfile,
    list_profiles,
    load_actuator_profile,
    load_profile,
    load_sensor_profile,
    profile_search_path,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def _good(profiles_dir: Path, name: str) -> dict[str, Any]:
    return tomllib.loads((profiles_dir / f"{name}.toml").read_text())


def test_every_shipped_profile_loads_and_has_a_dbc(profiles_dir: Path) -> None:
    infos = list_profiles()
    assert len(infos) >= 12
    for info in infos:
        prof = load_profile(info.path)
        assert prof.name == info.name == info.path.stem
        assert info.path.with_suffix(".dbc").is_file()
        assert prof.sources, "every profile cites its sources"
        assert isinstance(prof, ActuatorProfile if info.kind == "actuator" else SensorProfile)


def test_lookup_by_name_path_and_env(tmp_path: Path, profiles_dir: Path,
                                     monkeypatch: pytest.MonkeyPatch) -> None:
    by_name = load_actuator_profile("ak80-9_mit_v2")
    by_path = load_actuator_profile(profiles_dir / "ak80-9_mit_v2.toml")
    # the same profile; from a non-editable install, by name finds the installed copy
    assert dataclasses.replace(by_name, path=by_path.path) == by_path
    # the folder it was found in: the checkout's, or an installed copy of it
    assert by_name.path.parent.resolve() in [p.resolve() for p in profile_search_path()]
    data = _good(profiles_dir, "ak80-9_mit_v2")
    data["name"] = "my_knee"
    data["ids"]["default_motor_id"] = 4
    (tmp_path / "my_knee.toml").write_text(tomli_w.dumps(data))
    with pytest.raises(ProfileError, match="no profile named 'my_knee'"):
        load_actuator_profile("my_knee")
    monkeypatch.setenv("EXO_CODMP_PROFILE_PATH", str(tmp_path))
    mine = load_actuator_profile("my_knee")
    assert mine.default_motor_id == 4 and mine.path == tmp_path / "my_knee.toml"
    assert "my_knee" in {i.name for i in list_profiles()}
    # the env folder comes first: it may shadow a shipped profile
    (tmp_path / "ak80-9_mit_v2.toml").write_text(tomli_w.dumps(data))
    assert load_actuator_profile("ak80-9_mit_v2").default_motor_id == 4


def test_installed_data_package_is_searched(tmp_path: Path, profiles_dir: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """A non-editable install puts the profiles in the package ``exo_codmp_profiles``."""
    pkg = tmp_path / "site" / "exo_codmp_profiles"
    pkg.mkdir(parents=True)
    data = _good(profiles_dir, "interaction_torque")
    data["name"] = "installed_only"
    (pkg / "installed_only.toml").write_text(tomli_w.dumps(data))
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    importlib.invalidate_caches()
    assert load_sensor_profile("installed_only").path == pkg / "installed_only.toml"
    assert pkg in profile_search_path()


def test_kind_mismatch_rejected() -> None:
    with pytest.raises(ProfileError, match="sensor profile"):
        load_actuator_profile("interaction_torque")
    with pytest.raises(ProfileError, match="actuator profile"):
        load_sensor_profile("ak80-9_mit_v2")


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def f(d: dict[str, Any]) -> None:
        *head, last = path.split(".")
        for k in head:
            d = d[int(k)] if k.isdigit() else d[k]  # type: ignore[index]
        d[last] = value
    return f


def _del(path: str) -> Callable[[dict[str, Any]], None]:
    def f(d: dict[str, Any]) -> None:
        *head, last = path.split(".")
        for k in head:
            d = d[int(k)] if k.isdigit() else d[k]  # type: ignore[index]
        del d[last]
    return f


ACTUATOR_CORPUS = [
    ("missing_key", _del("command.t_range_nm"), "command.t_range_nm", "missing key"),
    ("missing_table", _del("timing"), "timing", "missing key"),
    ("unknown_key", _set("reply.temprature", "raw"), "reply.temprature", "unknown key"),
    ("unknown_top_key", _set("colour", "red"), "colour", "unknown key"),
    ("wrong_type_str", _set("command.layout", 3), "command.layout", "must be a string"),
    ("wrong_type_int", _set("ids.default_motor_id", "1"), "ids.default_motor_id",
     "must be an integer"),
    ("wrong_type_bool", _set("ids.command_extended", 0), "ids.command_extended",
     "true or false"),
    ("wrong_type_range", _set("command.kp_range", [0, "500"]), "command.kp_range",
     "must be a finite number, got str"),
    ("inverted_range", _set("command.p_range_rad", [12.5, -12.5]), "command.p_range_rad",
     "inverted"),
    ("empty_range", _set("command.kd_range", [5.0, 5.0]), "command.kd_range", "inverted"),
    ("unknown_layout", _set("command.layout", "mit_v9"), "command.layout", "unknown layout"),
    ("unknown_reply_layout", _set("reply.layout", "servo"), "reply.layout", "unknown layout"),
    ("unknown_convention", _set("command.float_convention", "round"),
     "command.float_convention", "must be one of"),
    ("bad_policy", _set("command.out_of_range", "ignore"), "command.out_of_range",
     "must be one of"),
    ("bad_dlc", _set("reply.dlc", 5), "reply.dlc", "6, 7 or 8"),
    ("dlc_vs_accept", _set("reply.accept_dlc", [6]), "reply.accept_dlc", "includes reply.dlc"),
    ("temperature_without_byte6", _set("reply.byte6", "none"), "reply.temperature",
     "exactly when"),
    ("bad_temperature", _set("reply.temperature", "kelvin"), "reply.temperature",
     "must be one of"),
    ("axis", _set("mechanics.axis_direction", 2), "mechanics.axis_direction", "1 or -1"),
    ("gear", _set("mechanics.gear_ratio", 0), "mechanics.gear_ratio", "> 0"),
    ("blackout", _set("timing.zero_blackout_s", -1), "timing.zero_blackout_s", ">= 0"),
    ("motor_id", _set("ids.default_motor_id", 300), "ids.default_motor_id", "0..255"),
    ("error_codes", _set("reply.error_codes", {"x": "bad"}), "reply.error_codes.x",
     "not an integer"),
    ("no_code_0", _set("reply.error_codes", {"1": "hot"}), "reply.error_codes", "code 0"),
    ("servo_mode", _set("mode", "servo"), "mode", "only MIT"),
    ("nan", _set("mechanics.gear_ratio", float("nan")), "mechanics.gear_ratio", "finite"),
    ("current_without_range", _set("reply.torque_field", "current"), "reply.current_range_a",
     "exactly when"),
]


@pytest.mark.parametrize(("case", "mutate", "key", "text"), ACTUATOR_CORPUS,
                         ids=[c[0] for c in ACTUATOR_CORPUS])
def test_bad_actuator_profile_rejected(case: str, mutate: Callable[[dict[str, Any]], None],
                                       key: str, text: str, tmp_path: Path,
                                       profiles_dir: Path) -> None:
    data = copy.deepcopy(_good(profiles_dir, "ak80-9_mit_v2"))
    mutate(data)
    path = tmp_path / f"{case}.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(ProfileError) as ei:
        load_actuator_profile(path)
    err = ei.value
    assert isinstance(err, InputError)
    assert err.key == key and err.source == str(path)
    msg = str(err)
    assert "\n" not in msg and str(path) in msg and repr(key) in msg and text in msg, msg


SENSOR_CORPUS = [
    ("missing_signal_key", _del("signals.0.scale"), "signals[0].scale", "missing key"),
    ("unknown_signal_key", _set("signals.0.colour", 1), "signals[0].colour", "unknown key"),
    ("overlap", _set("signals.1.start_byte", 1), "signals[1].start_byte", "used twice"),
    ("past_dlc", _set("frame.dlc", 3), "signals[2].start_byte", "does not fit"),
    ("bits", _set("signals.0.bits", 12), "signals[0].bits", "8, 16 or 32"),
    ("range_too_wide", _set("signals.0.max", 400.0), "signals[0].max", "exceeds"),
    ("inverted", _set("signals.0.min", 500.0), "signals[0].min", "inverted"),
    ("no_counter", _set("frame.counter_signal", "cnt"), "frame.counter_signal", "no signal"),
    ("byte_order", _set("frame.byte_order", "middle"), "frame.byte_order", "must be one of"),
    ("dlc", _set("frame.dlc", 9), "frame.dlc", "1..8"),
    ("wrong_schema", _set("schema", "exo_codmp.sensor/9"), "schema", "unknown schema"),
    ("kind_schema", _set("kind", "actuator"), "kind", "does not match"),
]


@pytest.mark.parametrize(("case", "mutate", "key", "text"), SENSOR_CORPUS,
                         ids=[c[0] for c in SENSOR_CORPUS])
def test_bad_sensor_profile_rejected(case: str, mutate: Callable[[dict[str, Any]], None],
                                     key: str, text: str, tmp_path: Path,
                                     profiles_dir: Path) -> None:
    data = copy.deepcopy(_good(profiles_dir, "interaction_torque"))
    mutate(data)
    path = tmp_path / f"{case}.toml"
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(ProfileError) as ei:
        load_profile(path)
    assert ei.value.key == key and str(path) in str(ei.value) and text in str(ei.value), \
        str(ei.value)


def test_unreadable_and_invalid_files(tmp_path: Path) -> None:
    with pytest.raises(ProfileError, match="no such profile file"):
        load_profile(tmp_path / "absent.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("schema = 'exo_codmp.actuator/1'\nkind = [\n")
    with pytest.raises(ProfileError, match="invalid TOML") as ei:
        load_profile(bad)
    assert "\n" not in str(ei.value)
    none = tmp_path / "none.toml"
    none.write_text("kind = 'actuator'\n")
    with pytest.raises(ProfileError) as ei:
        load_profile(none)
    assert ei.value.key == "schema"
