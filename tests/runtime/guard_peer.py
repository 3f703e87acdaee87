"""Run INSIDE a private network namespace (tests/runtime/test_runtime_guard.py and
benchmarks/guard.py start it through ``sim_bench.netns.run_in_netns``).

Three kinds of process on one udp_multicast bus: ``exo-codmp sim leg nominal`` (the emulated
actuator and sensors, firmware watchdog as ``--firmware-timeout``), ``exo-codmp run`` (the
controller; it starts the bus guardian unless the mode is ``none``) and this observer, which
only listens (its own multicast socket, kernel receive timestamps) until it SIGKILLs ``run``
mid-stride.

Modes: ``guard`` (firmware watchdog off, guardian on), ``none`` (neither), ``watchdog`` (the
firmware's 25 ms, guardian off), ``clean`` (guardian on, ``run --duration`` ends normally).
Per kill it prints nothing; at the end ONE JSON line: the per-kill records and the logs' tails.
A "live trip" (the guardian stopped a controller that was alive but had not commanded for
more than the deadline: a stall of its own) is recorded and does not count as a kill.

The observer is this process's own oracle: it decodes frames with python-can only (the MIT
layout of the research notes), not the package's codec: a command's torque is the last 12
bits scaled over the profile's t range; a reply's torque is bits 12..23 of bytes 1-5.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import math
import os
import random
import select
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import can

GROUP = "239.74.163.11"
UDP_PORT = 43113  # python-can udp_multicast's default port
T_RANGE = (-18.0, 18.0)  # ak80-9_mit_v2 [M p.50]
MOTOR_ID = 1
EXIT = bytes.fromhex("FFFFFFFFFFFFFFFD")
ENTER = bytes.fromhex("FFFFFFFFFFFFFFFC")
PERIOD_S = 1e-3
MISSED = 3
#: |last commanded torque| below which a kill is retried (the guardian counts <= 0.1 N m as 0)
WEAK_KILL_NM = 0.3


def _u2f(u: int, lo: float, hi: float) -> float:
    return u * (hi - lo) / 4095 + lo


def cmd_torque(data: bytes) -> float:
    return _u2f(int.from_bytes(data, "big") & 0xFFF, *T_RANGE)


def reply_torque(data: bytes) -> float:
    acc = int.from_bytes(data[:6], "big")
    return _u2f(acc & 0xFFF, *T_RANGE)


def write_config(workdir: Path, *, guard: bool, firmware_timeout_s: float,
                 realtime: bool, missed: float = MISSED) -> Path:
    from sim_bench.bench_config import bench_runtime_config, default_model_path
    from sim_bench.scenario import load_scenario

    sc = load_scenario("nominal")
    cfg = bench_runtime_config(sc, default_model_path(), workdir, interface="udp_multicast",
                               channel=GROUP)
    c, sf = cfg.controller, cfg.safety
    opts = "\n".join(f"{k} = {json.dumps(v)}" for k, v in cfg.reference.options.items())
    text = f"""
