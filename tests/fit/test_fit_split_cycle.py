"""A dataset the baseline cannot fit (one gait cycle split in two by a spurious heel strike)
is refused in one line that names the trial file, the pair, trial and participant, and the
cycle by its place and time: the user can find it. Made by the second dyad generator of the
coupling benchmark (``benchmarks/_dyad2.py``, seed 8: its P2 heel-strike detection splits
cycle 4 of pair 1 trial 1); if that generator changes, pick the seed it splits again."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from exo_codmp.cli import main

REPO = Path(__file__).resolve().parents[2]


def test_a_split_cycle_is_one_line_naming_file_trial_participant_and_cycle(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sys.path.insert(0, str(REPO / "benchmarks"))
    try:
        from _dyad2 import write_dyad2  # type: ignore[import-not-found]
    finally:
        sys.path.remove(str(REPO / "benchmarks"))
    data = write_dyad2(tmp_path / "d8", 8, True)
    out = tmp_path / "fit"
    assert main(["fit", str(data), "--out", str(out), "--method", "improved",
                 "--no-plots"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert re.fullmatch(
        r"exo-codmp: error: pair1_trial1\.csv: pair 1 trial 1 P2: baseline: cycle 4 "
        r"\(\d+\.\d\d-\d+\.\d\d s\): not whole cycles: .*", err[0]), err[0]
    assert not out.exists()
