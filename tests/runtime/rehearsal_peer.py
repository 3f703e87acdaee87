"""Run INSIDE a private network namespace (tests/runtime/test_runtime_bringup.py starts it
through ``sim_bench.netns.run_in_netns``): execute one rehearsal block of docs/deploying.md
line by line, as its prose tells a person to.

A block is the ```sh fence after a ``<!-- rehearsal: NAME ... -->`` comment. Each line is one
command: ``exo-codmp ...`` runs as ``python -m exo_codmp ...`` (this interpreter, so the
tree under test), in a working folder where ``docs/`` is the repository's. A line ending in
``&`` starts in the background and the next line waits for its ``... running ...`` line (the
prose: "wait for ... running ..."); ``run ... --check`` runs to its end; a plain ``run`` runs
until its status line has counted ``--walk-s`` seconds of session, then gets SIGINT (Ctrl-C).
At the end the background emulators get SIGINT (``kill -INT %1``). Prints ONE JSON line.

The figures are computed here from the recording's CSV with the csv module and numpy (not
the package's dataset reader): tracking error ``knee_p1_deg - knee_ref_deg`` while
``safety_state`` is 2 (active); cuff torque RMS per gait cycle (between rows flagged
``heel_strike_p1``, cycles wholly active); ticks at the torque limit (``|tau_cmd_nm|`` within
0.01 N m of ``tau_limit_nm``) after the first 5 s of the session.

A session that ends with a stale-data fault or the bus guardian's stop is the shared machine's
(an emulator or ``run`` stalled past a 10 ms timeout: the safety reacting as it must) and is
retried, up to ``--attempts``; every attempt is reported.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
_BLOCK = re.compile(r"<!-- rehearsal: (\S+)[^\n]*-->\s*\n```sh\n(.*?)\n```", re.S)
_STATUS = re.compile(r"^\s*(\d+\.\d) s\s+([a-z_]+)\s+tau", re.M)
SETTLE_S = 5.0
LIMIT_TOL_NM = 0.01


def rehearsal_blocks(text: str) -> dict[str, list[str]]:
    """``{name: [command line, ...]}`` of the rehearsal blocks of a Markdown text."""
    return {m.group(1): [ln.strip() for ln in m.group(2).splitlines() if ln.strip()]
            for m in _BLOCK.finditer(text)}


#: For a measurement over seeds and scenarios (never in the test): ``--leg-seed``,
#: ``--leg-scenario`` change the documented ``sim leg`` line.
LEG_CHANGES: dict[str, str] = {}


def _argv(line: str) -> list[str]:
    words = shlex.split(line.removesuffix("&").strip())
    assert words[0] == "exo-codmp", line
    argv = [sys.executable, "-m", "exo_codmp", *words[1:]]
    if words[1:3] == ["sim", "leg"]:
        if "scenario" in LEG_CHANGES:
            argv[argv.index("leg") + 1] = LEG_CHANGES["scenario"]
        if "seed" in LEG_CHANGES:
            argv += ["--seed", LEG_CHANGES["seed"]]
    return argv


def _text(path: Path) -> str:
    return path.read_text(errors="replace").replace("\r", "\n") if path.exists() else ""


def _wait_for(pred: Any, proc: subprocess.Popen[Any], timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        if proc.poll() is not None:
            return bool(pred())
        time.sleep(0.05)
    return False


def session_figures(csv_path: Path) -> dict[str, Any]:
    with open(csv_path, newline="") as f:
        rows = list(csv.reader(line for line in f if not line.startswith("#")))
    head = rows[0]
    data = np.array([[float(x) for x in r] for r in rows[1:] if len(r) == len(head)])
    c = {k: data[:, i] for i, k in enumerate(head)}
    t = c["time_s"] - c["time_s"][0]
    active = c["safety_state"] == 2
    err = c["knee_p1_deg"] - c["knee_ref_deg"]
    late = active & (t >= SETTLE_S)
    at_limit = np.abs(c["tau_cmd_nm"]) >= c["tau_limit_nm"] - LIMIT_TOL_NM
    strikes = np.flatnonzero(c["heel_strike_p1"] > 0.5)
    tau_i = c["interaction_torque_nm"]
    per_cycle = [float(np.sqrt(np.mean(tau_i[a:b] ** 2)))
                 for a, b in itertools.pairwise(strikes) if active[a:b].all()]
    ratio = (float(np.sqrt(np.mean(np.square(per_cycle[-5:])))
                   / np.sqrt(np.mean(np.square(per_cycle[:5])))) if len(per_cycle) >= 10
             else None)
    return {
        "rows": int(t.size), "session_s": float(t[-1]), "active_s": float(active.sum() * 1e-3),
        "tracking_rmse_deg": float(np.sqrt(np.mean(err[active] ** 2))) if active.any()
        else None,
        "tracking_rmse_after_5s_deg": float(np.sqrt(np.mean(err[late] ** 2))) if late.any()
        else None,
        "interaction_rms_per_cycle_nm": [round(v, 3) for v in per_cycle],
        "interaction_last5_over_first5": ratio,
        "at_limit_after_5s_s": float((late & at_limit).sum() * 1e-3),
        "at_limit_first_5s_s": float((active & (t < SETTLE_S) & at_limit).sum() * 1e-3),
        "max_abs_tau_cmd_nm": float(np.max(np.abs(c["tau_cmd_nm"]))),
        "tau_limit_max_nm": float(np.max(c["tau_limit_nm"])),
    }


def _last_line(text: str) -> str:
    lines = [ln for ln in text.splitlines() if ln.strip()]
    return lines[-1] if lines else ""


def one_attempt(lines: list[str], work: Path, walk_s: float) -> dict[str, Any]:
    work.mkdir(parents=True)
    (work / "docs").symlink_to(REPO / "docs")
    out: dict[str, Any] = {"background": [], "steps": []}
    background: list[tuple[subprocess.Popen[Any], Path, list[str]]] = []
    try:
        for k, line in enumerate(lines):
            argv = _argv(line)
            log = work / f"step{k}.err"
            if line.endswith("&"):
                with open(log, "w") as err:
                    proc = subprocess.Popen(argv, cwd=work, stdout=subprocess.DEVNULL,
                                            stderr=err)
                background.append((proc, log, argv))
                up = _wait_for(lambda log=log: " running " in _text(log), proc, 120.0)
                if not up:
                    out["error"] = f"no 'running' line from {line!r}: {_text(log)[-400:]}"
                    return out
            elif "--check" in argv:
                res = subprocess.run(argv, cwd=work, capture_output=True, text=True,
                                     timeout=180)
                out["steps"].append({"line": line, "rc": res.returncode, "stdout": res.stdout,
                                     "last_line": _last_line(res.stderr)})
            else:
                with open(log, "w") as err:
                    proc = subprocess.Popen(argv, cwd=work, stdout=subprocess.DEVNULL,
                                            stderr=err)

                def walked(log: Path = log) -> bool:
                    times = [float(m.group(1)) for m in _STATUS.finditer(_text(log))]
                    return bool(times) and times[-1] >= walk_s

                reached = _wait_for(walked, proc, walk_s + 180.0)
                sent = False
                if proc.poll() is None:
                    proc.send_signal(signal.SIGINT)  # Ctrl-C
                    sent = True
                rc = proc.wait(timeout=120)
                text = _text(log)
                status = _STATUS.findall(text)
                step: dict[str, Any] = {
                    "line": line, "rc": rc, "sigint_sent": sent, "walked": reached,
                    "last_status": list(status[-1]) if status else None,
                    "last_line": _last_line(text),
                    "stop_lines": [ln for ln in text.splitlines()
                                   if ln.startswith(("SIGINT:", "second signal:", "stopped ("))],
                }
                if "--record" in argv:
                    rec = work / argv[argv.index("--record") + 1]
                    trial = rec / "pair1_trial1.csv"
                    step["figures"] = session_figures(trial) if trial.exists() else None
                out["steps"].append(step)
    finally:
        for proc, log, argv in reversed(background):  # kill -INT %2 %1
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                rc = proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait()
            text = _text(log)
            lines = [ln for ln in text.splitlines() if ln]
            out["background"].append({"argv": argv[3:], "rc": rc, "lines": lines[-3:],
                                      "first_line": lines[0] if lines else ""})
    return out


def _machine_stall(attempt: dict[str, Any]) -> bool:
    """The session ended on a stale-data fault or the guardian's stop: the machine's load."""
    runs = [s for s in attempt.get("steps", []) if "sigint_sent" in s]
    if not runs:
        return False
    last = runs[-1]["last_line"]
    return (runs[-1]["rc"] == 4 and "(stale_" in last) or (
        runs[-1]["rc"] == 1 and "bus guardian" in last)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("block")
    ap.add_argument("--workdir", required=True)
    ap.add_argument("--walk-s", type=float, default=30.0)
    ap.add_argument("--attempts", type=int, default=3)
    ap.add_argument("--leg-seed", default=None)
    ap.add_argument("--leg-scenario", default=None)
    args = ap.parse_args()
    from exo_codmp.hw.bus import in_private_netns

    if not in_private_netns():
        print(json.dumps({"error": "not in a loopback-only network namespace"}))
        return 3
    lines = rehearsal_blocks((REPO / "docs/deploying.md").read_text())[args.block]
    if args.leg_seed is not None:
        LEG_CHANGES["seed"] = args.leg_seed
    if args.leg_scenario is not None:
        LEG_CHANGES["scenario"] = args.leg_scenario
    attempts = []
    for k in range(args.attempts):
        attempts.append(one_attempt(lines, Path(args.workdir) / f"attempt{k}", args.walk_s))
        if not _machine_stall(attempts[-1]):
            break
    print(json.dumps({"lines": lines, "attempts": attempts,
                      "load": os.getloadavg()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
