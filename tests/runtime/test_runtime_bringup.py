"""Bring-up exactly as docs/deploying.md says: the rehearsal on the emulator, the example
config that tracks, the leg model command, the stop lines.

The two rehearsal tests run the doc's own code blocks (``tests/runtime/rehearsal_peer.py``
parses them from docs/deploying.md and executes every line) over udp_multicast in a private
network namespace: ``sim leg`` (or ``sim actuator`` + ``sim sensors``), ``run --check``, a
``run`` walking 30 s (20 s), Ctrl-C, a clean exit. The example config's figures are measured
from the recording ``run --record`` wrote, read with the csv module (not the package).
"""

from __future__ import annotations

import itertools
import json
import re
import shlex
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from exo_codmp.cli import main

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

PEER = Path(__file__).with_name("rehearsal_peer.py")
GROUP = "239.74.163.7"


def _doc(repo_root: Path, name: str = "deploying.md") -> str:
    return (repo_root / "docs" / name).read_text()


def _blocks(repo_root: Path) -> dict[str, list[str]]:
    sys.path.insert(0, str(PEER.parent))
    try:
        from rehearsal_peer import rehearsal_blocks
    finally:
        sys.path.pop(0)
    return rehearsal_blocks(_doc(repo_root))


# ------------------------------------------------------------------ the documents agree
def test_the_rehearsal_blocks_are_the_commands_the_prose_describes(repo_root: Path) -> None:
    blocks = _blocks(repo_root)
    assert set(blocks) == {"leg", "devices"}
    for name, lines in blocks.items():
        *emulators, check, run = lines
        assert emulators and all(ln.endswith("&") for ln in emulators), name
        for ln in emulators:
            argv = shlex.split(ln[:-1])
            assert argv[:2] == ["exo-codmp", "sim"]
            assert argv[argv.index("--interface") + 1] == "udp_multicast"
            assert argv[argv.index("--channel") + 1] == GROUP
        assert check == "exo-codmp run --config docs/examples/exo-emulator.toml --check"
        assert run.startswith("exo-codmp run --config docs/examples/exo-emulator.toml")
    assert "--record" in blocks["leg"][-1]


def test_the_namespace_setup_in_the_doc_is_the_projects(repo_root: Path) -> None:
    from sim_bench.netns import netns_command

    setup = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"
    assert setup in _doc(repo_root)
    assert any(setup in word for word in netns_command(["true"]))


def test_the_emulator_config_is_the_example_but_for_its_bus(repo_root: Path) -> None:
    ex = repo_root / "docs/examples"
    real = tomllib.loads((ex / "exo.toml").read_text())
    emu = tomllib.loads((ex / "exo-emulator.toml").read_text())
    assert emu.pop("bus") == {"interface": "udp_multicast", "channel": GROUP}
    assert real.pop("bus")["interface"] == "socketcan"
    # the one rehearsal allowance the doc names: a desktop's stalls and the 3-period guardian
    assert emu["guard"].pop("missed_periods") == 20.0
    assert real["guard"].pop("missed_periods") == 3.0
    assert emu == real


def test_the_example_loads_with_its_urdf_beside_it(repo_root: Path) -> None:
    from exo_codmp.cli.run import _urdf_beside_config
    from exo_codmp.model import LegModel
    from exo_codmp.runtime.config import load_runtime_config

    for name in ("exo.toml", "exo-emulator.toml"):
        cfg = _urdf_beside_config(load_runtime_config(repo_root / "docs/examples" / name))
        assert cfg.model.urdf == str((repo_root / "docs/examples/exo_only.urdf").resolve())
        model = LegModel.from_config(cfg.model)
        assert model is not None
        assert cfg.controller.kp == (3000.0,) and cfg.controller.kd == (110.0,)


