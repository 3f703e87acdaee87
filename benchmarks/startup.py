"""Start-up on a loaded machine: N real starts of ``exo-codmp run`` against ``exo-codmp sim leg``.

    python3 benchmarks/startup.py [--starts 50] [--duration 1.0] [--load-procs 2] [--no-load]

Re-executes itself inside a private network namespace (``unshare -n``, ``lo`` up, multicast
routed to ``lo``: nothing leaves the machine; sim_bench/netns.py). There it starts a load
process per core spinning (``--load-procs``, default one per CPU) and, for each start: a fresh
``exo-codmp sim leg nominal`` on udp_multicast (stopped with SIGTERM after the run), waits for
its first frame on the bus, then one ``exo-codmp run --config CFG --duration S --record DIR``
(real time, the deployment entry point: SCHED_FIFO when permitted), and reads its exit status,
its last line and its ``session.json``; ``sim leg --stalls-out`` records the emulator's own
stalls. The nominal scenario injects no fault, so a latched fault is the emulator really
going silent (it reports being starved at that moment: :func:`_explained`), the controller
itself held off the CPU longer than the timeout (its recording skips those periods; the
actuator answers commands only, so its last reply is then that old), or spurious; one
latched before the enable or within 0.1 s after it is a start-up latch.
Prints one JSON line per start (stderr), then one JSON line: ``starts``, ``exit_codes``
(status -> count), ``latched`` (starts with any fault), ``startup_latches``,
``latched_explained_by_emulator_stall``, ``latched_explained_by_controller_stall``,
``controller_stall_max_ms``, ``spurious``, ``enable_failed``, ``ready_after_s``
(first enable tick to every device ready: median, max), the starts in which the emulator
stalled > 10 ms, and the first faults seen. ``--from-log FILE`` recomputes that line from
the per-start lines of an earlier run.

Skips (exit 0, a note) where private network namespaces are unavailable.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import multiprocessing
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

GROUP = "239.74.163.9"
ROOT = Path(__file__).resolve().parent.parent


def _spin() -> None:  # pragma: no cover - a load worker
    x = 0
    while True:
        x += 1


def _config(tmp: Path) -> Path:
    from sim_bench.bench_config import default_model_path

    p = tmp / "exo.toml"
    p.write_text(f"""
