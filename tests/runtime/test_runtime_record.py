"""Acquisition: ``exo-codmp record`` against ``exo-codmp sim rig`` streaming a known trial."""

from __future__ import annotations

import io
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import can
import numpy as np
import pytest

from exo_codmp.cli import main
from exo_codmp.cli.exit_codes import ExitCode
from exo_codmp.cli.record import _Progress, record_trial
from exo_codmp.dataset import NewTrial, append_trial, load_dataset, write_dataset
from exo_codmp.hw import CanNode
from exo_codmp.runtime.acquisition import RigConfig, RigRecorder, load_rig_config
from exo_codmp.runtime.clock import LockstepClock
from sim_bench.netns import netns_available, netns_command
from sim_bench.rig import RigStreamer
from sim_bench.synth import SynthConfig, write_synth

KNEE_LSB_DEG = float(np.degrees(0.003926990816987242))


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rig") / "source"
    write_synth(out, SynthConfig(pairs=1, trials=1, seed=3, duration_s=6.0))
    return out


def _empty_target(src: Path, dest: Path) -> Path:
    ds = load_dataset(src)
    parts = [dict(id=p.id, pair=p.pair, role=p.role, tied_leg=p.tied_leg)
             for p in ds.participants]
    write_dataset(dest, name="recorded", participants=parts, trials=[])
    return dest


def test_lockstep_recording_matches_the_streamed_trial(source: Path, tmp_path: Path) -> None:
    ds = load_dataset(source)
    raw = ds.read_trial(1, 1)
    streamer = RigStreamer(raw.t_s, raw.columns, yaw0_deg=raw.yaw0_deg)
    ch = "rec_test_lockstep"
    with can.Bus(interface="virtual", channel=ch) as tx, \
            can.Bus(interface="virtual", channel=ch) as rx:
        def step(dt_s: float) -> None:
            for msg in streamer.step(dt_s):
                tx.send(msg)

        cfg = RigConfig(sample_rate_hz=500.0, stop_after_silence_s=0.05)
        node = CanNode(rx)
        rec = RigRecorder(node, cfg)
        reason = record_trial(rec, clock=LockstepClock(step, max_dt_s=1e-3), duration_s=None,
                              timeout_s=1.0, handle_signals=False)
    assert reason == "rig silent"
    # samples count what the trial holds: up to the last frame, not the silence after it
    cols = rec.columns()
    assert rec.samples == cols["time_s"].size < rec.recorder.rows
    assert cols["time_s"][-1] == pytest.approx(rec.duration_s)
    progress = io.StringIO()
    _Progress(progress).final(rec)
    assert "inf" not in progress.getvalue()
    assert f"recording: {rec.duration_s:7.2f} s  {rec.samples} samples" in progress.getvalue()
    target = _empty_target(source, tmp_path / "rec")
    append_trial(target, NewTrial(pair=1, trial=1, columns=cols, yaw0_deg=raw.yaw0_deg))
    back = load_dataset(target).read_trial(1, 1)
    t = back.columns["time_s"]
    assert abs(t[-1] - raw.t_s[-1] + raw.t_s[0]) < 0.01  # the whole trial
    assert rec.lost() == 0
    t0 = raw.t_s - raw.t_s[0]
    for name in ("knee_p1_deg", "knee_p2_deg"):
        want = np.interp(t, t0, raw.columns[name])
        err = np.abs(back.columns[name] - want)
        assert np.nanmax(err) <= 0.51 * KNEE_LSB_DEG + 1e-6, (name, np.nanmax(err))
    # slower sensors are sampled and held: compare with the value of their last frame
    # (smart shoes at 100 Hz); the 1 kHz load cell's last frame is at most 1 ms old
    for name, held in (("heel_p1_n", 0.01), ("toe_p2_n", 0.01), ("force_n", None)):
        if held is not None:
            want = np.interp(np.floor(t / held + 1e-6) * held, t0, raw.columns[name])
            err = np.abs(back.columns[name] - want)
        else:
            err = np.min([np.abs(back.columns[name] - np.interp(t + d, t0, raw.columns[name]))
                          for d in (-1e-3, 0.0, 1e-3)], axis=0)
        assert np.nanmax(err) <= 0.051 + 1e-6, (name, np.nanmax(err))
    # the post-processing finds the same gait
    a = ds.process_trial(1, 1)
    b = load_dataset(target).process_trial(1, 1)
    for role in ("P1", "P2"):
        ha, hb = a.heel_strikes_s[role] - raw.t_s[0], b.heel_strikes_s[role]
        assert len(ha) == len(hb) and len(ha) >= 3
        np.testing.assert_allclose(hb, ha, atol=0.02)


def test_rig_config_errors_name_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "rig.toml"
    bad.write_text("sample_rate_hz = -5\n")
    with pytest.raises(Exception, match=r"rig\.toml.*sample_rate_hz"):
        load_rig_config(bad)
    bad.write_text("[sensors]\nknee = 'x'\n")
    assert main(["record", "--config", str(bad), "--out", str(tmp_path / "d"), "--pair", "1",
                 "--trial", "1"]) == 2


