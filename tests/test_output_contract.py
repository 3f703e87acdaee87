"""The output contract (``docs/outputs.md``), tried on every command that writes a folder or a
file: against the input dataset, a folder with a user's file, ``.``, ``..``, a plain file of
that name, a read-only parent and a full disk; reruns onto a command's own output and
``--force``. In each case the user's bytes survive byte for byte, nothing partial or hidden is
left, and the command says so in one line with the documented exit status.

Commands run in-process through ``exo_codmp.cli.main`` (fast); the read-only and full file
systems are real (a read-only bind mount and a 64 KiB tmpfs inside ``unshare -m``) in one
subprocess, and also simulated in-process by an ``OSError`` at the contract's boundary.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path

import pytest

from exo_codmp.cli import main
from exo_codmp.cli.exit_codes import ExitCode
from exo_codmp.output_contract import (
    MANIFEST_NAME,
    OutputRefused,
    claim_output,
    output_dir,
    output_file,
)
from sim_bench.synth import SynthConfig, write_synth

REPO = Path(__file__).resolve().parents[1]

# ------------------------------------------------------------------------------ fixtures


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The inputs every case uses: a synthetic dataset, a rig and a runtime config, a CAN log."""
    root = tmp_path_factory.mktemp("contract")
    ds = root / "ds"
    write_synth(ds, SynthConfig(pairs=1, trials=1, seed=3, duration_s=6.0))
    rig = root / "rig.toml"
    rig.write_text(textwrap.dedent("""
        [bus]
        interface = "virtual"
        channel = "contract_rig_nobody"
        [[participants]]
        id = "A"
        pair = 1
        role = "P1"
        tied_leg = "R"
        [[participants]]
        id = "B"
        pair = 1
        role = "P2"
        tied_leg = "L"
    """))
    from sim_bench.bench_config import default_model_path

    exo = root / "exo.toml"
    exo.write_text(textwrap.dedent(f"""
        rate_hz = 1000.0
        realtime = false
        [bus]
        interface = "virtual"
        channel = "contract_run_nobody"
        [actuator]
        firmware_timeout_s = 0.025
        [reference]
        generator = "codmp"
        model = "{default_model_path()}"
        [controller]
        solver = "closed_form"
        [enable]
        reply_timeout_s = 0.02
        attempts = 1
    """))
    log = root / "traffic.asc"
    # 0.2 s is too short for the real-time factor target: a check may fail (exit 5), but the
    # bench ran and wrote its log
    rc = main(["bench", "nominal", "--duration", "0.2", "--can-log", str(log)])
    assert rc in (ExitCode.OK, ExitCode.CHECK_FAILED) and log.is_file()
    return {"root": root, "ds": ds, "rig": rig, "exo": exo, "log": log}


def _record(out: str, w: dict[str, Path], *, trial: int) -> list[str]:
    return ["record", "--config", str(w["rig"]), "--out", out, "--pair", "1", "--trial",
            str(trial), "--timeout", "0.05"]


#: command name -> (kind of output, argv given the output path and the world)
Argv = Callable[[str, dict[str, Path]], list[str]]
COMMANDS: dict[str, tuple[str, Argv]] = {
    "fit --out": ("dir", lambda o, w: ["fit", str(w["ds"]), "--out", o, "--no-plots",
                                       "--cycles", "2"]),
    "sweep --out": ("file", lambda o, w: ["sweep", str(w["ds"]), "--Q", "0.9", "--L", "0.5",
                                          "--c", "0.3", "--cycles", "2", "--quiet",
                                          "--out", o]),
    "synth": ("dir", lambda o, w: ["synth", o, "--pairs", "1", "--trials", "1",
                                   "--duration", "4"]),
    "demo": ("dir", lambda o, w: ["demo", "--out", o, "--duration", "0.5", "--pairs", "1",
                                  "--trials", "2"]),
    "record --out": ("dataset", lambda o, w: _record(o, w, trial=1)),
    "bench --record": ("dir", lambda o, w: ["bench", "nominal", "--duration", "0.2",
                                            "--record", o]),
    "bench --can-log": ("file", lambda o, w: ["bench", "nominal", "--duration", "0.2",
                                              "--can-log", o]),
    "run --record": ("dir", lambda o, w: ["run", "--config", str(w["exo"]), "--duration",
                                          "0.2", "--record", o]),
    "can decode --out": ("file", lambda o, w: ["can", "decode", str(w["log"]), "--profile",
                                               "ak80-9_mit_v2", "--out", o]),
    "model urdf --out": ("file", lambda o, w: ["model", "urdf", "--exo-only", "--thigh-length",
                                               "0.43", "--link-mass", "1.2", "--link-com",
                                               "0.15", "--link-inertia", "0.012", "--out", o]),
}
#: Written in place as they record (a crash keeps what was recorded, docs/dataset-format.md).
STREAMED = {"bench --record", "run --record"}
CHEAP = ["fit --out", "sweep --out", "synth", "record --out", "bench --record",
         "bench --can-log", "run --record", "can decode --out",
         "model urdf --out"]  # demo: see the slow tests