rate_hz = 1000.0
realtime = true
[bus]
interface = "udp_multicast"
channel = "{GROUP}"
[actuator]
firmware_timeout_s = 0.025
[guard]
# the guardian has its own benchmark (benchmarks/guard.py); this one counts start-up latches
enabled = false
[reference]
generator = "codmp"
model = "{default_model_path()}"
[reference.options]
ilc_L = 0.5
[controller]
solver = "closed_form"
[safety]
interaction_max_nm = 60.0
""")
    return p


def _wait_first_frame(timeout_s: float) -> bool:
    import can

    bus = can.Bus(interface="udp_multicast", channel=GROUP)
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if bus.recv(timeout=0.05) is not None:
                return True
        return False
    finally:
        bus.shutdown()


def one_start(cfg: Path, tmp: Path, k: int, duration: float) -> dict[str, Any]:
    env = dict(os.environ)
    stalls_p = tmp / f"stalls{k}.json"
    leg = subprocess.Popen([sys.executable, "-m", "exo_codmp", "sim", "leg", "nominal",
                            "--interface", "udp_multicast", "--channel", GROUP,
                            "--duration", "3600", "--stalls-out", str(stalls_p)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                           env=env)
    out: dict[str, Any] = {"start": k}
    try:
        if not _wait_first_frame(60.0):
            out["error"] = "sim leg sent nothing"
            return out
        rec = tmp / f"session{k}"
        try:
            proc = subprocess.run([sys.executable, "-m", "exo_codmp", "run", "--config",
                                   str(cfg), "--duration", str(duration), "--record", str(rec)],
                                  capture_output=True, text=True, env=env, timeout=600,
                                  check=False)
        except subprocess.TimeoutExpired:
            out["error"] = "run did not finish within 600 s"
            return out
        out["rc"] = proc.returncode
        lines = [ln.strip() for ln in proc.stderr.splitlines() if ln.strip()]
        out["last_line"] = lines[-1] if lines else ""
        out["controller_stalls"] = _controller_stalls(rec)
        meta_p = rec / "session.json"
        if meta_p.is_file():
            meta = json.loads(meta_p.read_text())
            out["faults"] = meta.get("faults_detected", [])
            out["startup"] = meta.get("startup", {})
    finally:
        leg.send_signal(signal.SIGTERM)
        try:
            leg.wait(timeout=60)
        except subprocess.TimeoutExpired:
            leg.kill()
            leg.wait()
    if stalls_p.is_file():
        out["emulator_stalls"] = json.loads(stalls_p.read_text())["stalls"]
    return out


#: the safety timeouts of the config below (s): a stale_* fault at t means nothing (fresh)
#: came from the device over about [t - timeout, t]
_TIMEOUTS = {"stale_actuator": 0.01, "stale_interaction_sensor": 0.01, "stale_imu": 0.02}


def _controller_stalls(rec: Path) -> list[dict[str, float]]:
    """Gaps > 5 ms between two ticks of the controller (its own recording's ``time_s``): the
    loop was held off the CPU and skipped those periods."""
    csv_p = rec / "pair1_trial1.csv"
    if not csv_p.is_file():
        return []
    with csv_p.open() as fh:
        rows = csv.DictReader(ln for ln in fh if not ln.startswith("#"))
        t = [float(r["time_s"]) for r in rows]
    return [{"t_s": a, "gap_s": b - a} for a, b in itertools.pairwise(t) if b - a > 5e-3]


def _stalled(fault: dict[str, Any], stalls: list[dict[str, float]]) -> bool:
    """A stall overlapping ``[t - 2 timeout, t]`` of this ``stale_*`` fault."""
    timeout = _TIMEOUTS.get(fault["reason"])
    if timeout is None:
        return False
    tf = fault["t_s"]
    return any(st["t_s"] <= tf and st["t_s"] + st["gap_s"] >= tf - 2.0 * timeout
               for st in stalls)


def _explained(fault: dict[str, Any], stalls: list[dict[str, float]]) -> bool:
    """True if the emulator itself reports being starved when the fault latched: a stall (a
    gap > 5 ms between two of its 1 ms steps, from ``sim leg --stalls-out``, on the same
    CLOCK_MONOTONIC as the controller's times) overlapping ``[t - 2 timeout, t]``. A starved
    emulator falls behind real time (a run of 6-9 ms gaps leaves its replies tens of ms late),
    so the data the controller judged stale was late at its source. Any other latch of a
    ``stale_*`` fault, and every other fault, counts as spurious."""
    return _stalled(fault, stalls)


def _startup_latch(r: dict[str, Any]) -> bool:
    """A fault latched before the enable or within 0.1 s after it."""
    ready = r.get("startup", {}).get("ready_t_s")
    if ready is None:
        return bool(r.get("faults"))
    return any(f["t_s"] - ready < 0.1 for f in r.get("faults", []))


def inside(args: argparse.Namespace) -> int:
    workers: list[multiprocessing.Process] = []
    if not args.no_load:
        n = args.load_procs or os.cpu_count() or 2
        for _ in range(n):
            w = multiprocessing.Process(target=_spin, daemon=True)
            w.start()
            workers.append(w)
    results = []
    try:
        with tempfile.TemporaryDirectory(prefix="exo_codmp_startup_") as td:
            tmp = Path(args.keep) if args.keep else Path(td)
            tmp.mkdir(parents=True, exist_ok=True)
            cfg = _config(tmp)
            for k in range(args.starts):
                r = one_start(cfg, tmp, k, args.duration)
                results.append(r)
                print(json.dumps(r), file=sys.stderr, flush=True)
    finally:
        for w in workers:
            w.terminate()
            w.join()
    print(json.dumps(summarise(results, args)))
    return 0


def summarise(results: list[dict[str, Any]], args: argparse.Namespace) -> dict[str, Any]:
    """The summary line of a set of starts (also recomputed from a log: ``--from-log``)."""
    for r in results:
        if "controller_stalls" not in r and args.keep:
            r["controller_stalls"] = _controller_stalls(Path(args.keep) / f"session{r['start']}")
        r["by_emulator"] = [f for f in r.get("faults", [])
                            if _explained(f, r.get("emulator_stalls", []))]
        # the actuator answers commands only: after the controller itself was held off the
        # CPU for longer than the timeout, its last reply is that old at the next tick
        r["by_controller"] = [f for f in r.get("faults", []) if f not in r["by_emulator"]
                              and _stalled(f, r.get("controller_stalls", []))]
        r["unexplained"] = [f for f in r.get("faults", []) if f not in r["by_emulator"]
                            and f not in r["by_controller"]]
    codes: dict[str, int] = {}
    for r in results:
        codes[str(r.get("rc"))] = codes.get(str(r.get("rc")), 0) + 1
    latched = [r for r in results if r.get("faults")]
    startup = [r for r in latched if _startup_latch(r)]
    to_torque = [r["startup"]["ready_after_s"] for r in results
                 if r.get("startup", {}).get("ready_after_s") is not None]
    summary = {
        "name": "startup", "starts": len(results), "load_procs": 0 if args.no_load else (
            args.load_procs or os.cpu_count()), "duration_s": args.duration,
        "exit_codes": codes, "latched": len(latched), "startup_latches": len(startup),
        "enable_failed": sum(1 for r in results if r.get("rc") == 3),
        "latched_explained_by_emulator_stall": sum(
            1 for r in latched if not r["unexplained"] and r["by_emulator"]),
        "latched_explained_by_controller_stall": sum(
            1 for r in latched if not r["unexplained"] and not r["by_emulator"]),
        "controller_stall_max_ms": max((st["gap_s"] * 1e3 for r in results
                                        for st in r.get("controller_stalls", [])), default=None),
        "spurious": sum(1 for r in latched if r.get("unexplained")),
        "starts_with_emulator_stalls_over_10ms": sum(
            1 for r in results if any(st["gap_s"] > 0.01 for st in r.get("emulator_stalls", []))),
        "ready_after_s": {"median": statistics.median(to_torque) if to_torque else None,
                          "max": max(to_torque) if to_torque else None},
        "first_faults": [r["faults"][:2] for r in latched][:10],
        "errors": [r["error"] for r in results if "error" in r],
    }
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    p.add_argument("--starts", type=int, default=50)
    p.add_argument("--duration", type=float, default=1.0)
    p.add_argument("--load-procs", type=int, default=0)
    p.add_argument("--no-load", action="store_true")
    p.add_argument("--keep", default=None, metavar="DIR",
                   help="write the session recordings under DIR (default: a temporary folder)")
    p.add_argument("--from-log", default=None, metavar="FILE",
                   help="recompute the summary from the per-start lines of an earlier run")
    p.add_argument("--inside", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.from_log:
        lines = Path(args.from_log).read_text().splitlines()
        results = [json.loads(ln) for ln in lines if ln.startswith('{"start"')]
        print(json.dumps(summarise(results, args)))
        return 0
    if args.inside:
        return inside(args)
    sys.path.insert(0, str(ROOT))
    from sim_bench.netns import netns_available, netns_command

    ok, why = netns_available()
    if not ok:
        print(f"skipped: no private network namespace ({why})")
        return 0
    argv2 = [sys.executable, str(Path(__file__).resolve()), "--inside",
             "--starts", str(args.starts), "--duration", str(args.duration),
             "--load-procs", str(args.load_procs)] + (["--no-load"] if args.no_load else []) + (
                 ["--keep", str(Path(args.keep).resolve())] if args.keep else [])
    return subprocess.run(netns_command(argv2), check=False).returncode


if __name__ == "__main__":
    sys.exit(main())
