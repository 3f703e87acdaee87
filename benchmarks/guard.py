"""The bus guardian's stop latency over real kills of ``exo-codmp run`` (issue 14 item 4).

    python3 benchmarks/guard.py [--kills 20] [--max-attempts 40] [--seed 0]

Inside a private network namespace (loopback only, ``sim_bench.netns``), over udp_multicast:
``exo-codmp sim leg nominal --firmware-timeout 0`` (a unit whose CAN timeout is off),
``exo-codmp run`` (which starts ``exo-codmp guard`` beside itself, 3 missed periods at 1 kHz)
and an observer (``tests/runtime/guard_peer.py``) that SIGKILLs ``run`` 2-3 s into each walk,
with a torque above 1 N m applied. Latency = the observer's kernel receive time of the first
reply showing zero torque minus (its receive time of the last command + 3 periods): how long
after the deadline the unit's torque was 0. Also counted: "live trips", where the guardian
stopped a controller that was alive but had sent no command for more than 3 periods (a stall
of its own on this machine); they are not kills and are retried.

Prints one JSON line per attempt and a summary line (``name`` guard_stop_latency,
``median_ms``, ``worst_ms``, ``kills``, ``live_trips``, ``gap_before_first_exit_ms_min``:
the shortest silence before any exit frame the guardian sent). Skips (exit 0, a note)
without namespaces.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from sim_bench.netns import netns_available, run_in_netns

PEER = Path(__file__).resolve().parents[1] / "tests" / "runtime" / "guard_peer.py"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--kills", type=int, default=20)
    p.add_argument("--max-attempts", type=int, default=0, help="default: 2 x kills")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    ok, why = netns_available()
    if not ok:
        print(f"skipped: no private network namespace ({why})")
        return 0
    attempts = args.max_attempts or 2 * args.kills
    with tempfile.TemporaryDirectory() as tmp:
        proc = run_in_netns([sys.executable, str(PEER), "guard", "--kills", str(args.kills),
                             "--max-attempts", str(attempts), "--seed", str(args.seed),
                             "--workdir", tmp], timeout=60 + 40 * attempts)
    if proc.returncode != 0:
        print(proc.stderr[-3000:], file=sys.stderr)
        return 1
    recs = json.loads(proc.stdout.strip().splitlines()[-1])["kills"]
    for r in recs:
        r.pop("log", None)
        print(json.dumps(r))
    kills = [r for r in recs if not r.get("live_trip") and "error" not in r]
    lat = [r["zero_after_deadline_ms"] for r in kills if r.get("zero_after_deadline_ms")
           is not None]
    gaps = [r["gap_before_first_exit_ms"] for r in recs
            if r.get("gap_before_first_exit_ms") is not None]
    summary = {
        "name": "guard_stop_latency",
        "kills": len(kills),
        "stopped": len(lat),
        "live_trips": sum(1 for r in recs if r.get("live_trip")),
        "errors": sum(1 for r in recs if "error" in r),
        "median_ms": statistics.median(lat) if lat else None,
        "worst_ms": max(lat) if lat else None,
        "gap_before_first_exit_ms_min": min(gaps) if gaps else None,
        "guard_exit_status": sorted({r.get("guard_rc") for r in kills}, key=str),
    }
    print(json.dumps(summary))
    return 0 if kills and len(lat) == len(kills) else 1


if __name__ == "__main__":
    sys.exit(main())