def test_the_docs_index_links_resolve(repo_root: Path) -> None:
    """Every ``page.md#anchor`` of docs/README.md names a heading of that page (GitHub's
    anchor rule: lower case, punctuation dropped, spaces to hyphens)."""
    index = _doc(repo_root, "README.md")
    links = re.findall(r"\]\(([a-z-]+\.md)#([^)]+)\)", index)
    assert ("deploying.md", "8-safe-states-in-one-table") in links
    for page, anchor in links:
        heads = re.findall(r"^#+ (.+)$", _doc(repo_root, page), re.M)
        anchors = {re.sub(r"[^\w\- ]", "", h.strip().lower()).replace(" ", "-") for h in heads}
        assert anchor in anchors, (page, anchor)


def test_runtime_md_says_what_t_0_is(repo_root: Path) -> None:
    text = _doc(repo_root, "runtime.md")
    section = text[text.index("### Time origin"):]
    section = section[:section.index("\n## ")]
    for words in ("time_s", "status line", "session.json", "perf_counter", "bench",
                  "record"):
        assert words in section, words


# ------------------------------------------------------------------ model urdf
def _urdf_command(repo_root: Path) -> list[str]:
    lines = [ln for ln in _doc(repo_root).splitlines()
             if ln.startswith("exo-codmp model urdf --exo-only")]
    assert len(lines) == 1, lines
    return shlex.split(lines[0])[1:]


def test_the_shipped_urdf_is_what_the_documented_command_writes(
        repo_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = _urdf_command(repo_root)
    out = argv[argv.index("--out") + 1]
    assert out == "exo_only.urdf"
    # the command in the example config's comment is the same one
    toml = (repo_root / "docs/examples/exo.toml").read_text()
    comment = " ".join(ln.lstrip("# ").rstrip("\\ ") for ln in toml.splitlines()
                       if "model urdf" in ln or "--link-inertia" in ln)
    assert " ".join(argv) in " ".join(comment.split()), comment
    argv[argv.index("--out") + 1] = str(tmp_path / out)
    assert main(argv) == 0
    assert (tmp_path / out).read_bytes() == (repo_root / "docs/examples/exo_only.urdf").read_bytes()
    assert "wrote" in capsys.readouterr().err
    # run again: its own earlier output is replaced; a foreign file is refused
    assert main(argv) == 0
    foreign = tmp_path / "mine.urdf"
    foreign.write_text("not yours")
    argv[argv.index("--out") + 1] = str(foreign)
    assert main(argv) == 2
    assert foreign.read_text() == "not yours"


def test_the_urdf_carries_the_given_link_and_reflected_inertia(tmp_path: Path) -> None:
    """An independent oracle: the URDF's own numbers, parsed as XML."""
    import xml.etree.ElementTree as ET

    out = tmp_path / "m.urdf"
    assert main(["model", "urdf", "--exo-only", "--thigh-length", "0.4", "--link-mass", "2",
                 "--link-com", "0.1", "--link-inertia", "0.01", "--rotor-inertia", "1e-4",
                 "--gear-ratio", "10", "--out", str(out)]) == 0
    root = ET.parse(out).getroot()
    shank = next(lk for lk in root.iter("link") if lk.get("name") == "shank")
    assert float(shank.find("inertial/mass").get("value")) == 2.0  # type: ignore[union-attr]
    assert float(shank.find("inertial/origin").get("xyz").split()[2]) == -0.1  # type: ignore[union-attr]
    iyy = float(shank.find("inertial/inertia").get("iyy"))  # type: ignore[union-attr]
    assert iyy == pytest.approx(0.01 + 1e-4 * 10 ** 2)
    knee = next(j for j in root.iter("joint") if j.get("name") == "knee")
    assert knee.find("origin").get("xyz") == "0 0 -0.4"  # type: ignore[union-attr]


@pytest.mark.parametrize(("flag", "value"), [
    ("--thigh-length", "0"), ("--link-mass", "-1"), ("--link-com", "nan"),
    ("--link-inertia", "inf"), ("--rotor-inertia", "-0.00001"), ("--gear-ratio", "0"),
])
def test_model_urdf_bad_values_are_one_line_naming_the_option(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], flag: str, value: str) -> None:
    argv = ["model", "urdf", "--exo-only", "--thigh-length", "0.43", "--link-mass", "1.2",
            "--link-com", "0.15", "--link-inertia", "0.012", "--out", str(tmp_path / "x.urdf")]
    if flag in argv:
        argv[argv.index(flag) + 1] = value
    else:
        argv += [flag, value]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0], err
    assert not (tmp_path / "x.urdf").exists()