rate_hz = {cfg.rate_hz}
realtime = {str(realtime).lower()}
[bus]
interface = "udp_multicast"
channel = "{GROUP}"
[actuator]
profile = "{cfg.actuator.profile}"
motor_id = {cfg.actuator.motor_id or MOTOR_ID}
firmware_timeout_s = {firmware_timeout_s}
[sensors]
interaction = "{cfg.sensors.interaction}"
foot = "{cfg.sensors.foot}"
imu = "{cfg.sensors.imu}"
[guard]
enabled = {str(guard).lower()}
missed_periods = {missed}
[reference]
generator = "codmp"
model = "{cfg.reference.model}"
[reference.options]
{opts}
[model]
urdf = "{cfg.model.urdf}"
[controller]
kp = {c.kp[0]}
kd = {c.kd[0]}
solver = "closed_form"
[safety]
interaction_max_nm = {sf.interaction_max_nm[0]}
imu_timeout_s = {sf.imu_timeout_s}
"""
    path = workdir / "exo.toml"
    path.write_text(text)
    return path


def _subreaper() -> None:
    """Orphans (the guardian, once ``run`` is killed) are re-parented to us: we read their
    exit status."""
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(36, 1, 0, 0, 0)  # PR_SET_CHILD_SUBREAPER


def _reap(known: set[int]) -> dict[int, int]:
    out = {}
    while True:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return out
        if pid == 0:
            return out
        if pid not in known:
            out[pid] = os.waitstatus_to_exitcode(status)


class Observer:
    """A plain multicast socket on python-can's udp_multicast group and port, with a 4 MB
    receive buffer (python-can's bus keeps the kernel default, which a busy observer can
    overflow) and kernel receive timestamps (SO_TIMESTAMPNS, CLOCK_REALTIME: one clock for
    every frame). Records are python-can's msgpack dicts; sending uses python-can's bus."""

    def __init__(self) -> None:
        import msgpack

        self._unpack = msgpack.unpackb
        self.bus = can.Bus(interface="udp_multicast", channel=GROUP)
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        sock.setsockopt(socket.SOL_SOCKET, 35, 1)  # SO_TIMESTAMPNS
        sock.bind(("", UDP_PORT))
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                        socket.inet_aton(GROUP) + struct.pack("@I", socket.INADDR_ANY))
        self.sock = sock
        self.frames: list[tuple[float, int, bytes]] = []

    def drain(self, until: float) -> None:
        while True:
            left = until - time.monotonic()
            if left <= 0:
                return
            ready, _, _ = select.select([self.sock], [], [], left)
            if not ready:
                continue
            data, anc, _, _ = self.sock.recvmsg(4096, 64)
            t = math.nan
            for level, kind, raw in anc:
                if level == socket.SOL_SOCKET and kind == 35:
                    sec, nsec = struct.unpack("@ll", raw[:16])
                    t = sec + nsec * 1e-9
            rec = self._unpack(data, raw=False)
            self.frames.append((t, int(rec["arbitration_id"]), bytes(rec["data"])))

    def shutdown(self) -> None:
        self.sock.close()
        self.bus.shutdown()

    def commands(self) -> list[tuple[float, float]]:
        return [(t, cmd_torque(d)) for t, i, d in self.frames
                if i == MOTOR_ID and len(d) == 8 and d[:7] != b"\xff" * 7]


#: A command sent while the guardian's exit frame is already on its way cannot be helped by
#: any listener: commands this close before an exit frame are concurrent, not "before" it.
CONCURRENT_S = 0.1e-3


def _exits(obs: Observer) -> list[dict[str, float]]:
    """Every "exit motor mode" frame on the bus: when, and the silence since the command
    before it (the guardian may send only after MISSED periods of it)."""
    cmds = [t for t, _ in obs.commands()]
    out = []
    for t, i, d in obs.frames:
        if i == MOTOR_ID and d == EXIT:
            before = [c for c in cmds if c < t - CONCURRENT_S]
            # the longest silence in the 10 ms before the exit frame: a live controller that
            # stalled may resume just as the guardian sends, so its last command can be close
            # to the exit frame although the guardian waited out the deadline before it
            recent = [c for c in before if c >= t - 0.01]
            recent = [before[len(before) - len(recent) - 1], *recent] \
                if len(before) > len(recent) else recent
            silence = (max(b - a for a, b in zip(recent, [*recent[1:], t], strict=True))
                       if recent else math.inf)
            out.append({"t": t, "gap_ms": (t - before[-1]) * 1e3 if before else math.inf,
                        "silence_ms": silence * 1e3})
    return out


def _zero_latency_ms(obs: Observer, after: float, t_cmd: float) -> float | None:
    """First reply showing zero torque after ``after``, in ms past t_cmd + MISSED periods."""
    for t, i, d in obs.frames:
        if i == 0 and len(d) >= 6 and d[0] == MOTOR_ID and t > after \
                and abs(reply_torque(d)) <= 0.1:
            return (t - (t_cmd + MISSED * PERIOD_S)) * 1e3
    return None


def _orphans(known: set[int]) -> list[int]:
    """Our children that we did not start (the guardian, re-parented to us once run died)."""
    me, out = os.getpid(), []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) not in known:
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat[stat.rindex(")") + 2:].split()[1]) == me:
                out.append(int(d.name))
    return out


def _guard_rc(known: set[int], timeout_s: float, out: dict[str, Any]) -> int | None:
    """The guardian's exit status once it has ended (it gives up after 5 s without an
    acknowledgement, so ``timeout_s`` is well past its longest run). If it is still running
    then, what it was doing goes into ``out`` and it is killed."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        done = _reap(known)
        if done:
            return next(iter(done.values()))
        time.sleep(0.02)
    alive = _orphans(known)
    out["guard_still_running"] = []
    for pid in alive:
        info: dict[str, str] = {}
        for name in ("cmdline", "wchan", "status"):
            try:
                info[name] = (Path("/proc") / str(pid) / name).read_text()[:400]
            except OSError:
                pass
        out["guard_still_running"].append(info)
        os.kill(pid, signal.SIGKILL)
    _reap(known)
    return None


