"""The committed corpus: every broken dataset gives exit 2 and one line naming the place.

Each case runs ``exo-codmp inspect`` twice: in-process through ``exo_codmp.cli.main`` and as
a subprocess (``python3 -m exo_codmp inspect``). Warning cases exit 0 and show the warning.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from exo_codmp.cli import main
from exo_codmp.dataset import DatasetError, TrialNotUsableError, load_dataset

# case -> (file with the problem, location after the file name, words of the message)
ERRORS: dict[str, tuple[str, str, str]] = {
    "missing_toml": ("dataset.toml", "", "file not found"),
    "empty_toml": ("dataset.toml", "", "empty file"),
    "bad_toml": ("dataset.toml", ":15: column 14", "invalid TOML"),
    "unknown_format": ("dataset.toml", ":1: key 'format'", "unknown format"),
    "unknown_version": ("dataset.toml", ":2: key 'version'", "unknown format version 2"),
    "bad_role": ("dataset.toml", ":14: key 'participants[2].role'", "must be 'P1' or 'P2'"),
    "unknown_key": ("dataset.toml", ":21: key 'trials[1].yaw0'", "unknown key"),
    "unknown_pair": ("dataset.toml", ":18: key 'trials[1].pair'", "unknown pair 7"),
    "duplicate_trial": ("dataset.toml", ":24: key 'trials[2].trial'", "duplicate trial 1"),
    "path_escape": ("dataset.toml", ":20: key 'trials[1].file'", "outside the dataset"),
    "missing_csv": ("pair1_trial1.csv", ": key 'trials[1].file'", "not found"),
    "empty_csv": ("pair1_trial1.csv", "", "empty file"),
    "header_only": ("pair1_trial1.csv", ":2", "no data rows"),
    "missing_column": ("pair1_trial1.csv", ":2: column 'knee_p2_deg'", "missing required"),
    "non_numeric": ("pair1_trial1.csv", ":5: column 'knee_p1_deg'", "not a number: 'abc'"),
    "inf_value": ("pair1_trial1.csv", ":6: column 'knee_p2_deg'", "not a finite number"),
    "ragged_row": ("pair1_trial1.csv", ":4", "expected 5 comma-separated fields, found 4"),
    "non_monotonic_time": ("pair1_trial1.csv", ":6: column 'time_s'",
                           "not strictly increasing"),
    "missing_yaw0": ("dataset.toml", ": key 'trials[1].yaw0_deg'", "yaw0_deg"),
    "missing_gait_channel": ("pair1_trial1.csv", ":2: column 'heel_p2_n'",
                             "no gait-event channel for P2"),
    "partial_smart_shoe": ("pair1_trial1.csv", ":2: column 'mtp1_p1_n'", "smart-shoe"),
    "bad_heel_strike_value": ("pair1_trial1.csv", ":5: column 'heel_strike_p1'",
                              "must be 0 or 1, got 2"),
    # format 1.2
    "thigh_out_of_range": ("pair1_trial1.csv", ":5: column 'thigh_p1_deg'",
                           "thigh angle 212 deg is beyond +-180 deg"),
    "events_not_increasing": ("dataset.toml", ":21: key 'trials[1].heel_strikes_p1_s'",
                              "strictly increasing"),
    "events_outside_recording": ("dataset.toml", ":21: key 'trials[1].toe_offs_p2_s'",
                                 "toe_offs_p2_s[1] = 0.5 s is outside the recording"),
    "events_need_version": ("dataset.toml", ":21: key 'trials[1].heel_strikes_p1_s'",
                            "needs version = 1.2 (the file says version 1.1)"),
    "walker_mismatch": ("dataset.toml", ":18: key 'participants[2].walker'",
                        "is one person: walker 'b' differs from 'a'"),
}
# case -> words that must appear in inspect's output (exit 0)
WARNINGS: dict[str, str] = {
    "nan_run_long": "knee_p1_deg: NaN run of 12 samples at lines 63-74",
    "nan_run_short": "knee_p2_deg: 2 NaN sample(s) at lines 73-74",
    "too_few_cycles": "P1: only 1 gait cycle(s)",
}


def test_every_case_of_the_corpus_is_tested(corpus_dir: Path) -> None:
    cases = sorted(p.name for p in (corpus_dir / "broken").iterdir())
    assert cases == sorted([*ERRORS, *WARNINGS])


def expected_line(case_dir: Path, case: str) -> tuple[str, str]:
    file, where, words = ERRORS[case]
    return f"exo-codmp: error: {case_dir / file}{where}: ", words


def check_error(stderr: str, case_dir: Path, case: str) -> None:
    prefix, words = expected_line(case_dir, case)
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(prefix), f"{lines[0]!r} does not start with {prefix!r}"
    assert words in lines[0]
    assert "Traceback" not in stderr


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_broken_case_in_process(case: str, corpus_dir: Path,
                                capsys: pytest.CaptureFixture[str]) -> None:
    case_dir = corpus_dir / "broken" / case
    for extra in ([], ["--json"]):
        assert main(["inspect", str(case_dir), *extra]) == 2
        out, err = capsys.readouterr()
        assert out == ""
        check_error(err, case_dir, case)


@pytest.mark.parametrize("case", sorted(ERRORS))
def test_broken_case_as_subprocess(case: str, corpus_dir: Path) -> None:
    case_dir = corpus_dir / "broken" / case
    proc = subprocess.run([sys.executable, "-m", "exo_codmp", "inspect", str(case_dir)],
                          capture_output=True, text=True, check=False, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == ""
    check_error(proc.stderr, case_dir, case)


@pytest.mark.parametrize("case", sorted(WARNINGS))
def test_warning_cases_are_reported_by_inspect(case: str, corpus_dir: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    case_dir = corpus_dir / "broken" / case
    assert main(["inspect", str(case_dir)]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert f"warning: {WARNINGS[case]}" in out
    assert main(["inspect", str(case_dir), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    (trial,) = doc["trials"]
    assert any(WARNINGS[case] in w for w in trial["warnings"])
    # what inspect only warns about, fit must refuse: validate_for_fit raises
    pt = load_dataset(case_dir).process_trial(1, 1)
    if case == "nan_run_short":
        assert trial["usable_for_fit"] is True
        pt.validate_for_fit()
    else:
        assert trial["usable_for_fit"] is False
        with pytest.raises(TrialNotUsableError):
            pt.validate_for_fit()


@pytest.mark.slow  # imports scipy in a fresh interpreter: ~1.5 s each, more when loaded
@pytest.mark.parametrize("case", sorted(WARNINGS))
def test_warning_cases_as_subprocess(case: str, corpus_dir: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "exo_codmp", "inspect",
                           str(corpus_dir / "broken" / case)],
                          capture_output=True, text=True, check=False, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f"warning: {WARNINGS[case]}" in proc.stdout


def test_errors_are_dataset_errors(corpus_dir: Path) -> None:
    with pytest.raises(DatasetError):
        load_dataset(corpus_dir / "broken" / "unknown_pair")
    with pytest.raises(DatasetError):
        load_dataset(corpus_dir / "broken" / "non_numeric").read_trial(1, 1)


def test_inspect_json_of_the_valid_dataset(corpus_dir: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(corpus_dir / "valid_small"), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc) == ["trials"]
    assert [(t["pair"], t["trial"], t["file"]) for t in doc["trials"]] == [
        (1, 1, "pair1_trial1.csv"), (1, 2, "pair1_trial2.csv"), (1, 3, "solo/pair1_trial3.csv")]
    for t in doc["trials"]:
        assert {"pair", "trial", "file", "duration_s", "sample_rate_hz", "participants",
                "force_rms_per_cycle_n"} <= set(t)
        assert isinstance(t["pair"], int) and isinstance(t["trial"], int)
        assert isinstance(t["duration_s"], float) and isinstance(t["sample_rate_hz"], float)
        assert t["sample_rate_hz"] == 50.0 and 4.4 < t["duration_s"] < 4.5
        assert set(t["participants"]) == {"P1", "P2"}
        for p in t["participants"].values():
            assert set(p) == {"heel_strikes_s", "cycles"}
            assert isinstance(p["cycles"], int) and p["cycles"] == len(p["heel_strikes_s"]) - 1
            assert all(isinstance(v, float) for v in p["heel_strikes_s"])
        assert t["warnings"] == []
    t1, t2, t3 = doc["trials"]
    # force RMS: one value per P1 cycle; the synthetic F_N = 20 sin + 5 has RMS ~ 15 N
    assert len(t1["force_rms_per_cycle_n"]) == t1["participants"]["P1"]["cycles"]
    assert all(13.0 < v < 17.0 for v in t1["force_rms_per_cycle_n"] + t2["force_rms_per_cycle_n"])
    assert t3["force_rms_per_cycle_n"] == [] and t3["force"] is None
    # labelled heel strikes come back exactly (trial 2 uses heel_strike_pK)
    assert t2["participants"]["P1"]["heel_strikes_s"][:2] == [0.26, 1.3]


def test_inspect_table_of_the_valid_dataset(corpus_dir: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["inspect", str(corpus_dir / "valid_small")]) == 0
    out = capsys.readouterr().out
    assert "dataset 'valid small'" in out
    assert "solo/pair1_trial3.csv" in out and "force: none (solo trial)" in out
    assert "P1 (smart_shoe): 4 heel strikes, 3 cycles" in out
    assert "warning" not in out


def test_committed_corpus_equals_the_generator_output(corpus_dir: Path,
                                                      tmp_path: Path) -> None:
    sys.path.insert(0, str(corpus_dir))
    try:
        import make_dataset_corpus
    finally:
        sys.path.remove(str(corpus_dir))
    make_dataset_corpus.write_corpus(tmp_path)

    def files(root: Path) -> dict[str, bytes]:
        # the output manifest (docs/outputs.md) carries the time it was written: not compared
        return {p.relative_to(root).as_posix(): p.read_bytes()
                for p in sorted(root.rglob("*"))
                if p.is_file() and p.name != ".exo-codmp-manifest.json"}

    for sub in ("valid_small", "broken"):
        assert files(tmp_path / sub) == files(corpus_dir / sub)
    total = sum(len(b) for b in files(corpus_dir).values())
    assert total < 100_000, total