def _name(cmd: str, base: str = "out") -> str:
    """An output name the command accepts (the CAN logger picks its format by suffix)."""
    return f"{base}.asc" if cmd == "bench --can-log" else (
        f"{base}.csv" if COMMANDS[cmd][0] == "file" else base)


def snapshot(root: Path) -> dict[str, bytes | str]:
    """Every entry under ``root`` (hidden ones included): bytes of files, targets of links."""
    out: dict[str, bytes | str] = {}
    for p in sorted(root.rglob("*")):
        rel = p.relative_to(root).as_posix()
        if p.is_symlink():
            out[rel] = "-> " + os.readlink(p)
        elif p.is_file():
            out[rel] = p.read_bytes()
        elif p.is_dir():
            out[rel] = "<dir>"
    return out


def run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    rc = main(argv)
    return rc, capsys.readouterr().err


def assert_one_line_refusal(rc: int, err: str, path: str) -> None:
    assert rc == 2, err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert path in lines[0], lines[0]


# ------------------------------------------------------------------------ the refusals
def _user_folder(at: Path) -> Path:
    at.mkdir(parents=True)
    (at / "NOTES.txt").write_bytes(b"the user's notes \x00\xff\n")
    return at


def _recorded_dataset(at: Path, src: Path) -> Path:
    """A dataset as a lab has it: recorded elsewhere (no manifest), plus the user's notes."""
    shutil.copytree(src, at)
    (at / MANIFEST_NAME).unlink()
    (at / "NOTES.txt").write_text("trial 1: P2 tripped at 4 s\n")
    return at


