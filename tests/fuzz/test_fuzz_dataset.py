"""Fuzzing the dataset reader through ``exo-codmp inspect`` (in-process), and its hard cases.

Inputs: the committed ``tests/data/valid_small`` dataset with ``dataset.toml`` mutated
(wrong types, extra or deleted keys, nesting 40 or 1000 deep, huge numbers and arrays, byte
damage) or one trial CSV damaged (truncation, flipped and non-UTF-8 bytes, BOM, CRLF, NaN and
inf cells, absurd magnitudes, duplicate or swapped header columns, ragged rows, full-width
digits, U+2028). Each input must either be read (exit 0) or give exit status 2 with exactly
one line on stderr naming a file of the dataset; no traceback, no warning printed.

Then the cases one by one: symlinks leading out of the folder, a 1 GiB sparse CSV and
``dataset.toml`` (refused from their size, with bounded memory), a 1000-deep array, a knee
angle of 1e308, full-width digits, a U+2028 in a comment.
"""

from __future__ import annotations

import random
import shutil
import sys
import tempfile
import tracemalloc
from pathlib import Path

import pytest
from fuzz_helpers import (
    NASTY_TOML,
    RANDOMS,
    check_cli,
    dump_toml,
    mutate_bytes,
    mutate_tree,
    run_cli,
    write,
)
from hypothesis import given, settings

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

VALID = Path(__file__).resolve().parents[1] / "data" / "valid_small"
CSVS = ("pair1_trial1.csv", "pair1_trial2.csv", "solo/pair1_trial3.csv")
FAST, SLOW = 40, 80


def _copy(tmp: str) -> Path:
    ds = Path(tmp) / "ds"
    shutil.copytree(VALID, ds)
    return ds


def _names(ds: Path) -> list[str]:
    return ["dataset.toml", *(Path(c).name for c in CSVS), str(ds)]


# ------------------------------------------------------------------ dataset.toml
def _toml_target(rnd: random.Random) -> None:
    doc = tomllib.loads((VALID / "dataset.toml").read_text())
    with tempfile.TemporaryDirectory() as tmp:
        ds = _copy(tmp)
        raw = dump_toml(mutate_tree(doc, rnd, NASTY_TOML, rnd.randint(1, 3))).encode()
        if rnd.random() < 0.35:
            raw = mutate_bytes(raw, rnd)
        write(ds / "dataset.toml", raw)
        check_cli("dataset.toml (inspect)", ["inspect", str(ds)], _names(ds))


@settings(max_examples=FAST)
@given(rnd=RANDOMS)
def test_fuzz_dataset_toml(rnd: random.Random) -> None:
    _toml_target(rnd)


@pytest.mark.slow
@settings(max_examples=SLOW)
@given(rnd=RANDOMS)
def test_fuzz_dataset_toml_slow(rnd: random.Random) -> None:
    _toml_target(rnd)


# ------------------------------------------------------------------ trial CSV
_CELLS = ["nan", "NaN", "inf", "-inf", "1e308", "-1e308", "1e999", "", "abc", "0x10", "1_0",
          "１２", "٣", "1e-320", " 5 ", "+3", "--1", "1,2"]


def _damage_csv(text: str, rnd: random.Random) -> bytes:
    lines = text.split("\n")
    header_i = next(i for i, ln in enumerate(lines) if ln and not ln.startswith("#"))
    names = lines[header_i].split(",")
    op = rnd.randrange(8)
    if op == 0:  # a cell replaced
        i = rnd.randrange(header_i + 1, len(lines) - 1)
        cells = lines[i].split(",")
        cells[rnd.randrange(len(cells))] = rnd.choice(_CELLS)
        lines[i] = ",".join(cells)
    elif op == 1:  # a duplicate header column
        names[rnd.randrange(len(names))] = rnd.choice(names)
        lines[header_i] = ",".join(names)
    elif op == 2:  # two header columns swapped (the data keeps its order)
        a, b = rnd.randrange(len(names)), rnd.randrange(len(names))
        names[a], names[b] = names[b], names[a]
        lines[header_i] = ",".join(names)
    elif op == 3:  # a column deleted from the header only, or a ragged row
        if rnd.random() < 0.5:
            del names[rnd.randrange(len(names))]
            lines[header_i] = ",".join(names)
        else:
            i = rnd.randrange(header_i + 1, len(lines) - 1)
            lines[i] = lines[i] + ",1"
    elif op == 4:  # a comment with a line separator inside, before the header
        lines.insert(0, "# note\u2028time_s,1,2")
    elif op == 5:  # rows shuffled (time no longer increasing), or duplicated
        body = lines[header_i + 1:]
        i = rnd.randrange(len(body))
        body.insert(rnd.randrange(len(body)), body[i])
        lines = lines[: header_i + 1] + body
    elif op == 6:  # the header renamed to something unknown
        names[rnd.randrange(len(names))] = rnd.choice(["knee_p3_deg", "TIME_S", "time_s ", ""])
        lines[header_i] = ",".join(names)
    else:
        return mutate_bytes(text.encode(), rnd)
    raw = "\n".join(lines).encode()
    return mutate_bytes(raw, rnd) if rnd.random() < 0.25 else raw