# ------------------------------------------------------------------ the second Ctrl-C
def _two_sigints(tmp_path: Path, ch: str) -> tuple[int, list[str], list[float], Path]:
    """``run`` in this process on python-can's virtual bus, the bench in a thread; two
    SIGINTs 50 ms of bench time apart, once the session is past its soft start."""
    from exo_codmp.runtime.clock import MonotonicClock
    from sim_bench import Bench, load_scenario
    from sim_bench.bench_config import default_model_path

    tmp_path.mkdir(parents=True)
    cfg = tmp_path / "exo.toml"
    cfg.write_text(f"""
rate_hz = 1000.0
realtime = false
[bus]
interface = "virtual"
channel = "{ch}"
[actuator]
firmware_timeout_s = 0.025
[reference]
generator = "codmp"
model = "{default_model_path()}"
[controller]
solver = "closed_form"
[enable]
timeout_s = 3.0
[safety]
interaction_max_nm = 60.0
fade_out_s = 2.0
""")
    bench = Bench(load_scenario("nominal").with_changes(duration_s=8.0), channel=ch,
                  lockstep=False)
    feeder = threading.Thread(target=bench.run, kwargs={"clock": MonotonicClock()},
                              daemon=True)
    sent: list[float] = []
    running = threading.Event()  # main() is running: a signal now is run's, never pytest's

    def interrupt() -> None:
        import os

        end = time.monotonic() + 20.0
        while not bench.actuator.motor_mode and time.monotonic() < end:  # enabled
            time.sleep(0.01)
        t = bench.t_s
        while bench.t_s < t + 1.5 and time.monotonic() < end:  # past the soft start
            time.sleep(0.01)
        for _ in range(2):
            if not running.is_set():
                return
            sent.append(bench.t_s)
            os.kill(os.getpid(), signal.SIGINT)
            t = bench.t_s
            while bench.t_s < t + 0.05 and time.monotonic() < end:
                time.sleep(0.005)

    feeder.start()
    killer = threading.Thread(target=interrupt, daemon=True)
    killer.start()
    running.set()
    try:
        rc = main(["run", "--config", str(cfg), "--record", str(tmp_path / "rec")])
    finally:
        running.clear()
        killer.join(timeout=30)
        feeder.join(timeout=30)
        bench.close()
    return rc, [], sent, tmp_path / "rec"


