"""Format 1.1: trials streamed as they are recorded (``status = "recording"`` / ``"complete"``).

A trial whose recording never finished (its writer was killed) is read up to its last
complete line, whatever the cut; ``inspect`` and ``fit`` say it was cut short. The oracle
for "complete rows" is counted on the bytes (newlines), not with the reader.
"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.cli import main
from exo_codmp.dataset import (
    DuplicateTrialError,
    FormatError,
    begin_trial,
    finish_trial,
    load_dataset,
    write_dataset,
)
from exo_codmp.errors import InputError
from sim_bench.synth import SynthConfig, write_synth

PARTS = [{"id": "a", "pair": 1, "role": "P1", "tied_leg": "R"},
         {"id": "b", "pair": 1, "role": "P2", "tied_leg": "L"}]
COLS = ("time_s", "knee_p1_deg", "knee_p2_deg", "grf_p1_n", "grf_p2_n")


@pytest.fixture(scope="module")
def synth(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("rec") / "synth"
    write_synth(out, SynthConfig(pairs=1, trials=2, seed=3, duration_s=8.0))
    return out


def _mark_recording(ds_dir: Path, trial: int) -> None:
    """Edit dataset.toml by hand: version 1.1, the trial's entry ``status = "recording"``."""
    toml = ds_dir / "dataset.toml"
    text = toml.read_text()
    text = re.sub(r"(?m)^version = 1$", "version = 1.1", text)
    parts = text.split("[[trials]]")
    parts[trial] = parts[trial].rstrip("\n") + '\nstatus = "recording"\n\n'
    toml.write_text("[[trials]]".join(parts))


def _cut_copy(synth: Path, dest: Path, cut_back: int) -> tuple[Path, bytes]:
    shutil.copytree(synth, dest)
    _mark_recording(dest, 1)
    csv = dest / load_dataset(dest).trial_entry(1, 1).file
    full = csv.read_bytes()
    csv.write_bytes(full[: len(full) - cut_back])
    return csv, full


def _complete_rows(data: bytes) -> int:
    """Data rows among the complete lines (header and '#' lines excluded), from the bytes."""
    lines = data[: data.rfind(b"\n") + 1].split(b"\n")[:-1]
    body = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith(b"#")]
    return len(body) - 1


