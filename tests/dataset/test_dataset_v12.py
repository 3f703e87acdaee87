"""Format 1.2: thigh columns, labelled gait events, single walkers; old files unchanged.

The oracle for "old files read exactly as before" is the committed corpus (its v1 files and
their expected messages, tests/dataset/test_dataset_corpus.py) and, here, the 1.1 reader of
the repository's own history run on the same files.
"""

from __future__ import annotations

import itertools
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from dataset_helpers import PAIR1, walk_columns
from hypothesis import given
from hypothesis import strategies as st

from exo_codmp.cli import main
from exo_codmp.dataset import (
    FormatError,
    NewTrial,
    NonNumericError,
    TrialEntry,
    append_trial,
    begin_trial,
    finish_trial,
    load_dataset,
    write_dataset,
)
from exo_codmp.dataset.writer import abandon_trial
from exo_codmp.errors import InputError

REPO = Path(__file__).resolve().parents[2]
#: The last commit whose reader knows versions 1 and 1.1 only (before format 1.2).
READER_11_COMMIT = "468e278"

WALKER = [{"id": "w-L", "pair": 1, "role": "P1", "tied_leg": "L", "walker": "w"},
          {"id": "w-R", "pair": 1, "role": "P2", "tied_leg": "R", "walker": "w"}]


def _columns(seed: int = 1, thigh: bool = True) -> dict[str, np.ndarray]:
    cols, _ = walk_columns(duration_s=4.5, fs_hz=100.0, events=("grf", "grf"), force=None,
                           seed=seed)
    if thigh:
        t = cols["time_s"]
        cols["thigh_p1_deg"] = 10.0 + 25.0 * np.sin(2 * np.pi * t / 1.1)
        cols["thigh_p2_deg"] = 10.0 + 25.0 * np.sin(2 * np.pi * t / 1.1 + np.pi)
    return cols


def _events(cols: dict[str, np.ndarray]) -> dict[str, list[float]]:
    t = cols["time_s"]
    hs = [float(x) for x in np.arange(t[0] + 0.3, t[-1], 1.1)]
    return {"heel_strikes_p1_s": hs, "toe_offs_p1_s": [x + 0.7 for x in hs[:-1]],
            "heel_strikes_p2_s": [x + 0.55 for x in hs[:-1]], "toe_offs_p2_s": []}


def _write_v12(root: Path, **kw: object) -> Path:
    cols = _columns()
    write_dataset(root, name="walker", kind="single-walker", thigh_reference="vertical",
                  participants=WALKER,
                  trials=[NewTrial(pair=1, trial=1, columns=cols, events=_events(cols))],
                  **kw)  # type: ignore[arg-type]
    return root


# ------------------------------------------------------------------ writing, versions
def test_writers_write_the_lowest_version_that_holds_what_they_write(tmp_path: Path) -> None:
    plain = tmp_path / "plain"
    write_dataset(plain, name="p", participants=PAIR1,
                  trials=[{"pair": 1, "trial": 1, "columns": _columns(thigh=False)}])
    assert load_dataset(plain).version == 1
    assert "version = 1\n" in (plain / "dataset.toml").read_text()
    for name, kw in (("thigh", {"columns": _columns()}),
                     ("events", {"columns": _columns(thigh=False),
                                 "events": {"heel_strikes_p1_s": [0.5, 1.6]}})):
        d = tmp_path / name
        write_dataset(d, name=name, participants=PAIR1,
                      trials=[NewTrial(pair=1, trial=1, **kw)])  # type: ignore[arg-type]
        assert load_dataset(d).version == 1.2, name
    # appending a trial with a thigh column raises a version 1 file to 1.2
    append_trial(plain, NewTrial(pair=1, trial=2, columns=_columns()))
    ds = load_dataset(plain)
    assert ds.version == 1.2
    assert set(ds.read_trial(1, 2).thigh_deg) == {"P1", "P2"}
    assert ds.read_trial(1, 1).thigh_deg == {}


