"""Every mistake one line, exit status 2: the cases of issue 13, through the CLI in-process.

Each case is what a user did wrong; each asserts exit status 2 and exactly one line on stderr
that names the file and the exact field (or the argument). Plus: plug-ins by name only
(``[reference] generator = "subprocess:run"`` is refused without ``allow_import_path``) and
the last-resort guard for a bug (one line naming it, exit 1; ``EXO_CODMP_DEBUG=1``: the
traceback).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from fuzz_helpers import run_cli

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "sim_bench" / "default_model.json"


def one_line(argv: list[str], *needles: str) -> str:
    rc, _out, err = run_cli(argv)
    lines = err.splitlines()
    assert rc == 2 and len(lines) == 1, (rc, err)
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def model_with(tmp_path: Path, edit: Any) -> Path:
    doc = json.loads(MODEL.read_text())
    edit(doc)
    p = tmp_path / "model.json"
    p.write_text(json.dumps(doc))
    return p


def config(tmp_path: Path, reference: str = "", extra: str = "") -> Path:
    p = tmp_path / "exo.toml"
    # run needs the unit's firmware CAN timeout stated (docs/deploying.md)
    if "[actuator]" in extra:
        extra = extra.replace("[actuator]\n", "[actuator]\nfirmware_timeout_s = 0.025\n", 1)
    else:  # after extra: its own keys belong to the [safety] table above it
        extra = f"{extra}\n[actuator]\nfirmware_timeout_s = 0.025\n"
    p.write_text(f"""rate_hz = 1000.0
