"""``exo-codmp import moore2015``: the real export converts; bad files are one line, exit 2.

Oracles: the export read independently here (numpy's own CSV reader, ``np.interp``,
``np.degrees``), the event file's own columns, the numbers printed in docs/dataset-format.md
and docs/fitting.md (generated before the importer existed, by the former example script),
and the output contract's rules (docs/outputs.md).
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.cli import main
from exo_codmp.dataset import NewTrial, load_dataset, write_dataset
from exo_codmp.output_contract import MANIFEST_NAME

DOCS = Path(__file__).resolve().parents[2] / "docs"
DATA = "UnpertPre_data.csv"
EVENTS = "UnpertPre__event.csv"
REQUIRED = ("time", "LeftKneeFlexionAngle", "RightKneeFlexionAngle", "LeftHipFlexionAngle",
            "RightHipFlexionAngle", "LeftGRF_y", "RightGRF_y")
EVENT_COLS = ("lto", "rto", "lhs", "rhs")


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def one_error_line(err: str, file: str | Path) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"exo-codmp: error: {file}"), lines[0]
    assert "Traceback" not in err
    return lines[0]


# ------------------------------------------------------------------ the real data
@pytest.fixture(scope="module")
def converted(moore2015_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("moore") / "moore"
    assert main(["import", "moore2015", str(moore2015_dir / DATA),
                 str(moore2015_dir / EVENTS), str(out)]) == 0
    return out


def test_the_real_export_converts(converted: Path, moore2015_dir: Path) -> None:
    ds = load_dataset(converted)
    assert (ds.version, ds.kind, ds.thigh_reference) == (1.2, "single-walker", "trunk")
    p1, p2 = ds.participants
    assert (p1.role, p1.tied_leg, p2.role, p2.tied_leg) == ("P1", "L", "P2", "R")
    assert p1.walker == p2.walker == "15"  # one person, said in every entry
    assert (p1.mass_kg, p1.height_cm, p1.age) == (79.4, 183.2, 22)  # SubjectInfo.csv
    raw = ds.read_trial(1, 1)
    t = raw.t_s
    # the uniform grid: 100 Hz from the first recorded stamp, ending at or before the last
    assert t.size == 6000 and t[0] == 0.0
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-9)
    src = np.genfromtxt(moore2015_dir / DATA, delimiter=",", names=True)
    assert t[-1] <= src["time"][-1] < t[-1] + 0.01
    # values: the export's, linearly interpolated, rad -> deg (an independent computation)
    for col, name in (("knee_p1_deg", "LeftKneeFlexionAngle"),
                      ("thigh_p2_deg", "RightHipFlexionAngle")):
        np.testing.assert_allclose(raw.columns[col],
                                   np.degrees(np.interp(t, src["time"], src[name])),
                                   rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(raw.columns["grf_p2_n"],
                               np.interp(t, src["time"], src["RightGRF_y"]), rtol=1e-8)
    # plausible degrees for walking
    k1, k2 = raw.columns["knee_p1_deg"], raw.columns["knee_p2_deg"]
    assert 0 < k1.min() < 5 and 60 < k1.max() < 75
    assert -8 < k2.min() < 0 and 50 < k2.max() < 65
    for role in ("P1", "P2"):
        th = raw.thigh_deg[role]
        assert -30 < th.min() and th.max() < 60 and 15 < np.ptp(th) < 45
    # events: the authors' labels, all of them (whole recording), inside it
    ev = np.genfromtxt(moore2015_dir / EVENTS, delimiter=",", names=True)
    for key, name in (("heel_strikes_p1_s", "lhs"), ("heel_strikes_p2_s", "rhs"),
                      ("toe_offs_p1_s", "lto"), ("toe_offs_p2_s", "rto")):
        want = ev[name][~np.isnan(ev[name])]
        np.testing.assert_array_equal(raw.events[key], want)
        assert t[0] <= raw.events[key].min() and raw.events[key].max() <= t[-1]
    assert raw.events["heel_strikes_p1_s"].size == 44
    assert raw.events["heel_strikes_p2_s"].size == 43
    # processing keeps the grid (same rate, same stamps) and the thigh as written
    pt = ds.process_trial(1, 1)
    assert pt.fs_hz == 100.0
    np.testing.assert_array_equal(pt.t_s, t)
    np.testing.assert_array_equal(pt.thigh_deg["P1"], raw.thigh_deg["P1"])
    # the events sit on the same time axis as the belt forces: the heel strikes detected
    # from the written GRF match the labels once the belts are at speed (t > 5 s)
    for role, key in (("P1", "heel_strikes_p1_s"), ("P2", "heel_strikes_p2_s")):
        lab = raw.events[key][raw.events[key] > 5.0]
        det = pt.heel_strikes_s[role]
        err = np.array([np.min(np.abs(det - x)) for x in lab])
        assert np.median(err) < 0.01 and err.max() < 0.05, (role, err.max())


def test_the_converted_dataset_round_trips(converted: Path, tmp_path: Path) -> None:
    ds = load_dataset(converted)
    raw = ds.read_trial(1, 1)
    again = tmp_path / "again"
    write_dataset(again, name=ds.name, kind=ds.kind, thigh_reference=ds.thigh_reference,
                  participants=[p.to_toml() for p in ds.participants],
                  description="One person walking on a split-belt treadmill (no partner, no "
                              "interaction force): P1 is the left leg, P2 the right leg.",
                  trials=[NewTrial(pair=1, trial=1, file="walk.csv", columns=raw.columns,
                                   events=raw.events, notes=ds.trials[0].notes,
                                   comments=raw.comments)])
    ds2 = load_dataset(again)
    assert ds2.trials == ds.trials and ds2.participants == ds.participants
    assert (again / "walk.csv").read_bytes() == (converted / "walk.csv").read_bytes()


def test_the_documented_import_prints_what_the_doc_shows(
        moore2015_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    doc = (DOCS / "dataset-format.md").read_text(encoding="utf-8")
    block = doc[doc.index("$ exo-codmp import moore2015"):]
    block = block[:block.index("```")].splitlines()
    assert block[-1] == "wrote data/moore"
    rc, out, err = run(["import", "moore2015", str(moore2015_dir / DATA),
                        str(moore2015_dir / EVENTS), str(tmp_path / "data" / "moore")], capsys)
    assert rc == 0 and err == ""
    assert out.splitlines()[:-1] == block[2:-1]
    # --json: the same facts, machine-readable
    rc, out, _ = run(["import", "moore2015", str(moore2015_dir / DATA),
                      str(moore2015_dir / EVENTS), str(tmp_path / "data" / "moore"), "--json"],
                     capsys)
    d = json.loads(out)
    assert (d["samples"], d["fs_hz"], d["events"]["heel_strikes_p1_s"]) == (6000, 100.0, 44)


def _doc_moore_row(method: str) -> list[float]:
    doc = (DOCS / "fitting.md").read_text(encoding="utf-8")
    block = doc[doc.index("<!-- BEGIN generated: moore -->"):
                doc.index("<!-- END generated: moore -->")]
    row = next(ln for ln in block.splitlines() if ln.startswith(f"| `{method}`"))
    cell = row.split("|")[2]  # N = 5 cycles: "c1 / b1, c2 / b2"
    return [float(x) for x in re.findall(r"\d+\.\d+", cell)]


def test_fit_on_the_steady_window_gives_the_documented_figures(
        moore2015_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """docs/fitting.md's real-data figures (improved, 5 cycles: 4.152 / 6.044, 3.115 / 3.820
    deg) were made by the former example script from the export's 5-50 s; the importer with
    that window gives them again."""
    data = tmp_path / "moore"
    rc, _, err = run(["import", "moore2015", str(moore2015_dir / DATA),
                      str(moore2015_dir / EVENTS), str(data), "--start-s", "5", "--end-s",
                      "50"], capsys)
    assert rc == 0, err
    rc, out, err = run(["fit", str(data), "--out", str(tmp_path / "fit"), "--method",
                        "improved", "--no-plots", "--json"], capsys)
    assert rc == 0, err
    r = json.loads(out)["rows"]
    got = [r[0]["rmse_codmp_deg"], r[0]["rmse_baseline_deg"], r[1]["rmse_codmp_deg"],
           r[1]["rmse_baseline_deg"]]
    assert [round(x, 3) for x in got] == _doc_moore_row("improved")
    ev = load_dataset(data).read_trial(1, 1).events
    assert all(5.0 <= v.min() and v.max() <= 50.0 for v in ev.values())
    assert ev["heel_strikes_p1_s"].size == 33


# ------------------------------------------------------------------ small synthetic exports
def moore_like(seed: int = 0, duration_s: float = 5.0) -> tuple[str, str]:
    """A small export of the same layout (irregular ~100 Hz stamps, rad, N) and its events."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * 100)
    t = np.arange(n) * 0.01 + rng.uniform(-0.004, 0.004, n)
    t[0] = 0.0
    stride = 1.2
    ph = (t / stride) % 1.0
    cols = {
        "time": t,
        "LeftKneeFlexionAngle": 0.1 + 0.5 * (1 - np.cos(2 * np.pi * ph)) / 2,
        "RightKneeFlexionAngle": 0.1 + 0.5 * (1 - np.cos(2 * np.pi * ((ph + 0.5) % 1))) / 2,
        "LeftHipFlexionAngle": 0.2 + 0.3 * np.sin(2 * np.pi * ph),
        "RightHipFlexionAngle": 0.2 + 0.3 * np.sin(2 * np.pi * ((ph + 0.5) % 1)),
        "LeftBeltSpeed": np.full(n, 0.8),
        "LeftGRF_y": np.where(ph < 0.6, 750.0, 0.0) + rng.normal(0, 3, n),
        "RightGRF_y": np.where((ph + 0.5) % 1 < 0.6, 750.0, 0.0) + rng.normal(0, 3, n),
    }
    lines = [",".join(cols)] + [",".join(f"{v!r}" for v in row)
                                for row in np.column_stack(list(cols.values())).tolist()]
    hs = np.arange(0.0, duration_s - 0.1, stride) + 0.01
    ev = {"lto": hs + 0.72, "rto": hs + 0.12, "lhs": hs, "rhs": hs + 0.6}
    m = max(v.size for v in ev.values())
    ev = {k: v[v < t[-1]] for k, v in ev.items()}
    erows = [",".join(EVENT_COLS)]
    for i in range(m):
        erows.append(",".join(repr(float(ev[k][i])) if i < ev[k].size else "NaN"
                              for k in EVENT_COLS))
    return "\n".join(lines) + "\n", "\n".join(erows) + "\n"