def test_a_12_dataset_reads_back_by_name(tmp_path: Path) -> None:
    root = _write_v12(tmp_path / "d")
    ds = load_dataset(root)
    assert (ds.version, ds.kind, ds.thigh_reference) == (1.2, "single-walker", "vertical")
    assert {p.walker for p in ds.participants} == {"w"}
    cols = _columns()
    ev = _events(cols)
    raw = ds.read_trial(1, 1)
    assert list(raw.events) == ["heel_strikes_p1_s", "heel_strikes_p2_s", "toe_offs_p1_s",
                                "toe_offs_p2_s"]
    for k, v in ev.items():
        assert raw.events[k].dtype == np.float64
        np.testing.assert_array_equal(raw.events[k], np.asarray(v, dtype=float))
    assert not raw.events["heel_strikes_p1_s"].flags.writeable
    np.testing.assert_allclose(raw.thigh_deg["P1"], cols["thigh_p1_deg"], rtol=1e-9)
    pt = ds.process_trial(1, 1, fs_hz=50.0)
    # processed like the knee: linear interpolation onto the grid, not filtered
    np.testing.assert_allclose(pt.thigh_deg["P2"],
                               np.interp(pt.t_s, raw.t_s, raw.thigh_deg["P2"]), rtol=1e-12)
    np.testing.assert_array_equal(pt.events["toe_offs_p1_s"], raw.events["toe_offs_p1_s"])
    assert pt.events["toe_offs_p2_s"].size == 0


def test_round_trip_of_a_12_trial_is_exact(tmp_path: Path) -> None:
    ds = load_dataset(_write_v12(tmp_path / "a"))
    raw = ds.read_trial(1, 1)
    write_dataset(tmp_path / "b", name="walker", kind=ds.kind, thigh_reference="vertical",
                  participants=[p.to_toml() for p in ds.participants],
                  trials=[NewTrial(pair=1, trial=1, columns=raw.columns, events=raw.events)])
    again = load_dataset(tmp_path / "b")
    assert again.trials == ds.trials and again.participants == ds.participants
    raw2 = again.read_trial(1, 1)
    for k in raw.columns:
        np.testing.assert_array_equal(raw2.columns[k], raw.columns[k])
    assert (tmp_path / "a" / "dataset.toml").read_text() == (
        tmp_path / "b" / "dataset.toml").read_text()


def test_streamed_trials_keep_a_12_file_12_and_its_events(tmp_path: Path) -> None:
    root = _write_v12(tmp_path / "d")
    names = list(_columns())
    begin_trial(root, pair=1, trial=2, columns=names)
    assert load_dataset(root).version == 1.2  # not lowered to 1.1
    abandon_trial(root, pair=1, trial=2)
    assert load_dataset(root).version == 1.2
    # a v1 dataset streaming a trial with thigh columns becomes 1.2 (its CSV needs it)
    plain = tmp_path / "plain"
    write_dataset(plain, name="p", participants=PAIR1,
                  trials=[{"pair": 1, "trial": 1, "columns": _columns(thigh=False)}])
    begin_trial(plain, pair=1, trial=2, columns=names)
    assert load_dataset(plain).version == 1.2
    # finish_trial keeps the other fields of the entry (events included)
    entry = load_dataset(root).trials[0]
    doc = (root / "dataset.toml").read_text().replace("[[trials]]\npair = 1\ntrial = 1\n",
                                                       "[[trials]]\npair = 1\ntrial = 1\n"
                                                       'status = "recording"\n')
    (root / "dataset.toml").write_text(doc)
    done = finish_trial(root, pair=1, trial=1, samples=450, duration_s=4.49,
                        stop_reason="duration")
    assert done.events.keys() == entry.events.keys()
    assert done.heel_strikes_p1_s == entry.heel_strikes_p1_s


# ------------------------------------------------------------------ old files unchanged
def test_a_v1_file_with_a_thigh_named_column_reads_as_before(tmp_path: Path) -> None:
    """In version 1 a ``thigh_p1_deg`` column was an ordinary extra column: it still is
    (500 deg is within the +-3600 bound of every _deg column, beyond the thigh's 180)."""
    root = tmp_path / "old"
    write_dataset(root, name="old", participants=PAIR1,
                  trials=[{"pair": 1, "trial": 1, "columns": _columns(thigh=False)}])
    csv = root / "pair1_trial1.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join([lines[0] + ",thigh_p1_deg", *(ln + ",500" for ln in lines[1:])])
                   + "\n")
    text = (root / "dataset.toml").read_text()
    assert "version = 1\n" in text
    ds = load_dataset(root)
    raw = ds.read_trial(1, 1)
    assert raw.thigh_deg == {} and raw.events == {}
    np.testing.assert_array_equal(raw.columns["thigh_p1_deg"], 500.0)
    assert ds.process_trial(1, 1).thigh_deg == {}
    (root / "dataset.toml").write_text(text.replace("version = 1\n", "version = 1.2\n"))
    with pytest.raises(NonNumericError, match="thigh angle 500 deg is beyond"):
        load_dataset(root).read_trial(1, 1)


