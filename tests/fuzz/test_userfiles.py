"""``exo_codmp.userfiles``: the one strict reader every loader uses (docs/input-files.md)."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest

from exo_codmp.errors import InputError
from exo_codmp.userfiles import (
    MAX_NESTING,
    check_keys,
    finite_float,
    finite_int,
    is_finite_number,
    load_json,
    load_toml,
    read_bytes,
)


def test_only_regular_files_are_read(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="is a folder"):
        read_bytes(tmp_path)
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match="not a regular file"):  # and it does not block
        read_bytes(fifo)
    with pytest.raises(InputError, match="file not found"):
        read_bytes(tmp_path / "none.toml")


def test_a_file_above_the_limit_is_refused_from_its_size(tmp_path: Path) -> None:
    p = tmp_path / "big.json"
    with open(p, "wb") as fh:
        fh.truncate(10_000)
    with pytest.raises(InputError, match="10000 bytes, above the"):
        read_bytes(p, max_bytes=9_999)
    assert len(read_bytes(p, max_bytes=10_000)) == 10_000


def test_inside_refuses_a_symlink_out_of_the_folder(tmp_path: Path) -> None:
    (tmp_path / "in").mkdir()
    (tmp_path / "out.toml").write_text("a = 1\n")
    (tmp_path / "in" / "link.toml").symlink_to(tmp_path / "out.toml")
    with pytest.raises(InputError, match="outside its folder"):
        load_toml(tmp_path / "in" / "link.toml", inside=tmp_path / "in")
    assert load_toml(tmp_path / "in" / "link.toml", inside=tmp_path) == {"a": 1}


def test_utf8_with_an_optional_bom(tmp_path: Path) -> None:
    p = tmp_path / "a.toml"
    p.write_bytes(b"\xef\xbb\xbfa = 1\n")
    assert load_toml(p) == {"a": 1}
    p.write_bytes(b"a = 1\nb = \"\xff\"\n")
    with pytest.raises(InputError, match=r"a\.toml:2: not UTF-8 text \(byte 0xff"):
        load_toml(p)


def test_nesting_is_bounded_and_named(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    p.write_text('{"x": {"y": ' + "[" * MAX_NESTING + "]" * MAX_NESTING + "}}")
    with pytest.raises(InputError, match=r"key 'x\.y\[0\]\[0\]") as info:
        load_json(p)
    assert "nested deeper than 32 levels" in str(info.value)
    p.write_text("[" * 100_000 + "]" * 100_000)  # deeper than the parser's recursion limit
    with pytest.raises(InputError, match="nested deeper"):
        load_json(p)
    t = tmp_path / "a.toml"
    t.write_text("x = " + "[" * 1000 + "]" * 1000 + "\n")
    with pytest.raises(InputError, match="nested deeper"):
        load_toml(t)


def test_json_constants_and_huge_literals(tmp_path: Path) -> None:
    p = tmp_path / "a.json"
    for text in ('{"a": NaN}', '{"a": -Infinity}', '{"a": ' + "9" * 5000 + "}"):
        p.write_text(text)
        with pytest.raises(InputError, match="invalid JSON"):
            load_json(p)


@pytest.mark.parametrize("value", [True, False, "1.0", "", None, [1.0], math.nan, math.inf,
                                   10**400, -(10**400)])
def test_finite_float_refuses_what_is_not_a_finite_number(value: object) -> None:
    assert not is_finite_number(value)
    with pytest.raises(InputError, match=r"key 'a\.b': must be a finite number"):
        finite_float(value, "a.b")


def test_finite_float_accepts_ints_floats_and_numpy_and_checks_bounds() -> None:
    import numpy as np

    assert finite_float(3, "k") == 3.0 and finite_float(np.float32(0.5), "k") == 0.5
    assert is_finite_number(10**300) and not is_finite_number(np.bool_(True))
    with pytest.raises(InputError, match="must be > 0"):
        finite_float(0.0, "k", lo=0.0, lo_open=True)
    with pytest.raises(InputError, match="must be <= 1"):
        finite_float(2, "k", hi=1.0)


def test_check_keys_names_the_dotted_path() -> None:
    with pytest.raises(InputError, match=r"f\.toml: key 'pairs\[0\]\.colour': unknown key "
                                         r"\(known: id, role\)"):
        check_keys({"id": 1, "colour": 2}, ("id", "role"), source="f.toml", prefix="pairs[0]")


def test_a_file_name_with_a_line_separator_stays_one_line() -> None:
    msg = str(InputError("bad", source="a\u2028b\nc.toml", line=3))
    assert msg == "a\\u2028b\\nc.toml:3: bad" and len(msg.splitlines()) == 1


def test_load_toml_reads_one_table_strictly(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_text("[a.b]\nx = 1\ny = 2\n[c]\nz = 3\n")
    assert load_toml(p, table="a.b", known=("x", "y")) == {"x": 1, "y": 2}
    with pytest.raises(InputError) as info:
        load_toml(p, table="a.b", known=("x",))
    assert str(info.value).startswith(f"{p}: key 'a.b.y': unknown key")
    with pytest.raises(InputError, match=r"key 'a\.q': missing table"):
        load_toml(p, table="a.q")
    with pytest.raises(InputError, match=r"key 'c\.z': must be a table, got int"):
        load_toml(p, table="c.z")


@pytest.mark.parametrize("value", [True, 2.0, "2", None, 1.5])
def test_finite_int_wants_an_int_not_a_bool_or_a_float(value: object) -> None:
    with pytest.raises(InputError, match="key 'n': must be an integer"):
        finite_int(value, "n")


def test_bounds_open_and_closed() -> None:
    assert finite_int(8, "n", lo=8, hi=8) == 8
    with pytest.raises(InputError, match="must be >= 8, got 7"):
        finite_int(7, "n", lo=8)
    with pytest.raises(InputError, match=r"must be < 1\.0, got 1\.0"):
        finite_float(1, "x", hi=1.0, hi_open=True)
    with pytest.raises(InputError, match=r"must be > 0\.0, got 0\.0"):
        finite_float(0, "x", lo=0.0, lo_open=True)
    assert finite_float(1, "x", hi=1.0) == 1.0 and isinstance(finite_float(1, "x"), float)