def test_record_refuses_an_existing_trial(source: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    cfg = tmp_path / "rig.toml"
    cfg.write_text("[bus]\ninterface = 'virtual'\nchannel = 'rec_test_refuse'\n")
    assert main(["record", "--config", str(cfg), "--out", str(source), "--pair", "1",
                 "--trial", "1"]) == 2
    assert "exists already" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.netns
def test_record_against_sim_rig_over_udp_multicast(source: Path, tmp_path: Path) -> None:
    ok, why = netns_available()
    if not ok:
        pytest.skip(f"no private network namespace: {why}")
    target = _empty_target(source, tmp_path / "rec")
    # an earlier trial: record appends trial 1 and never rewrites trial 2's file
    earlier = load_dataset(source).read_trial(1, 1)
    append_trial(target, NewTrial(pair=1, trial=2, columns=dict(earlier.columns),
                                  yaw0_deg=earlier.yaw0_deg))
    t2 = target / "pair1_trial2.csv"
    st2, bytes2 = t2.stat(), t2.read_bytes()
    cfg = tmp_path / "rig.toml"
    cfg.write_text(textwrap.dedent("""
        sample_rate_hz = 500.0
        stop_after_silence_s = 0.5
        [bus]
        interface = "udp_multicast"
        channel = "239.74.163.7"
    """))
    script = textwrap.dedent(f"""
        set -e
        {sys.executable} -m exo_codmp record --config {cfg} --out {target} --pair 1 --trial 1 \\
            --timeout 20 &
        REC=$!
        sleep 1.5
        {sys.executable} -m exo_codmp sim rig --dataset {source} --pair 1 --trial 1 \\
            --interface udp_multicast --channel 239.74.163.7
        wait $REC
    """)
    proc = subprocess.run(netns_command(["sh", "-c", script]), capture_output=True, text=True,
                          timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "recording:" in proc.stderr  # the live progress line
    assert "inf" not in proc.stderr
    st2b = t2.stat()
    assert t2.read_bytes() == bytes2 and (st2b.st_ino, st2b.st_mtime_ns) == (
        st2.st_ino, st2.st_mtime_ns)
    entry = load_dataset(target).trial_entry(1, 1)
    rows = load_dataset(target).read_trial(1, 1).t_s.size
    meta = json.loads((target / "pair1_trial1.session.json").read_text())
    assert entry.status == "complete" and entry.samples == meta["samples"] == rows
    assert f"({rows} samples, " in proc.stderr
    raw = load_dataset(source).read_trial(1, 1)
    back = load_dataset(target).read_trial(1, 1)
    t = back.columns["time_s"]
    # real time: the recording's time origin is the first frame's arrival, seen at the
    # recorder's next 2 ms sample or later on a loaded machine (measured 0-5 ms), and the knee
    # moves up to ~6 deg per 10 ms: align the origin (a shift of at most 20 ms), then the
    # samples must match the trial
    def median_err(shift_s: float) -> float:
        want = np.interp(t + shift_s, raw.t_s - raw.t_s[0], raw.columns["knee_p1_deg"])
        return float(np.nanmedian(np.abs(back.columns["knee_p1_deg"] - want)))

    shifts = np.arange(-20, 21) * 1e-3
    errs = [median_err(s) for s in shifts]
    best = int(np.argmin(errs))
    assert abs(shifts[best]) <= 0.0195 and errs[best] < 0.2, (shifts[best], errs[best])
    assert abs(t[-1] - (raw.t_s[-1] - raw.t_s[0])) < 0.2, proc.stderr[-600:]


def test_record_with_no_rig_leaves_no_trial(source: Path, tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    cfg = tmp_path / "rig.toml"
    cfg.write_text("[bus]\ninterface = 'virtual'\nchannel = 'rec_test_nobody'\n"
                   "[[participants]]\nid = 'a'\npair = 1\nrole = 'P1'\ntied_leg = 'R'\n"
                   "[[participants]]\nid = 'b'\npair = 1\nrole = 'P2'\ntied_leg = 'L'\n")
    new = tmp_path / "new"
    args = ["record", "--config", str(cfg), "--pair", "1", "--trial", "1", "--timeout", "0.2"]
    assert main([*args, "--out", str(new)]) == ExitCode.ENABLE_FAILED
    assert "nothing written" in capsys.readouterr().err
    assert load_dataset(new).trials == ()  # the dataset it created, with no trial in it
    existing = _empty_target(source, tmp_path / "existing")
    (existing / "NOTES.txt").write_text("mine")
    before = (existing / "dataset.toml").read_bytes()
    names = sorted(p.name for p in existing.iterdir())
    assert main([*args, "--out", str(existing)]) == ExitCode.ENABLE_FAILED
    assert (existing / "dataset.toml").read_bytes() == before
    assert sorted(p.name for p in existing.iterdir()) == names  # no CSV left behind