realtime = false
[bus]
interface = "virtual"
channel = "one_line_{tmp_path.name}"
[reference]
{reference or f'generator = "codmp"{chr(10)}model = {json.dumps(str(MODEL))}'}
[controller]
solver = "closed_form"
[safety]
interaction_max_nm = 60.0
{extra}""")
    return p


# ------------------------------------------------------------------ bench arguments
@pytest.mark.slow  # two real processes (the bench child): ~3 s alone, more on a loaded machine
def test_bench_on_a_socketcan_channel_that_does_not_exist_is_one_line() -> None:
    # a real process: the bench child's own stderr must stay quiet too
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-m", "exo_codmp", "bench", "nominal", "--bus",
                           "socketcan:vcan9"], capture_output=True, text=True, env=env,
                          timeout=600, check=False)  # a loaded machine starves it
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert "--bus" in lines[0] and "vcan9" in lines[0]


def test_bench_can_log_of_an_unknown_format_is_one_line(tmp_path: Path) -> None:
    log = tmp_path / "x.xyz"
    one_line(["bench", "--can-log", str(log)], "--can-log", ".xyz", ".asc")
    assert not log.exists()


@pytest.mark.parametrize("bus", ["udp_multicast", "socketcan:vcan9"])
def test_bench_record_on_a_two_process_bus_is_refused_not_ignored(tmp_path: Path,
                                                                  bus: str) -> None:
    out = tmp_path / "session"
    one_line(["bench", "--bus", bus, "--record", str(out)], "--record", "lockstep")
    assert not out.exists()


def test_run_check_listen_must_be_positive(tmp_path: Path) -> None:
    one_line(["run", "--config", str(config(tmp_path)), "--check", "--listen", "-1"],
             "--listen")


# ------------------------------------------------------------------ model files
@pytest.mark.parametrize(("edit", "key", "what"), [
    (lambda d: d["learner"].update(Q="high"), "learner.Q", "number"),
    (lambda d: d["learner"].update(n_basis=True), "learner.n_basis", "integer"),
    (lambda d: d["pairs"][0].pop("ilc"), "pairs[0].ilc", "missing key"),
    (lambda d: d["pairs"][0]["participants"]["P1"]["dmp"].update(period_s=-1.0),
     "pairs[0].participants.P1.dmp.period_s", "> 0"),
    (lambda d: d["pairs"][0]["participants"]["P1"]["dmp"].update(alpha="8.0"),
     "pairs[0].participants.P1.dmp.alpha", "must be a number"),
    (lambda d: d["pairs"][0]["participants"]["P2"]["dmp"].update(goal=True),
     "pairs[0].participants.P2.dmp.goal", "must be a number"),
    (lambda d: d["pairs"][0]["participants"]["P1"]["dmp"]["state"].update(phase=10**400),
     "pairs[0].participants.P1.dmp.state.phase", "finite"),
    (lambda d: d["pairs"][0]["participants"]["P1"].update(mass_kg="70"),
     "pairs[0].participants.P1.mass_kg", "wrong type str"),
    (lambda d: d["pairs"][0]["participants"]["P1"].update(colour="red"),
     "pairs[0].participants.P1.colour", "unknown key"),
    (lambda d: d["pairs"][0]["participants"]["P1"]["dmp"].update(weights=[0.0] * 100000),
     "pairs[0].participants.P1.dmp.weights", "entries"),
])
def test_a_bad_model_file_names_the_exact_field(tmp_path: Path, edit: Any, key: str,
                                                what: str) -> None:
    model = model_with(tmp_path, edit)
    one_line(["bench", "--model", str(model)], "model.json", f"key '{key}'", what)


@pytest.mark.parametrize(("text", "what"), [
    ("[" * 100000 + "]" * 100000, "nested deeper"),
    (b'{"format": "exo-codmp/model", "dataset": "\xff"}', "not UTF-8"),
    ('{"format": "exo-codmp/model", "version": NaN}', "NaN"),
    ("", "empty"),
])
def test_a_broken_model_file_is_one_line(tmp_path: Path, text: str | bytes, what: str) -> None:
    p = tmp_path / "model.json"
    p.write_bytes(text if isinstance(text, bytes) else text.encode())
    one_line(["bench", "--model", str(p)], "model.json", what)


# ------------------------------------------------------------------ configs and scenarios
def test_a_bus_python_can_does_not_know_names_the_config(tmp_path: Path) -> None:
    p = config(tmp_path)
    p.write_text(p.read_text().replace('interface = "virtual"', 'interface = "wirtual"'))
    one_line(["run", "--config", str(p), "--check"], "exo.toml", "key 'bus.interface'",
             "wirtual")


def test_an_unknown_profile_names_the_config(tmp_path: Path) -> None:
    p = config(tmp_path, extra='[actuator]\nprofile = "ak99"\n')
    one_line(["run", "--config", str(p), "--check"], "exo.toml", "key 'actuator.profile'",
             "ak99")


@pytest.mark.parametrize(("extra", "key", "what"), [
    ("tau_max_nm = true\n", "safety.tau_max_nm", "finite number"),
    ("tau_max_nm = \"12\"\n", "safety.tau_max_nm", "finite number"),
    ("fade_out_s = 1" + "0" * 400 + "\n", "safety.fade_out_s", "out of range"),
    ("deep = " + "[" * 1000 + "]" * 1000 + "\n", None, "nested deeper"),
])
def test_a_bad_runtime_config_names_the_exact_field(tmp_path: Path, extra: str,
                                                    key: str | None, what: str) -> None:
    needles = ["exo.toml", what] + ([f"key '{key}'"] if key else [])
    one_line(["run", "--config", str(config(tmp_path, extra=extra)), "--check"], *needles)


def test_a_non_utf8_config_names_its_line(tmp_path: Path) -> None:
    p = config(tmp_path)
    p.write_bytes(p.read_bytes().replace(b"realtime", b"realt\xffime"))
    one_line(["run", "--config", str(p), "--check"], "exo.toml:2", "not UTF-8")


def test_an_event_kind_of_the_wrong_type_is_one_line(tmp_path: Path) -> None:
    p = tmp_path / "scn.toml"
    p.write_text('[scenario]\nname = "x"\nduration_s = 5.0\nseed = 1\n'
                 '[[events]]\nkind = ["cadence"]\nstart_s = 1.0\nparams = { scale = 1.2 }\n')
    one_line(["bench", str(p)], "scn.toml", "key 'events[0].kind'", "unknown event kind")


# ------------------------------------------------------------------ the Co-DMP options table
@pytest.mark.parametrize(("option", "key", "what"), [
    ("ilc_Q = 1.5", "reference.options.ilc_Q", "<= 1.0"),
    ("stride_window = 2.0", "reference.options.stride_window", "integer"),
    ("thigh_phase = 1", "reference.options.thigh_phase", "true or false"),
    ("e_max_n = -1", "reference.options.e_max_n", "> 0.0"),
    ("colour = 'red'", "reference.options.colour", "unknown key"),
    ("thigh_options = { n_bins = 4 }", "reference.options.thigh_options.n_bins", ">= 8"),
    ("forcing_table = 8", "reference.options.forcing_table", "64"),
])
def test_a_bad_codmp_option_is_one_line_naming_its_dotted_key(
        tmp_path: Path, option: str, key: str, what: str) -> None:
    cfg = config(tmp_path, reference=f'generator = "codmp"\nmodel = {json.dumps(str(MODEL))}\n'
                 f"[reference.options]\n{option}\n")
    one_line(["run", "--config", str(cfg), "--check"], "exo.toml", f"key '{key}'", what)


# ------------------------------------------------------------------ plug-ins by name only
def test_a_code_path_as_generator_is_refused_without_the_opt_in(tmp_path: Path) -> None:
    marker = tmp_path / "ran"
    cfg = config(tmp_path, reference='generator = "subprocess:run"\n'
                 f'[reference.options]\nargs = ["touch", {json.dumps(str(marker))}]\n')
    line = one_line(["run", "--config", str(cfg), "--check"], "exo.toml",
                    "key 'reference.generator'", "allow_import_path")
    assert "subprocess:run" in line
    assert not marker.exists()  # nothing was imported or called


def test_run_check_prints_which_code_it_loads(tmp_path: Path) -> None:
    rc, out, err = run_cli(["run", "--config", str(config(tmp_path)), "--check",
                            "--listen", "0.01"])
    assert rc != 2, err
    assert out.splitlines()[0].startswith(
        "reference generator: codmp -> exo_codmp.runtime.codmp_reference:codmp_factory ("), out


def test_a_code_path_loads_with_the_documented_opt_in(tmp_path: Path) -> None:
    cfg = config(tmp_path, reference='generator = "exo_codmp.runtime.reference:fourier_factory"'
                 '\nallow_import_path = true\n[reference.options]\na = [0.5, 0.1]\n'
                 'b = [0.0, 0.2]\n')
    rc, out, err = run_cli(["run", "--config", str(cfg), "--check", "--listen", "0.01"])
    assert rc != 2, err
    assert out.splitlines()[0] == (
        "reference generator: exo_codmp.runtime.reference:fourier_factory -> "
        "exo_codmp.runtime.reference:fourier_factory (import path)"), out


# ------------------------------------------------------------------ a bug: one line, exit 1
def test_an_unexpected_exception_is_one_line_naming_it(monkeypatch: pytest.MonkeyPatch,
                                                       tmp_path: Path) -> None:
    import exo_codmp.cli.inspect as inspect_cmd

    def broken(args: Any) -> int:
        return {}["no such key"]  # type: ignore[no-any-return]

    monkeypatch.setattr(inspect_cmd, "run", broken)
    monkeypatch.delenv("EXO_CODMP_DEBUG", raising=False)
    rc, _out, err = run_cli(["inspect", str(tmp_path)])
    lines = err.splitlines()
    assert rc == 1 and len(lines) == 1, err
    assert "internal error: KeyError: 'no such key'" in lines[0]
    assert "test_one_line_errors.py" in lines[0] and "in broken" in lines[0]
    assert "EXO_CODMP_DEBUG=1" in lines[0]
    monkeypatch.setenv("EXO_CODMP_DEBUG", "1")
    with pytest.raises(KeyError):
        run_cli(["inspect", str(tmp_path)])