def _inputs(folder: Path, data: str | None = None, events: str | None = None,
            subject: str | None = "id,age,mass,height\n7,30,70.5,1.75\n") -> tuple[Path, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    d0, e0 = moore_like()
    (folder / "d.csv").write_text(d0 if data is None else data, encoding="utf-8")
    (folder / "e.csv").write_text(e0 if events is None else events, encoding="utf-8")
    if subject is not None:
        (folder / "SubjectInfo.csv").write_text(subject, encoding="utf-8")
    return folder / "d.csv", folder / "e.csv"


def test_a_small_export_converts_and_fits(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    d, e = _inputs(tmp_path / "in")
    out = tmp_path / "out"
    rc, text, err = run(["import", "moore2015", str(d), str(e), str(out), "--fs-hz", "200"],
                        capsys)
    assert rc == 0, err
    ds = load_dataset(out)
    assert ds.participants[0].walker == "7" and ds.participants[0].mass_kg == 70.5
    raw = ds.read_trial(1, 1)
    np.testing.assert_allclose(np.diff(raw.t_s), 0.005, atol=1e-9)
    assert f"-> {raw.t_s.size} samples at 200 Hz" in text
    pt = ds.process_trial(1, 1)
    assert pt.fs_hz == 200.0 and len(pt.cycles["P1"]) >= 2
    rc, _, err = run(["fit", str(out), "--out", str(tmp_path / "fit"), "--no-plots",
                      "--method", "improved", "--cycles", "1"], capsys)
    assert rc == 0, err


def test_mass_and_height_come_from_the_options_or_subject_info(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    d, e = _inputs(tmp_path / "a", subject=None)
    rc, _, err = run(["import", "moore2015", str(d), str(e), str(tmp_path / "o1")], capsys)
    assert rc == 2
    line = one_error_line(err, tmp_path / "a" / "SubjectInfo.csv")
    assert "not found beside d.csv: give --mass-kg" in line
    assert not (tmp_path / "o1").exists()
    rc, _, err = run(["import", "moore2015", str(d), str(e), str(tmp_path / "o1"),
                      "--mass-kg", "61", "--height-m", "1.6"], capsys)
    assert rc == 0, err
    p = load_dataset(tmp_path / "o1").participants[0]
    assert (p.mass_kg, p.height_cm, p.walker, p.age) == (61.0, 160.0, "d", None)
    # the options win over SubjectInfo.csv; a partial SubjectInfo needs the missing one
    d, e = _inputs(tmp_path / "b", subject="id,mass\n3,80\n")
    rc, _, err = run(["import", "moore2015", str(d), str(e), str(tmp_path / "o2")], capsys)
    assert rc == 2 and "has no height column: give --height-m" in one_error_line(
        err, tmp_path / "b" / "SubjectInfo.csv")
    rc, _, err = run(["import", "moore2015", str(d), str(e), str(tmp_path / "o2"),
                      "--height-m", "1.9", "--mass-kg", "90"], capsys)
    assert rc == 0, err
    p = load_dataset(tmp_path / "o2").participants[1]
    assert (p.mass_kg, p.height_cm, p.walker) == (90.0, 190.0, "3")
    rc, _, err = run(["import", "moore2015", str(d), str(e), str(tmp_path / "o3"),
                      "--height-m", "19", "--mass-kg", "90"], capsys)
    assert rc == 2 and "--height-m" in err and "0.5-2.5 m" in err
    _inputs(tmp_path / "c", subject="id,age,mass,height\n1,20,900,1.8\n")
    rc, _, err = run(["import", "moore2015", str(tmp_path / "c" / "d.csv"),
                      str(tmp_path / "c" / "e.csv"), str(tmp_path / "o4")], capsys)
    assert rc == 2
    assert "SubjectInfo.csv:2: column 'mass'" in one_error_line(err, tmp_path / "c")


def test_a_window_keeps_the_events_inside_it(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    d, e = _inputs(tmp_path / "in")
    rc, out, err = run(["import", "moore2015", str(d), str(e), str(tmp_path / "o"),
                        "--start-s", "1.0", "--end-s", "3.5", "--json"], capsys)
    assert rc == 0, err
    raw = load_dataset(tmp_path / "o").read_trial(1, 1)
    assert 1.0 <= raw.t_s[0] < 1.01 and raw.t_s[-1] <= 3.5
    doc = json.loads(out)
    for k, v in raw.events.items():
        assert v.size == doc["events"][k] and doc["events"][k] < doc["events_in_file"][k]
        assert ((v >= raw.t_s[0]) & (v <= raw.t_s[-1])).all()
    for argv, words in ((["--start-s", "3", "--end-s", "2"], "--end-s"),
                        (["--start-s", "30"], "at least 2"),
                        (["--fs-hz", "5"], "20-1000 Hz")):
        rc, _, err = run(["import", "moore2015", str(d), str(e), str(tmp_path / "x"), *argv],
                         capsys)
        assert rc == 2 and len(err.splitlines()) == 1 and words in err, err
    assert not (tmp_path / "x").exists()


# ------------------------------------------------------------------ the output contract
def test_output_contract_of_import(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    d, e = _inputs(tmp_path / "in")
    argv = ["import", "moore2015", str(d), str(e)]
    out = tmp_path / "out"
    # absent, then our own earlier output: replaced
    assert run([*argv, str(out)], capsys)[0] == 0
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    assert manifest["command"] == "import moore2015"
    assert run([*argv, str(out)], capsys)[0] == 0
    assert not list(tmp_path.glob("out.bak-*"))
    # an empty folder is fine
    (tmp_path / "empty").mkdir()
    assert run([*argv, str(tmp_path / "empty")], capsys)[0] == 0
    # a folder of the user's: refused, untouched; --force moves it aside
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    rc, _, err = run([*argv, str(mine)], capsys)
    assert rc == 2 and "refusing to replace it" in one_error_line(err, mine)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    rc, _, err = run([*argv, str(mine), "--force"], capsys)
    assert rc == 0 and "moved the existing" in err
    (backup,) = tmp_path.glob("mine.bak-*")
    assert (backup / "notes.txt").read_text() == "keep me"
    assert (mine / "dataset.toml").is_file()
    # another writer's dataset is not ours either
    other = tmp_path / "other"
    write_dataset(other, name="o", participants=load_dataset(out).participants,
                  kind="single-walker", trials=[])
    rc, _, err = run([*argv, str(other)], capsys)
    assert rc == 2 and "another command ('write_dataset')" in one_error_line(err, other)
    # never the input's folder, inside it or holding it, --force or not
    for dest in (tmp_path / "in", tmp_path / "in" / "ds", tmp_path):
        for force in ([], ["--force"]):
            rc, _, err = run([*argv, str(dest), *force], capsys)
            assert rc == 2, (dest, force)
            assert "input" in one_error_line(err, dest)
    assert sorted(p.name for p in (tmp_path / "in").iterdir()) == [
        "SubjectInfo.csv", "d.csv", "e.csv"]
    # relative paths from inside the data folder: OUT there is inside the input
    monkeypatch.chdir(tmp_path / "in")
    rc, _, err = run(["import", "moore2015", "d.csv", "e.csv", "ds"], capsys)
    assert rc == 2 and "is inside the input" in one_error_line(err, "ds")
    assert run(["import", "moore2015", "d.csv", "e.csv", "../rel"], capsys)[0] == 0


# ------------------------------------------------------------------ bad files: one line
def test_missing_and_unreadable_inputs(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    d, e = _inputs(tmp_path / "in")
    for argv, file, words in (
        ([str(tmp_path / "nope.csv"), str(e)], tmp_path / "nope.csv", "file not found"),
        ([str(d), str(tmp_path / "in")], tmp_path / "in", "not a regular file"),
    ):
        rc, _, err = run(["import", "moore2015", *argv, str(tmp_path / "o")], capsys)
        assert rc == 2 and words in one_error_line(err, file)
    (tmp_path / "in" / "d.csv").write_bytes(b"\xff\xfe\x00garbage")
    rc, _, err = run(["import", "moore2015", str(d), str(e), str(tmp_path / "o")], capsys)
    assert rc == 2
    one_error_line(err, d)
    assert not (tmp_path / "o").exists()


def _mutate_data(text: str, kind: str, r: int, c: int, token: str) -> tuple[str, int, str]:
    """An always-invalid edit of the export: (text, expected line, expected column)."""
    lines = text.splitlines()
    header = lines[0].split(",")
    col = REQUIRED[c % len(REQUIRED)]
    j = header.index(col)
    row = 1 + r % (len(lines) - 2) + 1  # a data row, never the first (time order needs one)
    cells = lines[row - 1].split(",")
    if kind == "drop_column":
        lines = [",".join(x for i, x in enumerate(ln.split(",")) if i != j) for ln in lines]
        return "\n".join(lines) + "\n", 1, col
    if kind == "bad_cell":
        cells[j] = token
    elif kind == "time_back":
        cells[0] = lines[row - 2].split(",")[0]
        col = "time"
    elif kind == "degrees":
        col = REQUIRED[1 + c % 4]
        cells[header.index(col)] = "57.3"
    elif kind == "ragged":
        cells = cells[:-1]
        col = ""
    lines[row - 1] = ",".join(cells)
    return "\n".join(lines) + "\n", row, col


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(["drop_column", "bad_cell", "time_back", "degrees", "ragged"]),
       r=st.integers(0, 10**6), c=st.integers(0, 100),
       token=st.sampled_from(["abc", "inf", "-inf", "1e999", "1.2.3", "\uff15", "0x1F", "--1",
                              "1,", "nan nan"]))
def test_fuzzed_bad_exports_are_one_line_naming_line_and_column(
        kind: str, r: int, c: int, token: str) -> None:
    import contextlib
    import io

    data, _ = moore_like(seed=1, duration_s=1.0)
    bad, line, col = _mutate_data(data, kind, r, c, token)
    with tempfile.TemporaryDirectory() as tmp:
        d, e = _inputs(Path(tmp) / "in", data=bad, events="lto,rto,lhs,rhs\nNaN,NaN,NaN,NaN\n")
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(["import", "moore2015", str(d), str(e), str(Path(tmp) / "o")])
        assert rc == 2, err.getvalue()
        msg = one_error_line(err.getvalue(), d)
        assert msg.startswith(f"exo-codmp: error: {d}:{line}"), msg
        if col and token != "1,":
            assert f"column '{col}'" in msg, msg
        assert not (Path(tmp) / "o").exists()


def _mutate_events(text: str, kind: str, r: int, c: int, token: str) -> tuple[str, int, str]:
    lines = text.splitlines()
    header = lines[0].split(",")
    j = c % len(header)
    col = header[j]
    # the lines (1-based) where this column holds a time, the first data row left out
    timed = [i + 1 for i, ln in enumerate(lines) if i >= 2 and ln.split(",")[j] != "NaN"]
    row = timed[-1] if kind == "outside" else timed[r % len(timed)]
    cells = lines[row - 1].split(",")
    if kind == "drop_column":
        lines = [",".join(x for i, x in enumerate(ln.split(",")) if i != j) for ln in lines]
        return "\n".join(lines) + "\n", 1, col
    if kind == "bad_cell":
        cells[j] = token
    elif kind == "not_increasing":
        cells[j] = lines[row - 2].split(",")[j]
    elif kind == "after_padding":
        prev = lines[row - 2].split(",")
        prev[j] = "NaN"
        lines[row - 2] = ",".join(prev)
    elif kind == "outside":
        cells[j] = "1000.0"
    lines[row - 1] = ",".join(cells)
    return "\n".join(lines) + "\n", row, col


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(["drop_column", "bad_cell", "not_increasing", "after_padding",
                             "outside"]),
       r=st.integers(0, 10**6), c=st.integers(0, 100),
       token=st.sampled_from(["abc", "inf", "1e999", "1.2.3", "\uff13", "0x1F", "TRUE"]))
def test_fuzzed_bad_event_files_are_one_line_naming_line_and_column(
        kind: str, r: int, c: int, token: str) -> None:
    import contextlib
    import io

    data, events = moore_like(seed=2, duration_s=5.0)
    bad, line, col = _mutate_events(events, kind, r, c, token)
    with tempfile.TemporaryDirectory() as tmp:
        d, e = _inputs(Path(tmp) / "in", data=data, events=bad)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(["import", "moore2015", str(d), str(e), str(Path(tmp) / "o")])
        assert rc == 2, err.getvalue()
        msg = one_error_line(err.getvalue(), e)
        if kind == "after_padding":  # named at the first time after the padding
            assert f":{line}: column '{col}'" in msg and "padding" in msg, msg
        else:
            assert msg.startswith(f"exo-codmp: error: {e}:{line}: column '{col}'"), msg
        assert not (Path(tmp) / "o").exists()


@settings(max_examples=40, deadline=None)
@given(st.binary(max_size=300))
def test_any_bytes_as_the_event_file_are_success_or_one_line(blob: bytes) -> None:
    import contextlib
    import io

    data, _ = moore_like(seed=3, duration_s=1.0)
    with tempfile.TemporaryDirectory() as tmp:
        d, e = _inputs(Path(tmp) / "in", data=data)
        e.write_bytes(b"lto,rto,lhs,rhs\n" + blob if blob[:1] != b"#" else blob)
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main(["import", "moore2015", str(d), str(e), str(Path(tmp) / "o")])
        if rc == 0:
            assert load_dataset(Path(tmp) / "o").read_trial(1, 1).events is not None
        else:
            assert rc == 2, err.getvalue()
            one_error_line(err.getvalue(), e)
            assert not (Path(tmp) / "o").exists()


def test_the_command_leaves_no_temporary_when_refused(tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    d, e = _inputs(tmp_path / "in", events="lto,rto,lhs,rhs\n1,2,3\n")
    rc, _, err = run(["import", "moore2015", str(d), str(e), str(tmp_path / "out")], capsys)
    assert rc == 2 and "expected 4 comma-separated fields, found 3" in one_error_line(err, e)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]
    shutil.rmtree(tmp_path / "in")
