"""Regenerate the dataset test corpus: ``valid_small/`` and ``broken/<case>/``.

Run from anywhere: ``python3 tests/data/make_dataset_corpus.py``. Deterministic (seeded);
``tests/dataset/test_dataset_corpus.py`` checks that the committed files equal its output.
Each broken case is the smallest dataset showing one defect; the expected exit status and
message of ``exo-codmp inspect`` for each are in that test file.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "dataset"))

from dataset_helpers import PAIR1, walk_columns  # noqa: E402

from exo_codmp.dataset import write_dataset  # noqa: E402
from exo_codmp.dataset.csvio import format_csv  # noqa: E402

TOML = """\
format = "exo-codmp/three-legged"
version = 1
name = "{name}"

[[participants]]
id = "11"
pair = 1
role = "P1"
tied_leg = "R"

[[participants]]
id = "12"
pair = 1
role = "P2"
tied_leg = "L"

[[trials]]
pair = 1
trial = 1
file = "pair1_trial1.csv"
{extra}"""

TINY = """\
# a tiny trial: 6 samples at 100 Hz
time_s,knee_p1_deg,knee_p2_deg,grf_p1_n,grf_p2_n
0.00,5.0,6.0,0.0,300.0
0.01,5.5,6.2,10.0,310.0
0.02,6.0,6.4,80.0,320.0
0.03,6.5,6.6,200.0,330.0
0.04,7.0,6.8,300.0,340.0
0.05,7.5,7.0,400.0,350.0
"""


def toml(name: str, extra: str = "") -> str:
    return TOML.format(name=name, extra=extra)


def tiny_with(line_no: int, new_line: str) -> str:
    """TINY with its ``line_no``-th line (1-based) replaced."""
    lines = TINY.splitlines()
    lines[line_no - 1] = new_line
    return "\n".join(lines) + "\n"


def walking_csv(duration_s: float, edit: Callable[[dict], None] | None = None) -> str:
    cols, _ = walk_columns(duration_s=duration_s, fs_hz=50.0, stride_s=(1.0, 1.0),
                           offset_s=(0.3, 0.8), events=("grf", "grf"), force=None, seed=3)
    if edit is not None:
        edit(cols)
    return format_csv(cols, comments=["synthetic walking, 50 Hz, solo"], float_format="%.5g")


def _nan(column: str, start: int, n: int) -> Callable[[dict], None]:
    def edit(cols: dict) -> None:
        cols[column] = cols[column].copy()
        cols[column][start:start + n] = float("nan")
    return edit


# case -> {file name: text}
CASES: dict[str, dict[str, str]] = {
    "missing_toml": {"pair1_trial1.csv": TINY},
    "empty_toml": {"dataset.toml": "", "pair1_trial1.csv": TINY},
    "bad_toml": {"dataset.toml": toml("bad toml").replace('tied_leg = "L"', 'tied_leg = "L'),
                 "pair1_trial1.csv": TINY},
    "unknown_format": {"dataset.toml": toml("x").replace("three-legged", "four-legged"),
                       "pair1_trial1.csv": TINY},
    "unknown_version": {"dataset.toml": toml("x").replace("version = 1", "version = 2"),
                        "pair1_trial1.csv": TINY},
    "bad_role": {"dataset.toml": toml("x").replace('role = "P2"', 'role = "P3"'),
                 "pair1_trial1.csv": TINY},
    "unknown_key": {"dataset.toml": toml("x", "yaw0 = 0.0\n"), "pair1_trial1.csv": TINY},
    "unknown_pair": {"dataset.toml": toml("x").replace("pair = 1\ntrial = 1",
                                                       "pair = 7\ntrial = 1"),
                     "pair1_trial1.csv": TINY},
    "duplicate_trial": {"dataset.toml": toml("x", '\n[[trials]]\npair = 1\ntrial = 1\n'
                                                  'file = "again.csv"\n'),
                        "pair1_trial1.csv": TINY, "again.csv": TINY},
    "path_escape": {"dataset.toml": toml("x").replace('"pair1_trial1.csv"',
                                                      '"../outside.csv"')},
    "missing_csv": {"dataset.toml": toml("x")},
    "empty_csv": {"dataset.toml": toml("x"), "pair1_trial1.csv": ""},
    "header_only": {"dataset.toml": toml("x"),
                    "pair1_trial1.csv": "# nothing recorded\n" + TINY.splitlines()[1] + "\n"},
    "missing_column": {"dataset.toml": toml("x"), "pair1_trial1.csv": TINY.replace(
        "knee_p2_deg", "knee_p3_deg")},
    "non_numeric": {"dataset.toml": toml("x"),
                    "pair1_trial1.csv": tiny_with(5, "0.02,abc,6.4,80.0,320.0")},
    "inf_value": {"dataset.toml": toml("x"),
                  "pair1_trial1.csv": tiny_with(6, "0.03,6.5,inf,200.0,330.0")},
    "ragged_row": {"dataset.toml": toml("x"),
                   "pair1_trial1.csv": tiny_with(4, "0.01,5.5,6.2,10.0")},
    "non_monotonic_time": {"dataset.toml": toml("x"),
                           "pair1_trial1.csv": tiny_with(6, "0.015,6.5,6.6,200.0,330.0")},
    "missing_yaw0": {"dataset.toml": toml("x"), "pair1_trial1.csv": TINY.replace(
        "grf_p2_n\n", "grf_p2_n,force_n,yaw_deg\n").replace("0\n", "0,10.0,40.0\n")},
    "missing_gait_channel": {"dataset.toml": toml("x"),
                             "pair1_trial1.csv": TINY.replace("grf_p2_n", "gfr_p2_n")},
    "partial_smart_shoe": {"dataset.toml": toml("x"), "pair1_trial1.csv": TINY.replace(
        "grf_p1_n", "heel_p1_n")},
    "bad_heel_strike_value": {"dataset.toml": toml("x"), "pair1_trial1.csv": TINY.replace(
        "grf_p1_n", "heel_strike_p1").replace("0.02,6.0,6.4,80.0", "0.02,6.0,6.4,2")
        .replace(",10.0,", ",0,").replace(",0.0,", ",1,").replace(",200.0,", ",0,")
        .replace(",300.0,340", ",0,340").replace(",400.0,", ",0,")},
    # format 1.2: thigh columns, labelled events, single walkers
    "thigh_out_of_range": {"dataset.toml": toml("x").replace("version = 1", "version = 1.2"),
                           "pair1_trial1.csv": TINY.replace("grf_p2_n\n", "grf_p2_n,thigh_p1_deg\n")
                           .replace("0\n", "0,10.0\n").replace("0.02,6.0,6.4,80.0,320.0,10.0",
                                                                "0.02,6.0,6.4,80.0,320.0,212")},
    "events_not_increasing": {"dataset.toml": toml("x", "heel_strikes_p1_s = [0.01, 0.03, 0.02]\n")
                              .replace("version = 1", "version = 1.2"), "pair1_trial1.csv": TINY},
    "events_outside_recording": {"dataset.toml": toml("x", "toe_offs_p2_s = [0.02, 0.5]\n")
                                 .replace("version = 1", "version = 1.2"),
                                 "pair1_trial1.csv": TINY},
    "events_need_version": {"dataset.toml": toml("x", "heel_strikes_p1_s = [0.01]\n")
                            .replace("version = 1", "version = 1.1"), "pair1_trial1.csv": TINY},
    "walker_mismatch": {"dataset.toml": toml("x").replace("version = 1", "version = 1.2")
                        .replace('name = "x"\n', 'name = "x"\nkind = "single-walker"\n')
                        .replace('tied_leg = "R"\n', 'tied_leg = "R"\nwalker = "a"\n')
                        .replace('tied_leg = "L"\n', 'tied_leg = "L"\nwalker = "b"\n'),
                        "pair1_trial1.csv": TINY},
    # warnings for inspect (exit 0), refusals for fit
    "nan_run_long": {"dataset.toml": toml("nan run"),
                     "pair1_trial1.csv": walking_csv(4.4, _nan("knee_p1_deg", 60, 12))},
    "nan_run_short": {"dataset.toml": toml("short nan run"),
                      "pair1_trial1.csv": walking_csv(4.4, _nan("knee_p2_deg", 70, 2))},
    "too_few_cycles": {"dataset.toml": toml("one cycle"),
                       "pair1_trial1.csv": walking_csv(1.8)},
}


def write_valid_small(dest: Path) -> None:
    """A valid dataset: pair 1 of Table I, three short trials covering every channel kind."""
    common = {"duration_s": 4.5, "fs_hz": 50.0, "stride_s": (1.05, 1.1),
              "offset_s": (0.25, 0.7)}
    t1, _ = walk_columns(events=("smart_shoe", "grf"), force="force_n+yaw_deg", yaw0_deg=3.0,
                         jitter=True, seed=1, **common)  # type: ignore[arg-type]
    t2, _ = walk_columns(events=("heel_strike", "heel_strike"), force="force_sagittal_n",
                         seed=2, **common)  # type: ignore[arg-type]
    t3, _ = walk_columns(events=("grf", "grf"), force=None, seed=3, **common)  # type: ignore[arg-type]
    write_dataset(
        dest, name="valid small", participants=PAIR1, float_format="%.5g",
        description="Synthetic: tests/data/make_dataset_corpus.py",
        trials=[
            {"pair": 1, "trial": 1, "columns": t1, "yaw0_deg": 3.0,
             "comments": ["irregular time stamps, raw tension and yaw (Eq. 1)"]},
            {"pair": 1, "trial": 2, "columns": t2, "comments": ["labelled heel strikes"]},
            {"pair": 1, "trial": 3, "columns": t3, "file": "solo/pair1_trial3.csv",
             "notes": "solo walking, no cable", "comments": ["solo: no force"]},
        ],
    )


def write_corpus(root: Path) -> None:
    """Write ``root/valid_small`` and ``root/broken/<case>`` (replacing what is there)."""
    write_valid_small(root / "valid_small")
    broken = root / "broken"
    if broken.exists():
        shutil.rmtree(broken)
    for case, files in CASES.items():
        d = broken / case
        d.mkdir(parents=True)
        for name, text in files.items():
            (d / name).write_text(text, encoding="utf-8")


if __name__ == "__main__":
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else HERE
    with tempfile.TemporaryDirectory() as tmp:
        write_corpus(Path(tmp))  # build completely first, then copy over
        for sub in ("valid_small", "broken"):
            if (out / sub).exists():
                shutil.rmtree(out / sub)
            shutil.copytree(Path(tmp) / sub, out / sub)
    print(f"wrote {out / 'valid_small'} and {len(CASES)} cases under {out / 'broken'}")