def _csv_target(rnd: random.Random) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        ds = _copy(tmp)
        csv = ds / rnd.choice(CSVS)
        write(csv, _damage_csv(csv.read_text(), rnd))
        check_cli("trial CSV (inspect)", ["inspect", str(ds)], _names(ds))


@settings(max_examples=FAST)
@given(rnd=RANDOMS)
def test_fuzz_trial_csv(rnd: random.Random) -> None:
    _csv_target(rnd)


@pytest.mark.slow
@settings(max_examples=SLOW)
@given(rnd=RANDOMS)
def test_fuzz_trial_csv_slow(rnd: random.Random) -> None:
    _csv_target(rnd)


# ------------------------------------------------------------------ cases one by one
def _one_line(argv: list[str], *needles: str) -> str:
    rc, _out, err = run_cli(argv)
    lines = err.splitlines()
    assert rc == 2 and len(lines) == 1, (rc, err)
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


def test_a_symlinked_dataset_toml_leading_outside_is_refused(tmp_path: Path) -> None:
    ds = _copy(str(tmp_path))
    outside = tmp_path / "elsewhere.toml"
    (ds / "dataset.toml").rename(outside)
    (ds / "dataset.toml").symlink_to(outside)
    _one_line(["inspect", str(ds)], "dataset.toml", "outside the dataset folder")


def test_a_symlinked_csv_leading_outside_is_refused(tmp_path: Path) -> None:
    ds = _copy(str(tmp_path))
    outside = tmp_path / "elsewhere.csv"
    (ds / CSVS[0]).rename(outside)
    (ds / CSVS[0]).symlink_to(outside)
    _one_line(["inspect", str(ds)], "outside the dataset folder")


def test_a_symlink_inside_the_folder_is_fine(tmp_path: Path) -> None:
    ds = _copy(str(tmp_path))
    (ds / "raw").mkdir()
    (ds / CSVS[0]).rename(ds / "raw" / "t1.csv")
    (ds / CSVS[0]).symlink_to(ds / "raw" / "t1.csv")
    rc, _out, err = run_cli(["inspect", str(ds)])
    assert rc == 0, err


@pytest.mark.parametrize("name", ["pair1_trial1.csv", "dataset.toml"])
def test_a_1_gib_sparse_file_is_refused_from_its_size_in_bounded_memory(
        tmp_path: Path, name: str) -> None:
    ds = _copy(str(tmp_path))
    with open(ds / name, "r+b") as fh:  # sparse: costs no disk
        fh.truncate(1 << 30)
    tracemalloc.start()
    try:
        line = _one_line(["inspect", str(ds)], name, "limit")
        _cur, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert "MiB" in line
    assert peak < 64 * 1024 * 1024, peak  # nothing near the file's size was allocated


def test_a_1000_deep_array_in_dataset_toml_is_one_line(tmp_path: Path) -> None:
    ds = _copy(str(tmp_path))
    text = (ds / "dataset.toml").read_text()
    (ds / "dataset.toml").write_text(text.replace('description = "',
                                                  "x = " + "[" * 1000 + "]" * 1000 +
                                                  '\ndescription = "', 1))
    _one_line(["inspect", str(ds)], "dataset.toml", "nested deeper")


def _set_cell(csv: Path, row: int, column: str, value: str) -> int:
    lines = csv.read_text().split("\n")
    h = next(i for i, ln in enumerate(lines) if ln and not ln.startswith("#"))
    j = lines[h].split(",").index(column)
    cells = lines[h + row].split(",")
    cells[j] = value
    lines[h + row] = ",".join(cells)
    csv.write_text("\n".join(lines))
    return h + row + 1  # its 1-based line number


def test_a_knee_angle_of_1e308_names_file_line_and_column_without_warnings(
        tmp_path: Path) -> None:
    ds = _copy(str(tmp_path))
    line = _set_cell(ds / CSVS[1], 5, "knee_p1_deg", "1e308")
    for cmd in (["inspect", str(ds)], ["fit", str(ds), "--out", str(tmp_path / "out"),
                                       "--no-plots"]):
        _one_line(cmd, f"pair1_trial2.csv:{line}", "knee_p1_deg", "plausible range")


def test_full_width_digits_are_not_numbers(tmp_path: Path) -> None:
    ds = _copy(str(tmp_path))
    line = _set_cell(ds / CSVS[1], 3, "knee_p2_deg", "５.１")
    _one_line(["inspect", str(ds)], f"pair1_trial2.csv:{line}", "knee_p2_deg", "ASCII")


def test_a_line_separator_in_a_comment_does_not_split_the_line(tmp_path: Path) -> None:
    ds = _copy(str(tmp_path))
    csv = ds / CSVS[1]
    csv.write_text("# a note\u2028with a line separator\n" + csv.read_text())
    line = _set_cell(csv, 4, "knee_p1_deg", "oops")
    # the line number counts "\n" only: the U+2028 did not add a line
    _one_line(["inspect", str(ds)], f"pair1_trial2.csv:{line}", "knee_p1_deg")
