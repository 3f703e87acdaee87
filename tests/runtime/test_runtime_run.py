"""``exo-codmp run``: the configuration, ``--check`` and a real-time run against the bench."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest

from exo_codmp.cli import main
from exo_codmp.errors import InputError
from exo_codmp.runtime.clock import MonotonicClock
from exo_codmp.runtime.config import RuntimeConfig, load_runtime_config
from sim_bench import Bench, load_scenario
from sim_bench.bench_config import default_model_path


def test_the_documented_config_loads(repo_root: Path) -> None:
    cfg = load_runtime_config(repo_root / "docs/examples/exo.toml")
    assert isinstance(cfg, RuntimeConfig)
    assert cfg.rate_hz == 1000.0 and cfg.controller.dt_s == pytest.approx(1e-3)
    assert cfg.bus.kwargs() == {"interface": "socketcan", "channel": "can0",
                                "bitrate": 1000000}
    assert Path(cfg.reference.model or "").is_file()  # resolved against the file's folder
    assert cfg.reference.generator_options()["ilc_L"] == 0.5
    assert cfg.enable.timeout_s == 0.5


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("rate_hz = 1000.0\nbogus = 1\n", "bogus"),
        ("[bus]\nbitrate = 5\n", "bus.bitrate"),
        ("[enable]\ntimeout_s = 0.0\n", "enable.timeout_s"),
        ("[enable]\ntimeout_s = 'long'\n", "enable.timeout_s"),
        ("[reference]\ngenerator = 'codmp'\n", "reference.model"),
        ("[reference]\ngenerator = 'fourier'\nlever_arm_m = 3.0\n", "reference.lever_arm_m"),
        ("[reference]\ngenerator = 'fourier'\n[controller]\ntau_max_nm = 30.0\n",
         "controller.tau_max_nm"),
        ("[reference]\ngenerator = 'fourier'\n[controller]\ndt_s = 0.002\n[safety]\n"
         "dt_s = 0.002\n", "controller.dt_s"),
    ],
)
def test_bad_configs_name_file_and_key(tmp_path: Path, text: str, key: str) -> None:
    p = tmp_path / "exo.toml"
    p.write_text(text)
    with pytest.raises(InputError) as info:
        load_runtime_config(p)
    msg = str(info.value)
    assert "exo.toml" in msg and key in msg, msg
    assert main(["run", "--config", str(p), "--check"]) == 2


def _config(tmp_path: Path, channel: str) -> Path:
    p = tmp_path / "exo.toml"
    p.write_text(f"""
rate_hz = 1000.0
realtime = false
[bus]
interface = "virtual"
channel = "{channel}"
[actuator]
firmware_timeout_s = 0.025
[reference]
generator = "codmp"
model = "{default_model_path()}"
[reference.options]
ilc_L = 0.5
[controller]
solver = "closed_form"
[safety]
interaction_max_nm = 60.0
""")
    return p


class _BenchThread:
    def __init__(self, channel: str, duration_s: float) -> None:
        sc = load_scenario("nominal").with_changes(duration_s=duration_s)
        self.bench = Bench(sc, channel=channel, lockstep=False)
        self.thread = threading.Thread(target=self.bench.run,
                                       kwargs={"clock": MonotonicClock()}, daemon=True)

    def __enter__(self) -> Bench:
        self.thread.start()
        return self.bench

    def __exit__(self, *exc: object) -> None:
        self.thread.join(timeout=30)
        self.bench.close()


@pytest.mark.slow
def test_check_reports_every_device_without_enabling(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, "run_check")
    with _BenchThread("run_check", 2.0) as bench:
        rc = main(["run", "--config", str(cfg), "--check", "--listen", "0.4"])
        motor_mode = bench.actuator.motor_mode
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "actuator ak80-9_mit_v2 (id 1): p " in out
    for role in ("interaction interaction_torque", "foot foot_insole", "imu thigh_imu"):
        assert role in out
    assert "check: OK" in out and motor_mode is False


@pytest.mark.slow
def test_check_fails_without_a_device(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--config", str(_config(tmp_path, "run_check_empty")), "--check",
                 "--listen", "0.1"]) == 5
    assert "NO REPLY" in capsys.readouterr().out


@pytest.mark.slow
def test_real_time_run_enables_stops_and_records(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, "run_live")
    rec = tmp_path / "session"
    with _BenchThread("run_live", 4.0) as bench:
        rc = main(["run", "--config", str(cfg), "--duration", "2.0", "--record", str(rec)])
        motor_mode_after = bench.actuator.motor_mode
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    if rc == 4:  # a stall of this shared machine longer than a 10 ms timeout: said so
        assert last.startswith("exo-codmp run: stopped: fault latched (stale_"), err
    else:
        assert rc == 0, err
        assert last == "exo-codmp run: stopped: ok (duration, no fault) [exit 0]"
    assert "motor mode exit acknowledged: True" in err
    assert motor_mode_after is False  # the stop sequence left the motor limp
    meta = json.loads((rec / "session.json").read_text())
    assert meta["enable_attempts"] >= 1 and meta["torque_limit_violations"] == 0
    assert meta["stop"]["faded"] is True
    from exo_codmp.dataset import load_dataset

    # 2 s at 1 kHz; periods missed under load are skipped, so only a floor is asserted here.
    assert load_dataset(rec).read_trial(1, 1).columns["time_s"].size > 500
