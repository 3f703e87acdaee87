"""Writer -> reader round trips, append_trial, atomicity, the frozen records."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from dataset_helpers import PAIR1, PAIR2, walk_columns
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from exo_codmp.dataset import (
    DuplicateTrialError,
    FormatError,
    MissingColumnError,
    NewTrial,
    Participant,
    TimeOrderError,
    TrialEntry,
    UnknownPairError,
    append_trial,
    load_dataset,
    write_dataset,
)
from exo_codmp.errors import InputError

finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    n=st.integers(2, 40),
    data=st.data(),
    extra=st.booleans(),
    force=st.sampled_from([None, "force_n+yaw_deg", "force_sagittal_n"]),
)
def test_write_then_read_gives_the_same_columns(tmp_path_factory: pytest.TempPathFactory,
                                                n: int, data: st.DataObject, extra: bool,
                                                force: str | None) -> None:
    dt = data.draw(st.lists(st.floats(1e-4, 1.0), min_size=n - 1, max_size=n - 1))
    t0 = data.draw(st.floats(-100, 100))
    t = t0 + np.concatenate([[0.0], np.cumsum(dt)])
    if np.any(np.diff(t) <= 0):
        return  # float addition collapsed two stamps; not a valid trial
    cols: dict[str, np.ndarray] = {"time_s": t}
    for name in ("knee_p1_deg", "knee_p2_deg", "grf_p1_n", "grf_p2_n"):
        cols[name] = np.asarray(data.draw(st.lists(finite, min_size=n, max_size=n)))
    if force == "force_n+yaw_deg":
        cols["force_n"] = np.asarray(data.draw(st.lists(finite, min_size=n, max_size=n)))
        cols["yaw_deg"] = np.asarray(data.draw(st.lists(finite, min_size=n, max_size=n)))
    elif force == "force_sagittal_n":
        cols["force_sagittal_n"] = np.asarray(data.draw(st.lists(finite, min_size=n,
                                                                 max_size=n)))
    if extra:
        cols["anything_else"] = np.full(n, np.nan)
    root = tmp_path_factory.mktemp("rt") / "ds"
    yaw0 = data.draw(st.floats(-30, 30))
    write_dataset(root, name="rt", participants=PAIR1, float_format="%r",
                  trials=[NewTrial(pair=1, trial=1, columns=cols, yaw0_deg=yaw0,
                                   comments=("a comment", "another"))])
    ds = load_dataset(root)
    assert ds.trials == (TrialEntry(pair=1, trial=1, file="pair1_trial1.csv", yaw0_deg=yaw0),)
    raw = ds.read_trial(1, 1)
    assert list(raw.columns) == list(cols)
    for name, v in cols.items():
        np.testing.assert_array_equal(raw.columns[name], v)
    assert raw.comments == ("a comment", "another")
    assert raw.header_line == 3
    assert raw.line_numbers.tolist() == list(range(4, 4 + n))


def test_default_format_keeps_ten_digits_and_exact_time(tmp_path: Path) -> None:
    cols, _ = walk_columns(duration_s=3.0, jitter=True, seed=5)
    write_dataset(tmp_path / "d", name="x", participants=PAIR1,
                  trials=[{"pair": 1, "trial": 1, "columns": cols, "yaw0_deg": 3.0}])
    raw = load_dataset(tmp_path / "d").read_trial(1, 1)
    np.testing.assert_array_equal(raw.t_s, cols["time_s"])
    np.testing.assert_allclose(raw.columns["knee_p1_deg"], cols["knee_p1_deg"], rtol=1e-9)


def test_participants_and_metadata_round_trip(tmp_path: Path) -> None:
    cols, _ = walk_columns(duration_s=2.0, events=("grf", "grf"), force=None)
    write_dataset(tmp_path / "d", name="two pairs", participants=PAIR1 + PAIR2,
                  description="for the test", metadata={"lab": "x", "rate_hz": 100},
                  trials=[{"pair": 2, "trial": 1, "columns": cols, "notes": "solo"}])
    ds = load_dataset(tmp_path / "d")
    assert ds.name == "two pairs" and ds.pairs == (1, 2)
    assert ds.participants[0] == Participant(**PAIR1[0])  # type: ignore[arg-type]
    assert ds.participant(2, "P2").id == "22"
    assert ds.trial_entry(2, 1).notes == "solo"
    with pytest.raises(UnknownPairError):
        ds.trial_entry(1, 1)
    # loading the toml file path works too
    assert load_dataset(tmp_path / "d" / "dataset.toml").name == "two pairs"


def test_participant_and_trial_entry_validate_themselves() -> None:
    with pytest.raises(FormatError, match="role"):
        Participant(id="1", pair=1, role="P3", tied_leg="L")
    with pytest.raises(FormatError, match="tied_leg"):
        Participant(id="1", pair=1, role="P1", tied_leg="left")
    with pytest.raises(FormatError, match="id"):
        Participant(id=1, pair=1, role="P1", tied_leg="L")  # type: ignore[arg-type]
    with pytest.raises(FormatError, match="mass_kg"):
        Participant(id="1", pair=1, role="P1", tied_leg="L", mass_kg=-3)
    with pytest.raises(FormatError, match="pair"):
        TrialEntry(pair=True, trial=1, file="a.csv")  # type: ignore[arg-type]
    p = Participant(id="1", pair=1, role="P1", tied_leg="L")
    with pytest.raises(AttributeError):
        p.pair = 2  # type: ignore[misc]


def test_writer_refuses_what_the_reader_would_refuse(tmp_path: Path) -> None:
    cols, _ = walk_columns(duration_s=1.0, force=None)
    bad_time = dict(cols, time_s=cols["time_s"][::-1].copy())
    with pytest.raises(TimeOrderError):
        write_dataset(tmp_path / "d", name="x", participants=PAIR1,
                      trials=[{"pair": 1, "trial": 1, "columns": bad_time}])
    no_knee = {k: v for k, v in cols.items() if k != "knee_p2_deg"}
    with pytest.raises(MissingColumnError):
        write_dataset(tmp_path / "d", name="x", participants=PAIR1,
                      trials=[{"pair": 1, "trial": 1, "columns": no_knee}])
    with pytest.raises(UnknownPairError):
        write_dataset(tmp_path / "d", name="x", participants=PAIR1,
                      trials=[{"pair": 3, "trial": 1, "columns": cols}])
    with pytest.raises(FormatError, match="unknown key"):
        write_dataset(tmp_path / "d", name="x", participants=PAIR1,
                      trials=[{"pair": 1, "trial": 1, "columns": cols, "yaw0": 1.0}])
    assert not (tmp_path / "d").exists()
    assert list(tmp_path.iterdir()) == []  # nothing left behind


def test_rewriting_a_dataset_is_atomic(tmp_path: Path) -> None:
    cols, _ = walk_columns(duration_s=1.0, force=None)
    root = tmp_path / "d"
    write_dataset(root, name="first", participants=PAIR1,
                  trials=[{"pair": 1, "trial": 1, "columns": cols}])
    before = {p.name: p.read_bytes() for p in root.iterdir()}
    with pytest.raises(InputError):
        write_dataset(root, name="second", participants=PAIR1,
                      trials=[{"pair": 1, "trial": 1, "columns": cols},
                              {"pair": 1, "trial": 1, "columns": cols, "file": "b.csv"}])
    assert {p.name: p.read_bytes() for p in root.iterdir()} == before
    write_dataset(root, name="second", participants=PAIR1,
                  trials=[{"pair": 1, "trial": 2, "columns": cols}])
    assert load_dataset(root).name == "second"
    assert sorted(p.name for p in root.iterdir()) == [".exo-codmp-manifest.json", "dataset.toml",
                                                     "pair1_trial2.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_append_trial(tmp_path: Path) -> None:
    cols, _ = walk_columns(duration_s=2.0, force=None)
    root = tmp_path / "d"
    write_dataset(root, name="rec", participants=PAIR1 + PAIR2,
                  trials=[{"pair": 1, "trial": 1, "columns": cols}])
    entry = append_trial(root, {"pair": 2, "trial": 1, "columns": cols, "notes": "new"})
    assert entry == TrialEntry(pair=2, trial=1, file="pair2_trial1.csv", notes="new")
    ds = load_dataset(root)
    assert [(t.pair, t.trial) for t in ds.trials] == [(1, 1), (2, 1)]
    np.testing.assert_array_equal(ds.read_trial(2, 1).t_s, cols["time_s"])
    toml_before = (root / "dataset.toml").read_bytes()
    with pytest.raises(DuplicateTrialError):
        append_trial(root, NewTrial(pair=2, trial=1, columns=cols, file="other.csv"))
    with pytest.raises(UnknownPairError):
        append_trial(root, NewTrial(pair=9, trial=1, columns=cols))
    with pytest.raises(DuplicateTrialError, match="already belongs"):
        append_trial(root, NewTrial(pair=2, trial=2, columns=cols, file="pair1_trial1.csv"))
    bad = dict(cols, time_s=np.zeros_like(cols["time_s"]))
    with pytest.raises(TimeOrderError):
        append_trial(root, NewTrial(pair=2, trial=2, columns=bad))
    assert (root / "dataset.toml").read_bytes() == toml_before
    assert not (root / "pair2_trial2.csv").exists()
    # an orphan CSV (left by an interrupted append) is overwritten by the retry
    (root / "pair2_trial2.csv").write_text("half")
    append_trial(root, NewTrial(pair=2, trial=2, columns=cols))
    assert load_dataset(root).read_trial(2, 2).t_s.size == cols["time_s"].size
    assert not [p for p in root.iterdir()
                if p.name.startswith(".") and p.name != ".exo-codmp-manifest.json"]


def test_a_60_s_1_khz_trial_round_trips(tmp_path: Path) -> None:
    cols, _ = walk_columns(duration_s=60.0, fs_hz=1000.0, seed=9)
    write_dataset(tmp_path / "d", name="long", participants=PAIR1,
                  trials=[{"pair": 1, "trial": 1, "columns": cols, "yaw0_deg": 3.0}])
    raw = load_dataset(tmp_path / "d").read_trial(1, 1)
    assert raw.t_s.size == 60_000
    assert os.path.getsize(tmp_path / "d" / "pair1_trial1.csv") > 1_000_000