def _reader_11(tmp_path: Path) -> Path:
    """The package as of the last 1.1 reader, unpacked from the repository's history: both
    of its packages, so the CLI's ``sim_bench`` entry point loads the old bench too (the new
    one imports modules the old exo_codmp does not have)."""
    if shutil.which("git") is None:
        pytest.fail("git is needed to unpack the 1.1 reader from the history")
    dest = tmp_path / "reader11"
    dest.mkdir()
    try:
        archive = subprocess.run(["git", "-C", str(REPO), "archive", READER_11_COMMIT,
                                  "exo_codmp", "sim_bench"], capture_output=True, check=True,
                                 timeout=60)
    except subprocess.CalledProcessError as err:  # a shallow clone without that commit
        pytest.skip(f"commit {READER_11_COMMIT} not in this clone: {err.stderr[:200]!r}")
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True,
                   timeout=60)
    return dest


@pytest.mark.slow  # three fresh interpreters of the old package (numpy, scipy): ~10-20 s
def test_the_11_reader_refuses_a_12_file_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = _write_v12(tmp_path / "d")
    old = _reader_11(tmp_path)
    env = {**os.environ, "PYTHONPATH": str(old)}
    code = "import sys; from exo_codmp.cli import main; sys.exit(main(sys.argv[1:]))"

    def run_old(*argv: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True,
                              text=True, env=env, timeout=120, cwd=tmp_path, check=False)

    proc = run_old("inspect", str(root))
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.splitlines() == [
        f"exo-codmp: error: {root}/dataset.toml:2: key 'version': unknown format version 1.2 "
        "(this reader knows versions 1 and 1.1)"]
    # edited down to 1.1, the 1.2 keys are unknown keys to it (and an error here too)
    text = (root / "dataset.toml").read_text()
    (root / "dataset.toml").write_text(text.replace("version = 1.2", "version = 1.1"))
    proc = run_old("inspect", str(root))
    assert proc.returncode == 2 and len(proc.stderr.splitlines()) == 1
    assert "key 'kind': unknown key" in proc.stderr
    assert main(["inspect", str(root)]) == 2
    # and the 1.1 reader reads a v1 file written by the new writer (the corpus's valid one)
    proc = run_old("inspect", str(REPO / "tests" / "data" / "valid_small"), "--json")
    assert proc.returncode == 0, proc.stderr
    capsys.readouterr()
    assert main(["inspect", str(REPO / "tests" / "data" / "valid_small"), "--json"]) == 0
    assert capsys.readouterr().out == proc.stdout


# ------------------------------------------------------------------ checks, one line
def _doc_with(tmp_path: Path, toml_edit: object, csv_edit: object = None) -> Path:
    root = _write_v12(tmp_path / "d")
    p = root / "dataset.toml"
    p.write_text(toml_edit(p.read_text()))  # type: ignore[operator]
    if csv_edit is not None:
        c = root / "pair1_trial1.csv"
        c.write_text(csv_edit(c.read_text()))  # type: ignore[operator]
    return root