def test_a_cut_short_trial_reads_its_complete_rows_and_says_so(
        synth: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    csv, _ = _cut_copy(synth, tmp_path / "d", cut_back=7)  # the last row, cut mid-number
    data = csv.read_bytes()
    raw = load_dataset(tmp_path / "d").read_trial(1, 1)
    assert raw.cut_short and raw.t_s.size == _complete_rows(data)
    assert raw.ignored_tail_bytes == len(data) - data.rfind(b"\n") - 1 > 0
    whole = load_dataset(synth).read_trial(1, 1)
    for name, col in raw.columns.items():  # the rows read are the file's first rows, exactly
        np.testing.assert_array_equal(col, whole.columns[name][: col.size])
    assert main(["inspect", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "warning: pair 1 trial 1 (pair1_trial1.csv) was cut short" in out
    assert "pair 1 trial 2 (pair1_trial2.csv) was cut short" not in out


def test_fit_uses_a_cut_short_trial_and_warns(synth: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    _cut_copy(synth, tmp_path / "d", cut_back=3)
    rc = main(["fit", str(tmp_path / "d"), "--out", str(tmp_path / "fit"), "--cycles", "3",
               "--no-plots", "--json"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "warning: pair 1 trial 1 (pair1_trial1.csv) was cut short" in err
    assert "trial 2 (" not in err


def test_a_complete_or_version_1_trial_with_a_torn_row_is_an_error(
        synth: Path, tmp_path: Path) -> None:
    d = tmp_path / "d"
    shutil.copytree(synth, d)
    csv = d / "pair1_trial1.csv"
    data = csv.read_bytes()
    csv.write_bytes(data[: data.rfind(b",", 0, len(data) - 2)])  # a row with a field missing
    with pytest.raises(InputError, match=r"pair1_trial1\.csv:\d+: expected \d+ comma"):
        load_dataset(d).read_trial(1, 1)


@pytest.mark.parametrize("tail", [b"", b"\x00" * 4096, b"0.123", b"\n\n", b"nan,1,2"])
def test_tails_a_crash_can_leave(synth: Path, tmp_path: Path, tail: bytes) -> None:
    csv, full = _cut_copy(synth, tmp_path / "d", cut_back=0)
    csv.write_bytes(full + tail)  # after the last newline: a partial row, zeros, blank lines
    raw = load_dataset(tmp_path / "d").read_trial(1, 1)
    assert raw.t_s.size == _complete_rows(full)


@settings(max_examples=60)
@given(cut=st.floats(min_value=0.05, max_value=1.0))
def test_any_cut_reads_exactly_the_complete_lines(synth: Path, tmp_path_factory:
                                                  pytest.TempPathFactory, cut: float) -> None:
    d = tmp_path_factory.mktemp("cut") / "d"
    csv, full = _cut_copy(synth, d, cut_back=0)
    n = int(len(full) * cut)
    csv.write_bytes(full[:n])
    expected = _complete_rows(full[:n])
    if expected < 2:
        with pytest.raises(InputError):
            load_dataset(d).read_trial(1, 1)
        return
    raw = load_dataset(d).read_trial(1, 1)
    assert raw.t_s.size == expected
    assert raw.ignored_tail_bytes == n - (full[:n].rfind(b"\n") + 1)


@pytest.mark.parametrize(("version", "extra", "key"), [
    ("1", 'status = "recording"', "trials[1].status"),
    ("1.1", 'status = "paused"', "trials[1].status"),
    ("1.1", "samples = -1", "trials[1].samples"),
    ("1.1", "samples = 10", "trials[1].samples"),  # without a status
    ("1.1", 'status = "complete"\nduration_s = "long"', "trials[1].duration_s"),
    ("1.0", "", "version"),
    ('"1.1"', "", "version"),
])
def test_recording_keys_are_checked(synth: Path, tmp_path: Path, version: str, extra: str,
                                    key: str) -> None:
    d = tmp_path / "d"
    shutil.copytree(synth, d)
    toml = d / "dataset.toml"
    text = re.sub(r"(?m)^version = 1$", f"version = {version}", toml.read_text())
    parts = text.split("[[trials]]")
    parts[1] = parts[1].rstrip("\n") + f"\n{extra}\n\n"
    toml.write_text("[[trials]]".join(parts))
    with pytest.raises(FormatError) as info:
        load_dataset(d)
    assert f"key '{key}'" in str(info.value) and "dataset.toml" in str(info.value)


def _rows(n: int, t0: float = 0.0) -> str:
    t = (t0 + np.arange(n) * 0.01).tolist()
    return "".join(f"{x!r},{10 * np.sin(x):.10g},{5.0:.10g},{700.0:.10g},{650.0:.10g}\n"
                   for x in t)


def test_begin_then_finish_a_streamed_trial_touches_no_other_file(tmp_path: Path) -> None:
    d = tmp_path / "d"
    t = np.arange(300) * 0.01
    cols = {"time_s": t, "knee_p1_deg": 10 * np.sin(t), "knee_p2_deg": 5 + 0 * t,
            "grf_p1_n": 700 + 0 * t, "grf_p2_n": 650 + 0 * t}
    write_dataset(d, name="x", participants=PARTS, trials=[{"pair": 1, "trial": 1,
                                                            "columns": cols}])
    (d / "NOTES.txt").write_text("mine")
    first = d / "pair1_trial1.csv"
    st0 = first.stat()
    data0 = first.read_bytes()
    _, path = begin_trial(d, pair=1, trial=2, columns=COLS, comments=("live",))
    assert path.read_text() == "# live\n" + ",".join(COLS) + "\n"
    ds = load_dataset(d)
    assert ds.trial_entry(1, 2).status == "recording" and "version = 1.1" in (
        d / "dataset.toml").read_text()
    with path.open("a") as fh:  # what a streaming writer appends
        fh.write(_rows(250))
    assert load_dataset(d).read_trial(1, 2).t_s.size == 250
    done = finish_trial(d, pair=1, trial=2, samples=250, duration_s=2.49,
                        stop_reason="duration")
    assert (done.status, done.samples, done.stop_reason) == ("complete", 250, "duration")
    ds = load_dataset(d)
    assert not ds.trial_entry(1, 2).cut_short and ds.read_trial(1, 2).t_s.size == 250
    st1 = first.stat()
    assert first.read_bytes() == data0
    assert (st1.st_ino, st1.st_mtime_ns) == (st0.st_ino, st0.st_mtime_ns)
    assert (d / "NOTES.txt").read_text() == "mine"


def test_begin_trial_never_writes_over_an_existing_file(tmp_path: Path) -> None:
    d = tmp_path / "d"
    t = np.arange(100) * 0.01
    cols = {"time_s": t, "knee_p1_deg": t, "knee_p2_deg": t, "grf_p1_n": t, "grf_p2_n": t}
    write_dataset(d, name="x", participants=PARTS, trials=[{"pair": 1, "trial": 1,
                                                            "columns": cols}])
    (d / "pair1_trial2.csv").write_text("user's bytes\n")
    toml_before = (d / "dataset.toml").read_bytes()
    with pytest.raises(DuplicateTrialError, match=r"pair1_trial2\.csv: exists already"):
        begin_trial(d, pair=1, trial=2, columns=COLS)
    assert (d / "pair1_trial2.csv").read_text() == "user's bytes\n"
    assert (d / "dataset.toml").read_bytes() == toml_before
    with pytest.raises(DuplicateTrialError):
        begin_trial(d, pair=1, trial=1, columns=COLS)  # the trial exists
    with pytest.raises(InputError, match="heel_p1_n"):
        begin_trial(d, pair=1, trial=3, columns=("time_s", "knee_p1_deg", "knee_p2_deg"))
    assert not (d / "pair1_trial3.csv").exists()
    assert (d / "dataset.toml").read_bytes() == toml_before
    assert {"dataset.toml", "pair1_trial1.csv", "pair1_trial2.csv"} <= set(os.listdir(d))
    assert not any(n.endswith(".csv") and n not in ("pair1_trial1.csv", "pair1_trial2.csv")
                   for n in os.listdir(d))
