"""The recording stream: rows reach the disk as the loop idles, in the whole-file format."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from exo_codmp.dataset import begin_dataset, begin_trial, load_dataset
from exo_codmp.dataset.csvio import complete_rows, format_csv
from exo_codmp.runtime.clock import SimulatedClock
from exo_codmp.runtime.loop import FixedRateLoop
from exo_codmp.runtime.recorder import SessionRecorder
from exo_codmp.runtime.stream import StreamWriteError, TrialStream, begin_session

PARTS = [{"id": "a", "pair": 1, "role": "P1", "tied_leg": "R"},
         {"id": "b", "pair": 1, "role": "P2", "tied_leg": "L"}]
COLS = ("time_s", "knee_p1_deg", "knee_p2_deg", "extra_nm", "heel_strike_p1",
        "heel_strike_p2")


def _row(k: int) -> tuple[float, ...]:
    t = k * 1e-3
    rng = np.random.default_rng(k)
    return (t, float(40 * np.sin(t)), float(rng.normal()),
            float(rng.normal()) * 1e-7 if k % 7 else float("nan"), float(k % 1000 == 0), 0.0)


def _new_trial(tmp_path: Path) -> tuple[Path, Path]:
    d = tmp_path / "ds"
    begin_dataset(d, name="stream", participants=PARTS)
    _, path = begin_trial(d, pair=1, trial=1, columns=COLS)
    return d, path


def _data_rows(path: Path) -> int:
    data = complete_rows(path.read_bytes())
    return data.count(b"\n") - 1  # the header


def test_the_streamed_file_is_the_whole_file_writers_text(tmp_path: Path) -> None:
    _, path = _new_trial(tmp_path)
    rec = SessionRecorder(COLS, block_rows=64)  # rows span many blocks
    stream = TrialStream(rec, path, COLS, write_s=0.25)
    for k in range(1500):
        rec.append(_row(k))
        stream.pump(k * 1e-3)
    assert stream.close() == 1500
    cols = {c: np.array([_row(k)[i] for k in range(1500)]) for i, c in enumerate(COLS)}
    assert path.read_text() == format_csv(cols)


def test_rows_reach_the_disk_while_recording(tmp_path: Path) -> None:
    _, path = _new_trial(tmp_path)
    rec = SessionRecorder(COLS)
    stream = TrialStream(rec, path, COLS, write_s=0.25)
    for k in range(600):
        rec.append(_row(k))
        stream.pump(k * 1e-3)
    on_disk = _data_rows(path)
    # writes at t = 0, 0.25 and 0.5 s: everything formatted up to the last one is in the file
    assert 500 <= on_disk <= 600 and on_disk == stream.rows_written
    assert stream.close() == 600 and _data_rows(path) == 600


def test_pump_does_bounded_work_and_only_ready_rows(tmp_path: Path) -> None:
    _, path = _new_trial(tmp_path)
    rec = SessionRecorder(COLS)
    ready = [0]
    stream = TrialStream(rec, path, COLS, ready=lambda: ready[0], rows_per_call=3)
    for k in range(20):
        rec.append(_row(k))
    assert stream.pump(0.0) is False  # nothing ready: nothing to do
    ready[0] = 10
    assert stream.pump(0.0) is True and stream.rows_formatted == 3
    for _ in range(10):
        stream.pump(0.0)
    assert stream.rows_formatted == 10
    assert stream.close() == 10 and _data_rows(path) == 10  # the 10 unready rows stay out


def test_a_column_subset_in_the_files_order(tmp_path: Path) -> None:
    d = tmp_path / "ds"
    begin_dataset(d, name="stream", participants=PARTS)
    sub = ("time_s", "knee_p1_deg", "knee_p2_deg", "heel_strike_p1", "heel_strike_p2")
    _, path = begin_trial(d, pair=1, trial=1, columns=sub)
    rec = SessionRecorder(COLS)
    stream = TrialStream(rec, path, sub)
    for k in range(50):
        rec.append(_row(k))
    stream.close()
    raw = load_dataset(d).read_trial(1, 1)
    assert list(raw.columns) == list(sub)
    np.testing.assert_array_equal(raw.columns["time_s"], np.arange(50) * 1e-3)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="no /dev/full")
def test_a_full_disk_never_blocks_the_loop_and_is_reported_at_close() -> None:
    rec = SessionRecorder(COLS)
    stream = TrialStream(rec, "/dev/full", COLS, write_s=0.0)
    for k in range(3000):  # the first write fails; pump keeps going, never raises
        rec.append(_row(k))
        stream.pump(k * 1e-3)
    assert stream.error is not None and stream.rows_written == 0
    assert stream.rows_formatted == 3000
    with pytest.raises(StreamWriteError, match=r"^/dev/full: recording could not be written: "
                                               r"No space left on device$"):
        stream.close()


def test_a_session_streamed_from_the_loops_idle_time(tmp_path: Path) -> None:
    rec = SessionRecorder(COLS)
    session = begin_session(tmp_path / "sess", rec, name="loop", participants=PARTS)
    toml = load_dataset(tmp_path / "sess")
    assert toml.trial_entry(1, 1).cut_short  # in progress from the start
    k = [0]

    def tick(t_s: float, dt_s: float) -> None:
        rec.append(_row(k[0]))
        k[0] += 1

    loop = FixedRateLoop(tick, rate_hz=1000.0, clock=SimulatedClock(), idle=session.pump,
                         handle_signals=False)
    res = loop.run(max_ticks=2500)
    assert session.stream.rows_formatted >= 2499  # idle kept pace with the ticks
    rows = session.finish(res.stop_reason, {"ticks": 2500})
    assert rows == 2500
    entry = load_dataset(tmp_path / "sess").trial_entry(1, 1)
    assert (entry.status, entry.samples, entry.stop_reason) == ("complete", 2500, "max_ticks")
    assert entry.duration_s == pytest.approx(2.499)
    meta = json.loads((tmp_path / "sess" / "session.json").read_text())
    assert meta == {"ticks": 2500, "samples_written": 2500}


def test_catch_up_writes_only_when_pumping_fell_behind(tmp_path: Path) -> None:
    _, path = _new_trial(tmp_path)
    rec = SessionRecorder(COLS)
    stream = TrialStream(rec, path, COLS)
    for k in range(400):  # a loop with no idle time: nothing pumped
        rec.append(_row(k))
    assert stream.catch_up(0.4) is False and stream.rows_written == 0  # 0.399 s behind
    for k in range(400, 700):
        rec.append(_row(k))
    assert stream.catch_up(0.7) is True  # 0.699 s behind: all written at once
    assert stream.rows_written == 700 == _data_rows(path)
    assert stream.catch_up(0.7) is False
    assert stream.close() == 700
