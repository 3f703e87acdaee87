"""A crash loses at most the last second: ``record``, ``run --record`` and ``bench --record``
killed with SIGKILL after 6 s of recording leave a dataset the reader loads, with >= 5 s of
samples, and ``inspect`` says the trial was cut short.

Each test starts the real command as a subprocess, waits (polling, with a timeout) until the
command itself reports 6 s of recording (``record``'s and ``run``'s progress lines on stderr)
or, for ``bench`` which prints no progress, until 6 s of wall time have passed since its
trial CSV appeared (a paced run: simulated time follows the wall clock), then SIGKILLs it.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from exo_codmp.cli import main
from exo_codmp.dataset import load_dataset, write_dataset
from sim_bench.bench_config import default_model_path
from sim_bench.netns import netns_available, netns_command
from sim_bench.synth import SynthConfig, write_synth

KILL_AFTER_S = 6.0
MUST_READ_S = 5.0
pytestmark = pytest.mark.slow


def _poll(cond: Callable[[], bool], timeout_s: float, what: str,
          proc: subprocess.Popen[bytes] | None = None) -> None:
    """Wait until ``cond()`` holds (checked every 20 ms), at most ``timeout_s``."""
    t_end = time.monotonic() + timeout_s
    while not cond():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the command ended (rc {proc.returncode}) before {what}")
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)  # polling a condition, not waiting for a fixed time


def _last_seconds(path: Path, pattern: str) -> float:
    """The last elapsed-seconds figure a progress line printed into ``path``."""
    try:
        text = path.read_bytes().decode(errors="replace")  # keep the \r of progress lines
    except FileNotFoundError:
        return 0.0
    found = re.findall(pattern, text)
    return float(found[-1]) if found else 0.0


def _kill(pid: int) -> None:
    os.kill(pid, signal.SIGKILL)


def _stop_group(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


def _check_cut_short(dataset: Path, capsys: pytest.CaptureFixture[str]) -> float:
    """The dataset loads, the trial is cut short, >= 5 s are readable; returns the seconds."""
    ds = load_dataset(dataset)
    entry = ds.trial_entry(1, 1)
    assert entry.status == "recording" and entry.cut_short
    raw = ds.read_trial(1, 1)
    t = raw.t_s
    span = float(t[-1] - t[0])
    assert span >= MUST_READ_S, (span, t.size)
    capsys.readouterr()
    assert main(["inspect", str(dataset)]) == 0
    out = capsys.readouterr().out
    assert re.search(r"warning: pair 1 trial 1 \(pair1_trial1\.csv\) was cut short", out), out
    print(f"readable after SIGKILL at {KILL_AFTER_S:g} s: {span:.3f} s, {t.size} rows, "
          f"{raw.ignored_tail_bytes} bytes of a partial row ignored", file=sys.stderr)
    return span


def _netns_or_skip() -> None:
    ok, why = netns_available()
    if not ok:
        pytest.skip(f"no private network namespace: {why}")


@pytest.mark.netns
def test_sigkill_record_keeps_all_but_the_last_second(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    _netns_or_skip()
    source = tmp_path / "source"
    write_synth(source, SynthConfig(pairs=1, trials=1, seed=5, duration_s=20.0))
    src = load_dataset(source)
    target = tmp_path / "rec"
    write_dataset(target, name="recorded", trials=[], participants=[
        dict(id=p.id, pair=p.pair, role=p.role, tied_leg=p.tied_leg) for p in src.participants])
    before = (target / "dataset.toml").read_bytes()
    cfg = tmp_path / "rig.toml"
    cfg.write_text('sample_rate_hz = 500.0\n[bus]\ninterface = "udp_multicast"\n'
                   'channel = "239.74.163.11"\n')
    err, pidfile = tmp_path / "record.err", tmp_path / "record.pid"
    csv = target / "pair1_trial1.csv"
    py = sys.executable
    script = textwrap.dedent(f"""
        {py} -m exo_codmp record --config {cfg} --out {target} --pair 1 --trial 1 \\
            --timeout 60 2> {err} &
        echo $! > {pidfile}
        while [ ! -e {csv} ]; do sleep 0.02; done
        {py} -m exo_codmp sim rig --dataset {source} --pair 1 --trial 1 \\
            --interface udp_multicast --channel 239.74.163.11 &
        wait
    """)
    proc = subprocess.Popen(netns_command(["sh", "-c", script]), start_new_session=True)
    try:
        _poll(lambda: pidfile.exists() and pidfile.read_text().strip() != "", 30, "the pid",
              proc)
        _poll(lambda: _last_seconds(err, r"recording:\s+([0-9.]+) s") >= KILL_AFTER_S, 60,
              "6 s of recording", proc)
        _kill(int(pidfile.read_text()))
    finally:
        _stop_group(proc)
    # the dataset.toml of before plus one trial entry: the earlier content is kept
    assert (target / "dataset.toml").read_bytes() != before
    _check_cut_short(target, capsys)
    assert not (target / "pair1_trial1.session.json").exists()  # written at a clean stop only


def _exo_config(tmp_path: Path, group: str) -> Path:
    p = tmp_path / "exo.toml"
    p.write_text(textwrap.dedent(f"""
        rate_hz = 1000.0
        realtime = false
        [bus]
        interface = "udp_multicast"
        channel = "{group}"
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
    """))
    return p


@pytest.mark.netns
def test_sigkill_run_record_keeps_all_but_the_last_second(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _netns_or_skip()
    group = "239.74.163.12"
    cfg = _exo_config(tmp_path, group)
    rec = tmp_path / "session"
    err, pidfile = tmp_path / "run.err", tmp_path / "run.pid"
    py = sys.executable
    script = textwrap.dedent(f"""
        {py} -m exo_codmp sim leg nominal --interface udp_multicast --channel {group} \\
            --duration 60 &
        {py} -m exo_codmp run --config {cfg} --duration 40 --record {rec} 2> {err} &
        echo $! > {pidfile}
        wait
    """)
    proc = subprocess.Popen(netns_command(["sh", "-c", script]), start_new_session=True)
    try:
        _poll(lambda: pidfile.exists() and pidfile.read_text().strip() != "", 30, "the pid",
              proc)
        try:
            _poll(lambda: _last_seconds(err, r"\r\s*([0-9.]+) s  ") >= KILL_AFTER_S, 90,
                  "6 s of running", proc)
        except AssertionError as e:  # say what run printed: its last lines name the reason
            tail = err.read_text(errors="replace")[-600:] if err.exists() else "(no output)"
            raise AssertionError(f"{e}; run's stderr ends: {tail!r}") from None
        _kill(int(pidfile.read_text()))
    finally:
        _stop_group(proc)
    _check_cut_short(rec, capsys)
    assert not (rec / "session.json").exists()


def test_sigkill_bench_record_keeps_all_but_the_last_second(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rec = tmp_path / "bench"
    csv = rec / "pair1_trial1.csv"
    proc = subprocess.Popen([sys.executable, "-m", "exo_codmp", "bench", "nominal",
                             "--realtime", "--duration", "40", "--record", str(rec)],
                            stdout=subprocess.DEVNULL, start_new_session=True)
    try:
        _poll(csv.exists, 60, "the trial CSV", proc)
        t_csv = time.monotonic()
        _poll(lambda: time.monotonic() - t_csv >= KILL_AFTER_S, 30, "6 s of the paced run",
              proc)
        _kill(proc.pid)
    finally:
        _stop_group(proc)
    assert proc.returncode == -signal.SIGKILL
    _check_cut_short(rec, capsys)
