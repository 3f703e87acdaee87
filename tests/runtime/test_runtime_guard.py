"""The bus guardian (``exo-codmp guard``; ``run`` starts it): it stops the actuator when the
controller's command frames stop, and never sends while they flow.

Unit tests drive the real guardian loop on python-can's ``virtual`` bus with a simulated clock
(its ``sleep`` advances time and lets a scripted controller and the emulated firmware act), so
they are deterministic and never sleep. The netns tests run the real processes
(``tests/runtime/guard_peer.py``: ``sim leg``, ``run``, an observer) over udp_multicast.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import can
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.cli import main
from exo_codmp.errors import InputError
from exo_codmp.hw import codec, load_actuator_profile
from exo_codmp.hw.bus import CanNode
from exo_codmp.runtime.config import load_runtime_config
from exo_codmp.runtime.guard import (
    EXIT_NOT_ACKNOWLEDGED,
    EXIT_TRIPPED,
    BusGuardian,
    CommandWatch,
    firmware_timeout_warning,
)
from sim_bench.bench_config import default_model_path
from sim_bench.firmware import ActuatorEmulator, FirmwareParams

PROF = load_actuator_profile("ak80-9_mit_v2")
P = 1e-3  # control period
EXIT_DATA = bytes.fromhex("FFFFFFFFFFFFFFFD")
ENTER_DATA = bytes.fromhex("FFFFFFFFFFFFFFFC")


# ------------------------------------------------------------------------ the decision alone
@settings(max_examples=200, deadline=None, derandomize=True)
@given(gaps=st.lists(st.floats(1e-5, 2.999 * P), min_size=1, max_size=60),
       probes=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=5))
def test_a_watch_never_expires_while_gaps_stay_within_the_deadline(gaps: list[float],
                                                                   probes: list[float]) -> None:
    w = CommandWatch(deadline_s=3 * P)
    t = 0.0
    w.on_payload(bytes(8), t)
    for g in gaps:
        for f in probes:  # any instant between two commands
            assert not w.expired(t + f * g)
        t += g
        w.on_payload(bytes(8), t)
    assert not w.expired(t + 3 * P - 1e-9) and w.expired(t + 3 * P + 1e-9)
    assert w.due_s(t + P) == pytest.approx(2 * P)


def test_a_watch_is_armed_by_commands_only_and_disarmed_by_enter_exit_zero() -> None:
    w = CommandWatch(deadline_s=3 * P)
    assert not w.armed and not w.expired(1e9) and w.due_s(0.0) == math.inf
    w.on_payload(ENTER_DATA, 0.0)
    assert not w.armed  # an enable sequence waits for the reply before commanding
    w.on_payload(bytes(6), 0.0)
    assert not w.armed  # not a command frame (wrong length)
    w.on_payload(bytes(8), 0.0)
    assert w.armed
    for special in (EXIT_DATA, ENTER_DATA, bytes.fromhex("FFFFFFFFFFFFFFFE")):
        w.on_payload(bytes(8), 1.0)
        w.on_payload(special, 1.0 + P)
        assert not w.armed and not w.expired(10.0)


# ----------------------------------------------------- the real loop, lockstep, virtual bus
class _Rig:
    """A simulated clock whose ``sleep`` lets a scripted controller send its command frames
    (at ``script`` times, then EXIT if ``clean``) and the emulated firmware answer."""

    def __init__(self, channel: str, script: list[float], *, clean: bool = False,
                 firmware_silent: bool = False) -> None:
        self.t = 0.0
        self.script = script
        self.clean = clean
        self.i = 0
        self.ctl = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self.dev = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self.mon = can.Bus(interface="virtual", channel=channel)
        self.emu = ActuatorEmulator(PROF, params=FirmwareParams(command_timeout_s=0.0))
        self.silent = firmware_silent
        self.guard_bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
        self._send(codec.make_enter_motor_mode(PROF).to_message(self.t))

    def _send(self, msg: can.Message) -> None:
        msg.timestamp = self.t
        self.ctl.send(msg)

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        assert dt >= 0.0
        t_end = self.t + dt
        while self.i < len(self.script) and self.script[self.i] <= t_end:
            self.t = self.script[self.i]
            self.i += 1
            self._send(codec.make_command(PROF, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0,
                                          tau_ff_nm=6.0).to_message(self.t))
            if self.i == len(self.script) and self.clean:
                self.t += P
                self._send(codec.make_exit_motor_mode(PROF).to_message(self.t))
        self.t = max(self.t, t_end)
        while (msg := self.dev.recv(timeout=0)) is not None:
            if not self.silent:
                for reply in self.emu.on_frame(msg, self.t):
                    reply.timestamp = self.t
                    self.dev.send(reply)
        self.emu.output_torque(dt) if dt > 0 else None

    def frames(self) -> list[can.Message]:
        out = []
        while (msg := self.mon.recv(timeout=0)) is not None:
            out.append(msg)
        return out

    def close(self) -> None:
        for b in (self.ctl, self.dev, self.mon, self.guard_bus):
            b.shutdown()


def _guard(rig: _Rig) -> tuple[BusGuardian, list[str]]:
    lines: list[str] = []

    class _Log:
        def write(self, s: str) -> None:
            lines.append(s)

        def flush(self) -> None:
            pass

    node = CanNode(rig.guard_bus, send_errors="count")
    g = BusGuardian(node, [(PROF, 1)], period_s=P, missed_periods=3, clock=rig.now,
                    sleep=rig.sleep, log=_Log())  # type: ignore[arg-type]
    return g, lines


@settings(max_examples=25, deadline=None, derandomize=True)
@given(gaps=st.lists(st.floats(0.2 * P, 2.9 * P), min_size=5, max_size=400),
       channel=st.integers(0, 10**9))
def test_it_never_sends_while_commands_flow_and_stops_the_motor_when_they_stop(
        gaps: list[float], channel: int) -> None:
    # 30 regular periods first: the guardian, idle until armed, looks every 10 ms
    script = [k * P for k in range(1, 31)]
    script += [script[-1] + sum(gaps[:k + 1]) for k in range(len(gaps))]
    rig = _Rig(f"guard_{channel}", script)
    try:
        g, lines = _guard(rig)
        rc = g.run()
        frames = [m for m in rig.frames() if m.arbitration_id == 1]
    finally:
        rig.close()
    assert rc == EXIT_TRIPPED
    t_last = script[-1]
    exits = [m.timestamp for m in frames if bytes(m.data) == EXIT_DATA]
    assert exits, "no exit motor mode sent"
    # nothing before the deadline, then within one period of it
    assert t_last + 3 * P < exits[0] <= t_last + 4 * P + 1e-9
    # it never sends anything but exit motor mode (no command frame of its own)
    assert all(bytes(m.data) == EXIT_DATA for m in frames if m.timestamp > t_last)
    assert rig.emu.motor_mode is False and rig.emu.tau_nm == 0.0
    assert any("acknowledged" in ln for ln in lines)
    assert any("no command frame" in ln and "3 periods" in ln for ln in lines)


def test_a_clean_controller_exit_then_a_signal_stops_it_without_sending() -> None:
    script = [k * P for k in range(1, 200)]
    rig = _Rig("guard_clean", script, clean=True)
    try:
        g, lines = _guard(rig)
        real_sleep = rig.sleep

        def sleep(dt: float) -> None:
            real_sleep(dt)
            if rig.t > script[-1] + 0.05:
                g.stop_requested = 1  # run's SIGTERM after its stop sequence

        g.sleep = sleep
        rc = g.run()
        sent_after = [m for m in rig.frames()
                      if m.arbitration_id == 1 and m.timestamp > script[-1] + P]
    finally:
        rig.close()
    assert rc == 0 and sent_after == []
    assert rig.emu.motor_mode is False  # the controller's own exit
    assert any("nothing sent" in ln for ln in lines)


def test_a_signal_while_commands_flow_does_not_stop_the_watch() -> None:
    script = [k * P for k in range(1, 300)]
    rig = _Rig("guard_busy", script)
    try:
        g, _ = _guard(rig)
        g.stop_requested = 1  # asked to stop while armed: it keeps watching, then trips
        rc = g.run()
    finally:
        rig.close()
    assert rc == EXIT_TRIPPED and rig.t > script[-1]


def test_an_actuator_that_never_answers_is_reported_not_acknowledged() -> None:
    rig = _Rig("guard_silent", [k * P for k in range(1, 20)], firmware_silent=True)
    try:
        g, lines = _guard(rig)
        rc = g.run()
    finally:
        rig.close()
    assert rc == EXIT_NOT_ACKNOWLEDGED
    assert any("NOT acknowledged" in ln for ln in lines)


# ---------------------------------------------------------------- the run configuration
def _config(tmp_path: Path, extra: str) -> Path:
    p = tmp_path / "exo.toml"
    p.write_text(f"""