@pytest.mark.slow
def test_a_second_sigint_skips_the_fade_and_says_so(tmp_path: Path,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """The first SIGINT prints the fade line, the second a different one and cuts the fade
    short. A session a stale-data fault ended first (this shared machine stalling past a
    10 ms timeout) has no fade left to skip: the second signal then comes after the stop
    sequence, is held until the recording is written and said so; retried (3 attempts)."""
    for attempt in range(3):
        rc, _, sent, rec = _two_sigints(tmp_path / f"a{attempt}", f"bringup_sigint_{attempt}")
        err = capsys.readouterr().err
        lines = [ln.strip() for ln in err.replace("\r", "\n").splitlines() if ln.strip()]
        meta = json.loads((rec / "session.json").read_text())  # written whatever happened
        assert meta["stop"]["exit_acknowledged"] is True
        first = [ln for ln in lines if ln.startswith("SIGINT: stopping:")]
        assert len(first) <= 1, lines[-8:]
        if rc == 4:
            assert "(stale_" in lines[-1], lines[-1]
            second = [ln for ln in lines if ln.startswith("second signal:")]
            late = [ln for ln in lines if ln.startswith("SIGINT again after the stop")]
            assert len(second) + len(late) <= 1, lines[-8:]
            continue
        assert len(sent) == 2 and len(first) == 1, (rc, lines[-8:])
        assert rc == 130, lines[-1]
        second = [ln for ln in lines if ln.startswith("second signal:")]
        assert len(second) == 1, lines[-8:]
        assert first[0] != second[0] and "fade skipped" in second[0]
        assert lines.index(first[0]) < lines.index(second[0])
        assert any("fade skipped (second signal)" in ln for ln in lines
                   if ln.startswith("stopped ("))
        assert meta["stop"]["faded"] is False
        return
    pytest.fail("3 sessions in a row ended on a stale-data fault before the second signal")


# ------------------------------------------------------------------ the rehearsals
def _rehearse(tmp_path: Path, block: str, walk_s: float, attempts: int) -> dict[str, Any]:
    from sim_bench.netns import netns_available, run_in_netns

    ok, why = netns_available()
    if not ok:
        pytest.skip(f"no private network namespace: {why}")
    proc = run_in_netns([sys.executable, str(PEER), block, "--workdir", str(tmp_path),
                         "--walk-s", str(walk_s), "--attempts", str(attempts)],
                        timeout=attempts * (walk_s + 240))
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    print(f"{block}: {len(out['attempts'])} attempt(s), load {out['load']}")
    ends = [att["steps"][-1]["last_line"] if att.get("steps") else att.get("error")
            for att in out["attempts"]]
    stalled = ["(stale_" in str(e) or "bus guardian" in str(e) for e in ends]
    assert all(stalled[:-1]), ends  # retried: only for the machine's stalls
    if stalled[-1]:  # as tests/runtime/test_runtime_exit_status.py does
        pytest.skip(f"the machine stalled the emulated devices or run in all {attempts} "
                    f"attempts (load {out['load']}): {ends}")
    att = out["attempts"][-1]
    assert "error" not in att, att["error"]
    check, run = att["steps"]
    assert check["rc"] == 0 and "check: OK" in check["stdout"], check
    assert check["last_line"].endswith("[exit 0]")
    assert run["walked"] and run["sigint_sent"], (run["last_line"], run["last_status"])
    assert run["rc"] == 130, (run["last_line"], ends)
    assert run["last_line"] == ("exo-codmp run: stopped: interrupted by SIGINT (stopped "
                                "cleanly, no fault) [exit 130]")
    assert run["stop_lines"][0].startswith("SIGINT: stopping: the torque limit fades")
    assert "motor mode exit acknowledged: True" in run["stop_lines"][-1]
    for emu in att["background"]:  # kill -INT: every emulator stops cleanly
        assert emu["rc"] == 130, emu
    return out


@pytest.mark.slow
@pytest.mark.netns
def test_bring_up_on_the_whole_leg_as_documented_tracks(tmp_path: Path) -> None:
    """Item 3's figures: the example config against sim leg nominal, 30 s of walking."""
    out = _rehearse(tmp_path, "leg", walk_s=30.0, attempts=3)
    # the lines the prose quotes are the ones the commands print
    prose = " ".join(_doc(Path(__file__).resolve().parents[2]).split())
    att = out["attempts"][-1]
    quoted = [att["background"][0]["first_line"], att["steps"][0]["last_line"],
              att["steps"][1]["last_line"], att["steps"][1]["stop_lines"][0].split(" ...")[0]]
    for line in quoted:
        assert f"`{line}" in prose or line[:60] in prose, line
    fig = att["steps"][-1]["figures"]
    print(json.dumps(fig))
    assert fig["session_s"] >= 30.0 and fig["active_s"] >= 27.0, fig
    assert fig["tracking_rmse_deg"] <= 2.0, fig
    assert fig["interaction_last5_over_first5"] is not None
    assert fig["interaction_last5_over_first5"] <= 0.5, fig  # falling
    assert fig["at_limit_after_5s_s"] == 0.0, fig
    assert fig["tau_limit_max_nm"] == 12.0


@pytest.mark.slow
@pytest.mark.netns
def test_bring_up_device_by_device_as_documented(tmp_path: Path) -> None:
    _rehearse(tmp_path, "devices", walk_s=20.0, attempts=2)


# ------------------------------------------------------------------ sim sensors
def _decode(profile_toml: Path, data: bytes) -> dict[str, float]:
    """A sensor frame decoded from the profile file alone (not the package's codec)."""
    prof = tomllib.loads(profile_toml.read_text())
    order = "little" if prof["frame"]["byte_order"] == "little_endian" else "big"
    out = {}
    for sg in prof["signals"]:
        a = sg["start_byte"]
        raw = int.from_bytes(data[a:a + sg["bits"] // 8], order, signed=sg.get("signed", False))
        out[sg["name"]] = raw * sg.get("scale", 1.0) + sg.get("offset", 0.0)
    return out


@pytest.mark.slow
def test_sim_sensors_streams_the_three_exo_sensors(repo_root: Path) -> None:
    import can

    torque = 2.5  # (0 N m, the default, in the device-by-device rehearsal)

    profiles = {name: repo_root / "hw/can_profiles" / f"{name}.toml"
                for name in ("interaction_torque", "foot_insole", "thigh_imu")}
    ids = {tomllib.loads(p.read_text())["frame"]["arbitration_id"]: name
           for name, p in profiles.items()}
    ch = f"bringup_sensors_{torque}"
    result: dict[str, int] = {}
    frames: list[can.Message] = []
    with can.Bus(interface="virtual", channel=ch) as bus:
        th = threading.Thread(target=lambda: result.update(rc=main([
            "sim", "sensors", "--interface", "virtual", "--channel", ch, "--no-noise",
            "--interaction-torque", str(torque), "--duration", "1.5"])), daemon=True)
        th.start()
        while th.is_alive() or bus.recv(timeout=0) is not None:
            msg = bus.recv(timeout=0.05)
            if msg is not None:
                frames.append(msg)
        th.join()
    assert result["rc"] == 0
    by = {name: [_decode(profiles[name], bytes(m.data)) for m in frames
                 if m.arbitration_id == pid] for pid, name in ids.items()}
    # the profiles' rates (1000, 500, 500 frames/s) over 1.5 s, a loaded machine skipping some
    assert 1200 <= len(by["interaction_torque"]) <= 1501
    assert 600 <= len(by["foot_insole"]) <= 751 and 600 <= len(by["thigh_imu"]) <= 751
    assert {round(v["torque_nm"], 3) for v in by["interaction_torque"]} == {torque}
    hip = [v["hip_angle_rad"] for v in by["thigh_imu"]]
    assert -0.6 < min(hip) < 0.0 < max(hip) < 0.8  # a walking thigh swings both ways
    bits = next(sg["bits"] for sg in tomllib.loads(profiles["thigh_imu"].read_text())["signals"]
                if sg["name"] == "counter")
    counters = [int(v["counter"]) for v in by["thigh_imu"]]
    assert {(b - a) % (1 << bits) for a, b in itertools.pairwise(counters)} == {1}
    # the foot: contact bits that change during 1.35 gait cycles, force only in stance
    status = [int(v["status"]) for v in by["foot_insole"]]
    assert len(set(status)) >= 3
    for v in by["foot_insole"]:
        if int(v["status"]) == 0:
            assert v["heel_force_n"] == 0.0


def test_a_missing_urdf_is_one_line_naming_the_config_and_key(
        repo_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = (repo_root / "docs/examples/exo-emulator.toml").read_text()
    text = text.replace('"../../sim_bench/default_model.json"',
                        json.dumps(str(repo_root / "sim_bench/default_model.json")))
    cfg = tmp_path / "exo.toml"
    cfg.write_text(text)  # exo_only.urdf is not beside this copy
    assert main(["run", "--config", str(cfg), "--check", "--listen", "0.01"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(cfg) in err[0] and "model.urdf" in err[0], err