CASES = ["input dataset", "user's file", ".", "..", "plain file"]


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("cmd", [*CHEAP, "demo"])
def test_refused_in_one_line_and_nothing_touched(
    cmd: str, case: str, world: dict[str, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    kind, argv = COMMANDS[cmd]
    area = tmp_path / "area"
    area.mkdir()
    if case == "input dataset":
        if cmd in ("fit --out", "sweep --out"):
            out = str(world["ds"])  # the very dataset it reads: refused even with --force
        else:  # a recorded dataset where the command's output would go
            out = str(_recorded_dataset(area / "study", world["ds"]))
    elif case == "user's file":
        out = str(_user_folder(area / _name(cmd)))
    elif case == ".":
        monkeypatch.chdir(_user_folder(area / "here"))
        out = "."
    elif case == "..":
        here = _user_folder(area / "up") / "down"
        here.mkdir()
        monkeypatch.chdir(here)
        out = ".."
    else:
        (area / _name(cmd)).write_bytes(b"a user's file, not a folder\n")
        out = str(area / _name(cmd))
    before, ds_before = snapshot(area), snapshot(world["ds"])
    if cmd == "record --out" and case == "input dataset":
        rc, err = run_cli(_record(out, world, trial=2), capsys)  # a new trial of that dataset
    else:
        rc, err = run_cli(argv(out, world), capsys)
    if cmd == "record --out" and case == "input dataset":
        # documented: record appends a trial to a dataset; nobody answers, nothing written
        assert rc not in (0, 2), err
        assert "nothing written" in err
    else:
        assert_one_line_refusal(rc, err, out)
        if case in ("input dataset", ".", "..") and cmd in ("fit --out", "sweep --out"):
            assert "even with --force" in err
        elif case in (".", "..") and kind != "file":
            assert "even with --force" in err
        else:
            assert "--force" in err and "new path" in err
    assert snapshot(area) == before  # byte for byte, and nothing new beside it
    assert snapshot(world["ds"]) == ds_before


@pytest.mark.parametrize("out", [".", "..", "DS", "DS/..", "DS/sub", "DS/dataset.toml"])
def test_fit_and_sweep_never_write_over_or_into_their_dataset_even_forced(
    out: str, world: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # issue 13: `fit DS --out .` and `fit DS --out DS/..` were EBUSY tracebacks
    top = tmp_path / "top"
    ds = top / "DS"
    shutil.copytree(world["ds"], ds)
    (top / "link").symlink_to("DS")  # the dataset reached through a symbolic link
    monkeypatch.chdir(top)
    before = snapshot(tmp_path)
    for argv in (["fit", out.replace("DS", "link", 1) if out != "DS" else "link", "--out", out,
                  "--force"],
                 ["sweep", "DS", "--Q", "0.9", "--L", "0.5", "--c", "0.3", "--out", out,
                  "--force"]):
        rc, err = run_cli(argv, capsys)
        assert_one_line_refusal(rc, err, out)
        assert "even with --force" in err
    assert snapshot(tmp_path) == before


# ----------------------------------------------------------- rerun, --force, changed output
@pytest.mark.parametrize("cmd", CHEAP)
def test_rerun_replaces_own_output_and_force_moves_a_users_aside(
    cmd: str, world: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    kind, argv = COMMANDS[cmd]
    out = tmp_path / _name(cmd)
    # bench/run: a 0.2 s run may fail a check (5) or end with a fault (4) but did write
    ok = ({ExitCode.OK, ExitCode.FAULT_LATCHED, ExitCode.CHECK_FAILED}
          if cmd.startswith(("bench", "run")) else {ExitCode.OK})
    if cmd == "record --out":
        ok = {rc for rc in range(1, 256) if rc != 2}  # nobody answers: nothing recorded
    rc, err = run_cli(argv(str(out), world), capsys)
    assert rc in ok, err
    first = snapshot(tmp_path)
    # the same command onto its own output: no --force needed, nothing moved aside
    rc, err = run_cli(argv(str(out), world), capsys)
    assert rc in ok, err
    assert "moved" not in err
    assert sorted(snapshot(tmp_path)) == sorted(first)  # same names, no backup, no leftovers
    if kind == "dataset":
        return  # record never replaces: see test_record_appends_and_never_rewrites
    # a user's file appears in (or, for a file, the file is edited): refused, then --force
    if kind == "dir":
        (out / "NOTES.txt").write_text("mine")
    else:
        out.write_bytes(b"edited by hand\n")
    before = snapshot(tmp_path)
    rc, err = run_cli(argv(str(out), world), capsys)
    assert_one_line_refusal(rc, err, str(out))
    assert snapshot(tmp_path) == before
    rc, err = run_cli([*argv(str(out), world), "--force"], capsys)
    assert rc in ok, err
    backups = [p for p in tmp_path.iterdir() if p.name.startswith(out.name + ".bak-")]
    assert len(backups) == 1, sorted(p.name for p in tmp_path.iterdir())
    assert f"moved the existing {out} aside to {backups[0]}" in err
    saved = backups[0] / "NOTES.txt" if kind == "dir" else backups[0]
    assert saved.read_bytes() == (b"mine" if kind == "dir" else b"edited by hand\n")
    hidden = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert all(h.endswith(".exo-codmp-manifest.json") for h in hidden), hidden


def test_output_of_another_command_is_refused(world: dict[str, Path], tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "o"
    assert main(COMMANDS["fit --out"][1](str(out), world)) == 0
    before = snapshot(tmp_path)
    rc, err = run_cli(COMMANDS["synth"][1](str(out), world), capsys)
    assert_one_line_refusal(rc, err, str(out))
    assert "another command ('fit')" in err
    assert snapshot(tmp_path) == before


def test_manifest_names_the_command_version_time_and_files(world: dict[str, Path],
                                                           tmp_path: Path) -> None:
    from exo_codmp import __version__

    out = tmp_path / "o"
    assert main(COMMANDS["fit --out"][1](str(out), world)) == 0
    doc = json.loads((out / MANIFEST_NAME).read_text())
    assert doc["command"] == "fit" and doc["exo_codmp_version"] == __version__
    assert doc["written_utc"].endswith("Z")
    on_disk = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert sorted(doc["files"]) == [n for n in on_disk if n != MANIFEST_NAME]
    import hashlib

    for rel, entry in doc["files"].items():
        data = (out / rel).read_bytes()
        assert entry == {"size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    # an edited output is no longer "ours": refused
    (out / "rmse.csv").write_text("pair,trial\n")
    with pytest.raises(OutputRefused, match="changed since"):
        claim_output(out, command="fit")


def test_record_refuses_a_folder_that_is_not_a_dataset_and_keeps_the_file(
    world: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    # issue 13: with no rig answering, record deleted the user's file in that folder
    folder = _user_folder(tmp_path / "results")
    before = snapshot(tmp_path)
    rc, err = run_cli(COMMANDS["record --out"][1](str(folder), world), capsys)
    assert_one_line_refusal(rc, err, str(folder))
    assert "neither empty nor a dataset" in err
    assert snapshot(tmp_path) == before


def test_record_appends_and_never_rewrites_earlier_trials(
    world: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:
    from exo_codmp.dataset import NewTrial, append_trial, load_dataset

    ds = _recorded_dataset(tmp_path / "study", world["ds"])
    before = snapshot(ds)
    rc, err = run_cli(_record(str(ds), world, trial=2), capsys)
    assert rc not in (0, 2) and "nothing written" in err
    assert snapshot(ds) == before
    # what record does once samples arrived: one more trial, earlier bytes untouched
    first = load_dataset(ds).read_trial(1, 1)
    append_trial(ds, NewTrial(pair=1, trial=2, columns=dict(first.columns),
                              yaw0_deg=first.yaw0_deg))
    after = snapshot(ds)
    for name, data in before.items():
        if name != "dataset.toml":
            assert after[name] == data, name
    assert [t.trial for t in load_dataset(ds).trials] == [1, 2]


# --------------------------------------------------- write failures (simulated in-process)
FAILURES = {
    "read-only parent": errno.EROFS,
    "permission": errno.EACCES,
    "full disk": errno.ENOSPC,
}


@pytest.mark.parametrize("failure", list(FAILURES))
@pytest.mark.parametrize("cmd", ["fit --out", "sweep --out", "synth", "bench --record",
                                 "bench --can-log", "can decode --out", "record --out",
                                 "run --record", "demo"])
def test_write_failure_leaves_nothing_and_says_so(
    cmd: str, failure: str, world: dict[str, Path], tmp_path: Path,
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The OSError is raised where the contract creates its temporary (read-only, no
    permission) or writes its manifest, after the command's files (full disk): the
    command's partial output exists at that moment and must vanish."""
    import exo_codmp.output_contract as oc

    _, argv = COMMANDS[cmd]
    area = tmp_path / "area"
    area.mkdir()
    (area / "keep.txt").write_text("a user's file beside the output")
    out = area / "sub" / _name(cmd)  # the parent "sub" is created by the command
    code = FAILURES[failure]

    def boom(*a: object, **k: object) -> None:
        raise OSError(code, os.strerror(code))

    if code == errno.ENOSPC:
        monkeypatch.setattr(oc, "_write_fsync", boom)
    else:
        monkeypatch.setattr(oc, "_mkdtemp", boom)
        monkeypatch.setattr(oc, "_mkstemp", boom)
    before = snapshot(area)
    rc, err = run_cli(argv(str(out), world), capsys)
    assert "Traceback" not in err
    last = [ln for ln in err.splitlines() if ln.strip()][-1]
    assert str(out) in last and os.strerror(code) in last, err
    assert rc == (1 if code == errno.ENOSPC else 2), err
    if cmd in STREAMED:
        # written in place while it ran (so that a crash keeps it): the failure, met when
        # the manifest is written after the clean stop, keeps the complete recording
        from exo_codmp.dataset import load_dataset

        after = snapshot(area)
        assert after["keep.txt"] == before["keep.txt"]
        assert "is complete and kept" in last
        assert load_dataset(out).trial_entry(1, 1).status == "complete"
        assert not any(Path(k).name.startswith(".") for k in after)  # no hidden temporary
    else:
        assert snapshot(area) == before  # no partial output, no hidden temporary, no "sub"


def test_failed_replacement_keeps_the_previous_output(
    world: dict[str, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import exo_codmp.output_contract as oc

    out = tmp_path / "o"
    assert main(COMMANDS["synth"][1](str(out), world)) == 0
    (tmp_path / "mine").write_text("x")
    before = snapshot(tmp_path)

    def boom(*a: object, **k: object) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(oc, "_write_fsync", boom)
    rc, err = run_cli(COMMANDS["synth"][1](str(out), world), capsys)
    assert rc == 1 and err.strip().splitlines()[-1].count(str(out)) == 1
    assert snapshot(tmp_path) == before


def test_library_writers_follow_the_contract(tmp_path: Path) -> None:
    """``write_dataset``/``write_synth``/``write_session`` called from Python: a folder with
    a user's file is refused, not replaced."""
    from exo_codmp.dataset import write_dataset

    folder = _user_folder(tmp_path / "d")
    before = snapshot(tmp_path)
    with pytest.raises(OutputRefused, match="did not write"):
        write_dataset(folder, name="x", participants=[], trials=[])
    with pytest.raises(OutputRefused):
        write_synth(folder, SynthConfig(pairs=1, trials=1, duration_s=4.0))
    with pytest.raises(OutputRefused), output_dir(folder, command="t"):
        pass  # pragma: no cover
    assert snapshot(tmp_path) == before


# ---------------------------------------------- real read-only and full file systems
_CHILD = r"""
import contextlib, io, json, os, subprocess, sys
from pathlib import Path
from exo_codmp.cli import main

root = Path(sys.argv[1]); ds = sys.argv[2]
commands = {  # name -> (argv, bytes left free on the full disk)
    "fit": (["fit", ds, "--out", "{}", "--cycles", "2"], 8192),
    "synth": (["synth", "{}", "--pairs", "1", "--trials", "1", "--duration", "4"], 8192),
    "sweep": (["sweep", ds, "--Q", "0.9", "--L", "0.5", "--c", "0.3", "--cycles", "2",
               "--quiet", "--out", "{}"], 0),
    "bench --record": (["bench", "nominal", "--duration", "0.2", "--record", "{}"], 8192),
    "bench --can-log": (["bench", "nominal", "--duration", "0.2", "--can-log", "{}"], 8192),
}
ro = root / "ro"
ro.mkdir()
(ro / "keep.txt").write_text("a user's file on a read-only file system")
subprocess.run(["mount", "--bind", str(ro), str(ro)], check=True)
subprocess.run(["mount", "-o", "remount,bind,ro", str(ro)], check=True)
results = {}
for i, (name, (argv, left)) in enumerate(commands.items()):
    full = root / f"full{i}"  # a 64 KiB file system of its own, a user's file filling it
    full.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(full)], check=True)
    st = os.statvfs(full)
    (full / "filler.bin").write_bytes(b"u" * (st.f_bavail * st.f_frsize - left))
    for where, user_file in ((full, full / "filler.bin"), (ro, ro / "keep.txt")):
        out = str(where / ("out.asc" if "can-log" in name else "out"))
        err = io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
            rc = main([a.replace("{}", out) for a in argv])
        results[f"{'full' if where == full else 'ro'} {name}"] = {
            "rc": rc, "err": err.getvalue(), "out": out, "listing": sorted(os.listdir(where)),
            "user_bytes": user_file.read_bytes().decode("latin-1")}
print(json.dumps(results))
"""


def _unshare_mount_works() -> bool:
    if shutil.which("unshare") is None:
        return False
    proc = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs none /mnt"],
                          capture_output=True, check=False)
    return proc.returncode == 0


@pytest.mark.slow
def test_real_read_only_and_full_file_systems(world: dict[str, Path], tmp_path: Path) -> None:
    if not _unshare_mount_works():
        pytest.skip("no mount namespace here (unshare -m)")
    script = tmp_path / "child.py"
    script.write_text(_CHILD)
    root = tmp_path / "mnt"
    root.mkdir()
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    proc = subprocess.run(["unshare", "-m", "--propagation", "private", sys.executable,
                           str(script), str(root), str(world["ds"])],
                          capture_output=True, text=True, env=env, timeout=300, check=False)
    assert proc.returncode == 0, proc.stderr
    results = json.loads(proc.stdout)
    assert len(results) == 10
    for case, r in results.items():
        where = case.split()[0]
        lines = [ln for ln in r["err"].splitlines() if ln.strip()]
        assert "Traceback" not in r["err"], (case, r["err"])
        assert r["out"] in lines[-1], (case, lines)
        if where == "full":
            assert r["rc"] == 1 and "No space left on device" in lines[-1], (case, lines)
            assert r["listing"] == ["filler.bin"], (case, r["listing"])
            assert set(r["user_bytes"]) == {"u"} and len(r["user_bytes"]) > 30_000
        else:
            assert r["rc"] == 2 and "Read-only file system" in lines[-1], (case, lines)
            assert r["listing"] == ["keep.txt"], (case, r["listing"])
            assert r["user_bytes"] == "a user's file on a read-only file system"


# ------------------------------------------------------------------------- subprocess
@pytest.mark.slow
def test_demo_as_a_user_runs_it(tmp_path: Path) -> None:
    """``exo-codmp demo`` in a fresh folder; its report is its own (a rerun would replace
    it); a file the user adds makes it refused; --force moves it aside."""
    env = dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")
    base = [sys.executable, "-m", "exo_codmp", "demo", "--duration", "0.5", "--pairs", "1",
            "--trials", "2"]

    def demo(*extra: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run([*base, *extra], cwd=tmp_path, capture_output=True, text=True,
                              env=env, timeout=300, check=False)

    # a 0.5 s bench may miss its tracking check (exit 5): this test is about the report folder
    written = (ExitCode.OK, ExitCode.CHECK_FAILED)
    p = demo()
    assert p.returncode in written, p.stderr
    report = tmp_path / "exo-codmp-demo"
    assert sorted(q.name for q in tmp_path.iterdir()) == ["exo-codmp-demo"]
    assert claim_output(report, command="demo").state == "ours"  # what a rerun checks
    (report / "my-notes.md").write_text("keep me")
    p = demo()
    assert p.returncode == 2 and p.stderr.count("\n") == 1 and "exo-codmp-demo" in p.stderr
    p = demo("--force")
    assert p.returncode in written, p.stderr
    backups = [q for q in tmp_path.iterdir() if q.name.startswith("exo-codmp-demo.bak-")]
    assert len(backups) == 1 and (backups[0] / "my-notes.md").read_text() == "keep me"
    assert str(backups[0].name) in p.stderr
    assert sorted(q.name for q in tmp_path.iterdir()) == sorted(
        ["exo-codmp-demo", backups[0].name])


def test_record_force_moves_a_users_folder_aside(world: dict[str, Path], tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    folder = _user_folder(tmp_path / "results")
    rc, err = run_cli([*_record(str(folder), world, trial=1), "--force"], capsys)
    assert rc not in (0, 2), err  # nobody answers
    (backup,) = [p for p in tmp_path.iterdir() if p.name.startswith("results.bak-")]
    assert (backup / "NOTES.txt").read_bytes() == b"the user's notes \x00\xff\n"
    assert f"aside to {backup}" in err
    assert (folder / "dataset.toml").is_file()  # the new (empty) dataset


# ------------------------------------------------------------------- the library itself
def test_make_room_removes_only_listed_files_and_backs_up_the_rest(tmp_path: Path) -> None:
    out = tmp_path / "o"
    with output_dir(out, command="t") as tmp:
        (tmp / "a.txt").write_text("a")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.txt").write_text("b")
    claim = claim_output(out, command="t")
    assert claim.state == "ours"
    assert claim.make_room() is None and not out.exists()
    _user_folder(out)
    with pytest.raises(OutputRefused):
        claim_output(out, command="t")
    backup = claim_output(out, command="t", force=True).make_room()
    assert backup is not None and (backup / "NOTES.txt").is_file() and not out.exists()


def test_backups_never_collide(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _user_folder(tmp_path / "o")
    for i in range(3):  # within one second: the same time stamp, -1 and -2 appended
        (tmp_path / "o" / f"mine{i}").write_text("user")
        with output_dir(claim_output(tmp_path / "o", command="t", force=True)) as tmp:
            (tmp / "x").write_text(str(i))
    backups = sorted(p.name for p in tmp_path.iterdir() if ".bak-" in p.name)
    assert len(backups) == 3 and len(set(backups)) == 3
    assert capsys.readouterr().err.count("moved the existing") == 3


def test_a_symbolic_link_is_not_an_output_to_follow(tmp_path: Path) -> None:
    target = _user_folder(tmp_path / "real")
    (tmp_path / "link").symlink_to(target)
    (tmp_path / "flink").symlink_to(target / "NOTES.txt")
    with pytest.raises(OutputRefused, match="symbolic link"):
        claim_output(tmp_path / "link", command="t")
    with pytest.raises(OutputRefused, match="symbolic link"):
        claim_output(tmp_path / "flink", command="t", kind="file")
    backup = claim_output(tmp_path / "link", command="t", force=True).make_room()
    assert backup is not None and backup.is_symlink()  # the link moved, its target untouched
    assert (target / "NOTES.txt").read_bytes() == b"the user's notes \x00\xff\n"


def test_force_over_a_plain_file_leaves_no_hidden_old(world: dict[str, Path], tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    # issue 13: demo left `.exo-codmp-demo.*.old` behind where its name was a plain file
    out = tmp_path / "o"
    out.write_bytes(b"a user's file\n")
    rc, err = run_cli([*COMMANDS["synth"][1](str(out), world), "--force"], capsys)
    assert rc == 0, err
    (backup,) = [p for p in tmp_path.iterdir() if p.name != "o"]
    assert backup.name.startswith("o.bak-") and backup.read_bytes() == b"a user's file\n"
    assert (out / "dataset.toml").is_file()


@pytest.mark.parametrize("name", ["x.asc", "x.asc.gz", "x.log", "x.blf", "x.csv"])
def test_a_can_log_keeps_its_format_through_the_temporary(tmp_path: Path, name: str) -> None:
    import can

    with output_file(tmp_path / name, command="bench") as tmp:
        log = can.Logger(str(tmp))
        log(can.Message(arbitration_id=0x141, data=b"\x01\x02", timestamp=1.0))
        log.stop()
    (msg,) = list(can.LogReader(str(tmp_path / name)))
    assert msg.arbitration_id == 0x141 and bytes(msg.data) == b"\x01\x02"
    assert sorted(p.name for p in tmp_path.iterdir()) == [f".{name}.exo-codmp-manifest.json",
                                                         name]


def test_an_output_written_in_place_is_ours_once_its_manifest_is_written(
    tmp_path: Path,
) -> None:
    from exo_codmp.output_contract import write_manifest

    out = tmp_path / "session"
    claim = claim_output(out, command="run")
    claim.make_room()
    out.mkdir()
    (out / "trial.csv").write_text("time_s\n0.0\n")  # streamed as it goes
    with pytest.raises(OutputRefused, match="no manifest"):  # a crash: kept, not replaced
        claim_output(out, command="run")
    write_manifest(claim)  # the clean stop
    assert claim_output(out, command="run").state == "ours"
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST_NAME, "trial.csv"]