def one_kill(obs: Observer, argv_run: list[str], log: Path, rng: random.Random,
             mode: str, known: set[int]) -> dict[str, Any]:
    """Start run, SIGKILL it mid-stride (or let it end, mode clean), report what the bus
    showed. ``live_trip``: the guardian stopped a controller that was still alive but had
    stopped commanding for longer than the deadline (a stall of its own)."""
    obs.frames.clear()
    with open(log, "w") as err:
        run = subprocess.Popen(argv_run, stdout=subprocess.DEVNULL, stderr=err)
    known.add(run.pid)
    kill_after = 2.0 + rng.uniform(0.0, 1.0)  # past the 1 s soft start: mid-stride
    out: dict[str, Any] = {"mode": mode, "live_trip": False}
    t_kill = math.inf
    end = time.monotonic() + 40.0
    while True:
        obs.drain(time.monotonic() + 0.01)
        cmds = obs.commands()
        if cmds and cmds[-1][0] - cmds[0][0] >= kill_after and abs(cmds[-1][1]) > 1.0:
            break
        if run.poll() is not None or time.monotonic() > end:
            if run.poll() is None:
                run.kill()
            run.wait()
            obs.drain(time.monotonic() + 0.1)
            text = log.read_text()
            if "the bus guardian exited" not in text:
                # e.g. the enable timed out on the loaded machine: retried, not a kill
                out["no_kill"] = f"run ended ({run.returncode}) before a kill: {text[-600:]}"
                _reap(known)
                return out
            out["live_trip"] = True
            break
    if out["live_trip"]:
        pass
    elif mode == "clean":
        while run.poll() is None and time.monotonic() < end + 20.0:
            obs.drain(time.monotonic() + 0.01)
        out["run_rc"] = run.wait(timeout=10)
        obs.drain(time.monotonic() + 0.3)
    else:
        t_kill = time.time()  # CLOCK_REALTIME, the observer's frame stamps' clock
        os.kill(run.pid, signal.SIGKILL)
        run.wait()
        obs.drain(time.monotonic() + 0.3)
    cmds = obs.commands()
    exits = _exits(obs)
    if mode != "clean" and not out["live_trip"] and exits and exits[0]["t"] < t_kill:
        # the guardian stopped a stall of the live controller just before the kill landed
        # (run, still alive, then reaped it): a live trip too
        out["live_trip"] = True
    out["commands"] = len(cmds)
    out["exit_frames"] = len(exits)
    # the first exit frame of the session: how long the command frames had stopped
    out["gap_before_first_exit_ms"] = exits[0]["gap_ms"] if exits else None
    out["silence_before_first_exit_ms"] = exits[0]["silence_ms"] if exits else None
    first_exit = exits[0]["t"] if exits else None
    if first_exit is not None:
        t_cmd = max(t for t, _ in cmds if t < first_exit)
        out["last_command_torque_nm"] = next(tau for t, tau in cmds if t == t_cmd)
        out["zero_after_deadline_ms"] = _zero_latency_ms(obs, first_exit, t_cmd)
    elif cmds:
        out["last_command_torque_nm"] = cmds[-1][1]
    # a kill that landed as the torque crossed zero shows nothing about what persists or
    # what the guardian stops (the peer kills once it has seen > 1 N m, but the torque moves
    # on before the kill lands): retried like a live trip
    out["weak_kill"] = (mode != "clean" and not out["live_trip"]
                        and abs(out.get("last_command_torque_nm", 0.0)) < WEAK_KILL_NM)
    if mode in ("none", "watchdog") and cmds:
        t_last = cmds[-1][0]
        # ask for the state without commanding: "enter motor mode" again [M p.48]; our own
        # frame comes back (udp_multicast) stamped on the same clock as the others
        late: list[tuple[float, float]] = []
        for _ in range(5):
            obs.bus.send(can.Message(arbitration_id=MOTOR_ID, data=ENTER,
                                     is_extended_id=False))
            obs.drain(time.monotonic() + 0.1)
            asked = [t for t, i, d in obs.frames if i == MOTOR_ID and d == ENTER and t > t_last]
            late = [(t, reply_torque(d)) for t, i, d in obs.frames
                    if asked and i == 0 and len(d) >= 6 and d[0] == MOTOR_ID and t > asked[0]]
            if late:
                break
        out["silence_s"] = late[0][0] - t_last if late else None
        out["torque_after_silence_nm"] = late[0][1] if late else None
        # and once more, 0.1 s on: a torque that persists is the unit still applying the last
        # command it received (which the observer, on a loaded machine, may not have heard)
        out["torque_later_nm"] = None
        if late:
            obs.drain(time.monotonic() + 0.1)
            t_first = late[0][0]
            obs.bus.send(can.Message(arbitration_id=MOTOR_ID, data=ENTER,
                                     is_extended_id=False))
            obs.drain(time.monotonic() + 0.1)
            again = [(t, reply_torque(d)) for t, i, d in obs.frames
                     if i == 0 and len(d) >= 6 and d[0] == MOTOR_ID and t > t_first + 0.05]
            out["torque_later_nm"] = again[0][1] if again else None
        obs.bus.send(can.Message(arbitration_id=MOTOR_ID, data=EXIT, is_extended_id=False))
        obs.drain(time.monotonic() + 0.05)
    out["guard_rc"] = (_guard_rc(known, 20.0, out) if mode in ("guard", "clean") else None)
    text = log.read_text().replace("\r", "\n")  # run's status line ends in \r, not \n
    out["log"] = [ln[ln.index("guard:"):] if "guard:" in ln else ln
                  for ln in text.splitlines() if "guard:" in ln or ln.startswith("warning:")]
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=("guard", "none", "watchdog", "clean"))
    ap.add_argument("--kills", type=int, default=1, help="kills (or clean runs) wanted")
    ap.add_argument("--max-attempts", type=int, default=0,
                    help="runs at most (default: --kills); live trips are retried")
    ap.add_argument("--workdir", required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--missed-periods", type=float, default=MISSED,
                    help="[guard] missed_periods (the latency is always reported against 3)")
    ap.add_argument("--no-realtime", dest="realtime", action="store_false",
                    help="no priorities (default: run and the guardian SCHED_FIFO as their "
                    "config says, sim leg and this observer SCHED_FIFO below them, so the "
                    "shared machine's load cannot starve them)")
    args = ap.parse_args()
    from exo_codmp.hw.bus import in_private_netns

    if not in_private_netns():
        print(json.dumps({"error": "not in a loopback-only network namespace"}))
        return 3
    _subreaper()
    if args.realtime and hasattr(os, "sched_setscheduler"):
        try:  # the observer must not lose frames to the machine's load
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(30))
        except OSError:
            pass
    work = Path(args.workdir)
    fw = 0.025 if args.mode == "watchdog" else 0.0
    cfg = write_config(work, guard=args.mode in ("guard", "clean"), firmware_timeout_s=fw,
                       realtime=args.realtime, missed=args.missed_periods)
    py = sys.executable
    # sim leg SCHED_FIFO (below run's loop), and this observer too (below sim leg): the
    # shared machine's load must not starve them (measured: at nice 0 or -20 sim leg's
    # frames came late enough for the controller to fault on stale data)
    leg_pre = ["chrt", "-f", "40"] if args.realtime and shutil.which("chrt") else []
    run_pre: list[str] = []
    leg = subprocess.Popen([*leg_pre, py, "-m", "exo_codmp", "sim", "leg", "nominal", "--interface",
                            "udp_multicast", "--channel", GROUP, "--duration", "900",
                            "--firmware-timeout", str(fw)],
                           stdout=subprocess.DEVNULL, stderr=open(work / "leg.log", "w"))
    known = {leg.pid}
    obs = Observer()
    t_end = time.monotonic() + 60.0
    while time.monotonic() < t_end and not any(i not in (0, MOTOR_ID) for _, i, _ in obs.frames):
        obs.drain(time.monotonic() + 0.05)  # sim leg is up once its sensors stream
    rng = random.Random(args.seed)
    argv_run = [*run_pre, py, "-m", "exo_codmp", "run", "--config", str(cfg)]
    if args.mode == "clean":
        argv_run += ["--duration", "4"]
    kills: list[dict[str, Any]] = []
    attempts = args.max_attempts or args.kills
    try:
        for k in range(attempts):  # a live trip (a stall of the controller) is not a kill
            kills.append(one_kill(obs, argv_run, work / f"run{k}.log", rng, args.mode, known))
            done = [r for r in kills if not r["live_trip"] and "no_kill" not in r
                    and not r.get("weak_kill")]
            if "error" in kills[-1] or len(done) >= args.kills:
                break
    finally:
        leg.send_signal(signal.SIGTERM)
        try:
            leg.wait(timeout=10)
        except subprocess.TimeoutExpired:
            leg.kill()
        obs.shutdown()
    print(json.dumps({"kills": kills}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