rate_hz = 1000.0
realtime = false
[bus]
interface = "virtual"
channel = "guard_cfg"
[reference]
generator = "codmp"
model = "{default_model_path()}"
[safety]
interaction_max_nm = 60.0
{extra}
""")
    return p


def test_run_refuses_a_config_that_does_not_state_the_firmware_timeout(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = _config(tmp_path, "")
    with pytest.raises(InputError, match=r"exo\.toml.*actuator\.firmware_timeout_s"):
        firmware_timeout_warning(load_runtime_config(cfg))
    assert main(["run", "--config", str(cfg), "--check"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "firmware_timeout_s" in err[0]


@pytest.mark.parametrize(("value", "guard", "warns"), [
    (0.025, "", None), (0.1, "", None), (0.0, "", "0 (off)"), (0.2, "", "200 ms"),
    (0.0, "[guard]\nenabled = false", "NOTHING stops the motor")])
def test_run_warns_when_the_firmware_timeout_is_off_or_long(tmp_path: Path, value: float,
                                                            guard: str, warns: str | None
                                                            ) -> None:
    cfg = load_runtime_config(_config(tmp_path, guard.replace("[guard]", "[guard]") + (
        f"\n[actuator]\nfirmware_timeout_s = {value}\n")))
    w = firmware_timeout_warning(cfg)
    if warns is None:
        assert w is None
    else:
        assert w is not None and warns in w and "\n" not in w


@pytest.mark.parametrize(("text", "key"), [
    ("[actuator]\nfirmware_timeout_s = -1.0\n", "actuator.firmware_timeout_s"),
    ("[guard]\nmissed_periods = 1.0\n", "guard.missed_periods"),
    ("[guard]\nenabled = 3\n", "guard.enabled"),
    ("[guard]\nbogus = 1\n", "guard.bogus"),
])
def test_guard_config_errors_name_the_key(tmp_path: Path, text: str, key: str) -> None:
    with pytest.raises(InputError, match=key.replace(".", r"\.")):
        load_runtime_config(_config(tmp_path, text))
    assert main(["guard", "--config", str(_config(tmp_path, text))]) == 2


# ------------------------------------------------------- processes over udp_multicast (netns)
PEER = Path(__file__).with_name("guard_peer.py")


def _peer(tmp_path: Path, mode: str, kills: int, attempts: int = 0,
          extra: tuple[str, ...] = ()) -> list[dict[str, Any]]:
    from sim_bench.netns import netns_available, run_in_netns

    ok, why = netns_available()
    if not ok:
        pytest.skip(f"no private network namespace: {why}")
    n = max(kills, attempts)
    proc = run_in_netns([sys.executable, str(PEER), mode, "--kills", str(kills),
                         "--max-attempts", str(n), "--workdir", str(tmp_path), *extra],
                        timeout=120 + 60 * n)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])["kills"]
    for rec in out:
        assert "error" not in rec, rec["error"]
    done = [r for r in out if "no_kill" not in r]  # run ended by itself (enable timed out)
    assert done, out
    return done


# The observer's kernel timestamps and the guardian's clock differ by the frames' transit:
# a gap read on the bus may be this much shorter than the one the guardian measured.
GAP_TOLERANCE_MS = 0.3


@pytest.mark.slow
@pytest.mark.netns
def test_a_killed_controller_is_stopped_by_the_guardian_within_5_ms(tmp_path: Path) -> None:
    recs = _peer(tmp_path, "guard", 1, attempts=12)
    for r in recs:  # every stop, of a killed controller or of one that stalled > 3 periods,
        # came after 3 periods of silence (a stalled live controller may resume just as the
        # guardian sends: its silence is the one before that last command)
        assert r["silence_before_first_exit_ms"] >= 3.0 - GAP_TOLERANCE_MS, r
    kills = [r for r in recs if not r["live_trip"] and not r["weak_kill"]]
    assert kills, f"every attempt was a stall of the live controller: {recs}"
    for r in kills:
        assert r["gap_before_first_exit_ms"] >= 3.0 - GAP_TOLERANCE_MS, r
        assert r["zero_after_deadline_ms"] is not None and r["zero_after_deadline_ms"] <= 5.0, r
        # a torque was applied when killed: above the 0.1 N m the guardian counts as zero (the
        # peer kills once it has seen > 1 N m, but the torque moves on in the ms before)
        assert abs(r["last_command_torque_nm"]) > 0.15, r
        assert any("acknowledged" in ln for ln in r["log"]), json.dumps(r)
        assert r["guard_rc"] == EXIT_TRIPPED, json.dumps(r)


@pytest.mark.slow
@pytest.mark.netns
def test_without_guardian_or_watchdog_the_last_torque_persists(tmp_path: Path) -> None:
    (r,) = _peer(tmp_path, "none", 1, attempts=5)[-1:]
    assert r["exit_frames"] == 0 and r["silence_s"] > 0.2, r
    # a torque was applied when killed (the peer kills once it has seen > 1 N m; the torque
    # moves on in the ms before the kill lands, on a loaded machine by more than 1 N m)
    assert abs(r["last_command_torque_nm"]) > 0.15, r
    # the documented hazard: after 0.2 s of silence the unit still applies the last command
    # it received: a torque, and the same torque 0.1 s later (compared with the unit's own
    # replies: the observer may not have heard the last command on a loaded machine, CI saw
    # the unit at -1.67 N m after the observer's last -0.46 N m)
    after, later = r["torque_after_silence_nm"], r["torque_later_nm"]
    assert after is not None and abs(after) > 0.15, r
    assert later == pytest.approx(after, abs=0.02), r
    assert any("NOTHING stops the motor" in ln for ln in r["log"])


@pytest.mark.slow
@pytest.mark.netns
def test_control_a_firmware_watchdog_alone_zeroes_it(tmp_path: Path) -> None:
    (r,) = _peer(tmp_path, "watchdog", 1, attempts=5)[-1:]
    assert r["exit_frames"] == 0 and r["silence_s"] > 0.1, r
    assert abs(r["torque_after_silence_nm"]) < 0.05, r


@pytest.mark.slow
@pytest.mark.netns
def test_a_normal_stop_ends_the_guardian_without_it_sending(tmp_path: Path) -> None:
    # a 50-period deadline: what is tested is the end, not the deadline (on this shared
    # machine the controller itself stalls past 3 periods every few seconds: "live trips")
    recs = _peer(tmp_path, "clean", 1, attempts=3, extra=("--missed-periods", "50"))
    clean = [r for r in recs if r.get("run_rc") == 0]
    assert clean, recs
    for r in clean:
        assert any("nothing sent" in ln for ln in r["log"]), r
        # the only exit frames are the controller's own, right after its last command
        assert r["exit_frames"] >= 1 and r["gap_before_first_exit_ms"] < 3.0, r


def test_sim_actuator_takes_the_unit_firmware_timeout(capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    base = ["sim", "actuator", "--profile", "ak80-9_mit_v2", "--interface", "virtual",
            "--channel", "guard_sim_fw", "--duration", "0.02"]
    assert main([*base, "--firmware-timeout", "0"]) == 0
    assert "firmware timeout off" in capsys.readouterr().err
    assert main([*base, "--firmware-timeout", "0.05"]) == 0
    assert "firmware timeout 50 ms" in capsys.readouterr().err
    assert main([*base, "--firmware-timeout", "-1"]) == 2
    assert "--firmware-timeout" in capsys.readouterr().err