@pytest.mark.parametrize(("edit", "key", "words"), [
    (lambda s: s.replace('kind = "single-walker"', 'kind = "pair"'), "kind",
     "kind must be 'three-legged' or 'single-walker'"),
    (lambda s: s.replace('thigh_reference = "vertical"', 'thigh_reference = "pelvis"'),
     "thigh_reference", "thigh_reference must be 'vertical' or 'trunk'"),
    (lambda s: s.replace("version = 1.2", "version = 1.1"), "kind", "kind needs version = 1.2"),
    (lambda s: s.replace('walker = "w"\n', "", 1), "participants[1].walker",
     "names the walker of every entry"),
    (lambda s: s.replace('tied_leg = "R"', 'tied_leg = "L"'), "participants[2].tied_leg",
     "both entries say tied_leg = 'L'"),
    (lambda s: s.replace("heel_strikes_p1_s", "heel_strike_p1_s"),
     "trials[1].heel_strike_p1_s", "unknown key"),
    (lambda s: s.replace("toe_offs_p2_s = []", 'toe_offs_p2_s = ["1.0"]'),
     "trials[1].toe_offs_p2_s", "toe_offs_p2_s[0] must be a finite number of seconds"),
    (lambda s: s.replace("toe_offs_p2_s = []", "toe_offs_p2_s = [true]"),
     "trials[1].toe_offs_p2_s", "must be a finite number"),
    (lambda s: s.replace("toe_offs_p2_s = []", "toe_offs_p2_s = 1.0"),
     "trials[1].toe_offs_p2_s", "must be an array of times"),
    (lambda s: s.replace("toe_offs_p2_s = []", "toe_offs_p2_s = [nan]"),
     "trials[1].toe_offs_p2_s", "must be a finite number"),
])
def test_bad_12_keys_name_the_dotted_key(tmp_path: Path, edit: object, key: str, words: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    root = _doc_with(tmp_path, edit)
    assert main(["inspect", str(root)]) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1, err
    assert f"{root}/dataset.toml:" in err and f"key '{key}'" in err and words in err, err


def test_events_outside_the_recording_and_bad_thigh_cells(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = _doc_with(tmp_path, lambda s: s.replace("toe_offs_p2_s = []",
                                                   "toe_offs_p2_s = [-0.5]"))
    assert main(["inspect", str(root)]) == 2
    err = capsys.readouterr().err
    assert "key 'trials[1].toe_offs_p2_s'" in err and "-0.5 s is outside the recording" in err
    # thigh: a cell beyond 180 deg, a word: file, line and column
    root = _doc_with(tmp_path / "b", lambda s: s)
    lines = (root / "pair1_trial1.csv").read_text().splitlines()
    header = lines[0].split(",")
    j = header.index("thigh_p2_deg")
    row = lines[10].split(",")
    row[j] = "-181"
    lines[10] = ",".join(row)
    (root / "pair1_trial1.csv").write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["inspect", str(root)]) == 2
    err = capsys.readouterr().err
    assert err.strip() == (f"exo-codmp: error: {root}/pair1_trial1.csv:11: column "
                           "'thigh_p2_deg': thigh angle -181 deg is beyond +-180 deg from its "
                           "reference")
    with pytest.raises(FormatError, match="outside the recording"):
        write_dataset(tmp_path / "c", name="c", participants=PAIR1,
                      trials=[NewTrial(pair=1, trial=1, columns=_columns(),
                                       events={"heel_strikes_p1_s": [99.0]})])
    assert not (tmp_path / "c").exists()
    with pytest.raises(FormatError, match="unknown event key"):
        write_dataset(tmp_path / "c", name="c", participants=PAIR1,
                      trials=[NewTrial(pair=1, trial=1, columns=_columns(),
                                       events={"heel_strikes_s": [1.0]})])


def test_thigh_nan_runs_are_filled_and_warned_not_fit_problems(tmp_path: Path) -> None:
    cols = _columns()
    cols["thigh_p1_deg"][40:60] = np.nan  # 20 samples: a fit problem for a knee
    cols["thigh_p2_deg"][:] = np.nan  # nothing at all
    write_dataset(tmp_path / "d", name="d", participants=PAIR1,
                  trials=[{"pair": 1, "trial": 1, "columns": cols}])
    pt = load_dataset(tmp_path / "d").process_trial(1, 1)
    assert pt.usable_for_fit
    assert any(w.startswith("thigh_p1_deg: NaN run of 20 samples") for w in pt.warnings)
    assert "thigh_p2_deg: no valid sample (no thigh angle for P2)" in pt.warnings
    assert list(pt.thigh_deg) == ["P1"] and np.isfinite(pt.thigh_deg["P1"]).all()


# ------------------------------------------------------------------ property
_times = st.lists(st.one_of(st.floats(allow_nan=True, allow_infinity=True, width=64),
                            st.integers(-10**20, 10**20), st.booleans(), st.text(max_size=3)),
                  max_size=8)


@given(_times)
def test_event_arrays_are_accepted_exactly_when_finite_and_strictly_increasing(
        values: list[object]) -> None:
    ok = (all(isinstance(v, (int, float)) and not isinstance(v, bool)
              and math.isfinite(float(v)) for v in values)  # type: ignore[arg-type]
          and all(float(b) > float(a)  # type: ignore[arg-type]
                  for a, b in itertools.pairwise(values)))
    try:
        e = TrialEntry(pair=1, trial=1, file="a.csv", heel_strikes_p2_s=values)  # type: ignore[arg-type]
    except InputError as err:
        assert not ok
        assert err.key == "heel_strikes_p2_s"
        assert "\n" not in str(err)
    else:
        assert ok
        assert e.heel_strikes_p2_s == tuple(float(v) for v in values)  # type: ignore[arg-type]
        assert e.to_toml()["heel_strikes_p2_s"] == [float(v) for v in values]  # type: ignore[arg-type]
