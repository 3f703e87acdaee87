"""``exo-codmp record``: record a three-legged walking trial from the rig's CAN sensors.

``exo-codmp record --config rig.toml --out DATASET --pair K --trial N [--duration S]``

Samples the rig's sensors (see :mod:`exo_codmp.runtime.acquisition`) until ``--duration``
seconds after the first frame, until the rig has been silent for ``stop_after_silence_s``, or
until SIGINT/SIGTERM, into a new trial of ``DATASET`` (created with the config's
``[[participants]]`` if it does not exist). The trial is streamed: its CSV and its
``[[trials]]`` entry (``status = "recording"``) are written before the first sample, the
samples are appended as they are taken (from the loop's idle time, every 0.25 s, fsync'd
every second: a crash loses at most about the last half second), and a clean stop completes
the entry
(``status = "complete"``, samples, duration, stop reason). Earlier trials' files are never
touched. Then it prints what the dataset reader finds in the trial (heel strikes and cycles
per participant). A progress line is kept up to date on stderr.

Exit status (:mod:`exo_codmp.cli.exit_codes`): 0 the trial was recorded and the recording
ended on ``--duration`` or the rig's silence; 3 nothing answered (no frame within
``--timeout``: nothing written); 130/143 recorded and stopped cleanly on SIGINT/SIGTERM; 2 a bad
argument, configuration or dataset. The last line names the outcome.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

from exo_codmp.cli.exit_codes import ExitCode, finish, signal_from_reason
from exo_codmp.errors import InputError
from exo_codmp.output_contract import FORCE_HELP

__all__ = ["record_trial", "register", "run"]


def register(subparsers: argparse._SubParsersAction[Any]) -> None:
    p = subparsers.add_parser(
        "record",
        help="record a three-legged trial from the rig's CAN sensors into a dataset",
        description="Record the rig's knee encoders, load cell, IMU yaw and smart shoes "
        "through the CAN drivers into a new trial of a dataset (format v1), streamed to disk "
        "as it is taken (a crash loses at most the last second), until --duration, "
        "the rig's silence or SIGINT/SIGTERM; then print the heel strikes and cycles found in "
        "the trial. Earlier trials are never touched. Exit status: 0 recorded, 3 no frame "
        "within --timeout (nothing written), 130/143 recorded and stopped on SIGINT/SIGTERM, "
        "2 a bad argument, configuration or dataset.",
    )
    p.add_argument("--config", required=True, metavar="TOML", help="rig configuration")
    p.add_argument("--out", required=True, metavar="DATASET",
                   help="dataset folder: an existing dataset gets the trial appended; an "
                   "absent or empty folder becomes a new dataset; anything else is refused "
                   "(docs/outputs.md)")
    p.add_argument("--force", action="store_true", help=FORCE_HELP)
    p.add_argument("--pair", type=int, required=True, metavar="K",
                   help="pair number of the trial (a pair of the dataset's [[participants]])")
    p.add_argument("--trial", type=int, required=True, metavar="N",
                   help="trial number (new for this pair)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="stop S seconds after the first frame (default: when the rig stops)")
    p.add_argument("--timeout", type=float, default=30.0, metavar="S",
                   help="give up if no frame arrives within S seconds (default 30 s)")
    p.set_defaults(func=run)


class _Progress:
    def __init__(self, stream: Any, every_s: float = 0.2) -> None:
        self.stream = stream
        self.every_s = every_s
        self.last = -math.inf
        self.shown = False

    def __call__(self, t_s: float, rec: Any, *, force: bool = False) -> None:
        if not force and t_s - self.last < self.every_s:
            return
        self.last = t_s
        self._show(t_s - rec.t_first_s if not math.isnan(rec.t_first_s) else 0.0, rec)

    def _show(self, elapsed_s: float, rec: Any) -> None:
        msg = (f"\rrecording: {elapsed_s:7.2f} s  {rec.samples} samples  {rec.frames()} "
               f"frames  {rec.lost()} lost" if not math.isnan(rec.t_first_s)
               else "\rwaiting for the rig's first frame...")
        self.stream.write(msg + "   ")
        self.stream.flush()
        self.shown = True

    def final(self, rec: Any) -> None:
        """The last line: the trial's duration (first to last frame) and its samples."""
        self._show(rec.duration_s, rec)

    def done(self) -> None:
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()


def record_trial(
    rec: Any,
    *,
    clock: Any,
    duration_s: float | None,
    timeout_s: float,
    progress: Any = None,
    handle_signals: bool = True,
    stream: Any = None,
) -> str:
    """Run the acquisition loop until done; return why it stopped. ``stream`` (a
    :class:`exo_codmp.runtime.stream.TrialStream`) is pumped while the loop waits, and
    caught up from the tick if the loop has no idle time left."""
    from exo_codmp.runtime.loop import FixedRateLoop
    from exo_codmp.runtime.stream import CATCH_UP_EVERY

    cfg = rec.config
    loop: FixedRateLoop
    t_start = clock.now()

    ticks = 0

    def tick(t_s: float, dt_s: float) -> None:
        nonlocal ticks
        rec.tick(t_s, dt_s)
        ticks += 1
        if stream is not None and ticks % CATCH_UP_EVERY == 0:
            stream.catch_up(t_s)
        if progress is not None:
            progress(t_s, rec)
        if math.isnan(rec.t_first_s):
            if t_s - t_start > timeout_s:
                loop.request_stop("timeout")
            return
        if duration_s is not None and t_s - rec.t_first_s >= duration_s:
            loop.request_stop("duration")
        elif rec.silent_for(t_s) > cfg.stop_after_silence_s:
            loop.request_stop("rig silent")

    loop = FixedRateLoop(tick, rate_hz=cfg.sample_rate_hz, clock=clock,
                         handle_signals=handle_signals,
                         idle=stream.pump if stream is not None else None)
    res = loop.run()
    return res.stop_reason


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from exo_codmp._atomic import atomic_write_text
    from exo_codmp.dataset import (
        abandon_trial,
        begin_trial,
        finish_trial,
        load_dataset,
        write_dataset,
    )
    from exo_codmp.hw import CanNode, open_bus
    from exo_codmp.output_contract import claim_output
    from exo_codmp.runtime.acquisition import RigRecorder, load_rig_config
    from exo_codmp.runtime.clock import MonotonicClock
    from exo_codmp.runtime.recorder import session_json_text
    from exo_codmp.runtime.stream import TrialStream

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"must be > 0, got {args.duration}", key="--duration")
    cfg = load_rig_config(args.config)
    out = Path(args.out)
    # the output contract: append to a dataset, create one in an absent or empty folder,
    # refuse anything else (--force: move it aside first); then only the new trial's CSV
    # and its entry are written (streamed)
    claim = claim_output(out, command="record", kind="dataset", force=args.force)
    if claim.state != "dataset":
        if not cfg.participants:
            raise InputError(f"{out} is not a dataset and the config has no [[participants]] "
                             "to create it with", source=args.config, key="participants")
        write_dataset(claim, name=out.resolve().name, participants=list(cfg.participants),
                      trials=[])
    ds = load_dataset(out)
    if args.pair not in ds.pairs:
        raise InputError(f"unknown pair {args.pair}", source=ds.toml_path, key="participants")
    if any(t.pair == args.pair and t.trial == args.trial for t in ds.trials):
        raise InputError(f"pair {args.pair} trial {args.trial} exists already",
                         source=ds.toml_path, key="trials")
    bus = open_bus(**cfg.bus.kwargs())
    node = CanNode(bus, owns_bus=True, send_errors="count")
    progress = _Progress(sys.stderr)
    stream = None
    try:
        rec = RigRecorder(node, cfg)
        columns = rec.stream_columns()
        yaw0 = cfg.yaw0_deg if "force_n" in columns else None
        comment = "recorded by exo-codmp record"
        _, csv_path = begin_trial(out, pair=args.pair, trial=args.trial, columns=columns,
                                  yaw0_deg=yaw0, comments=(comment,))
        stream = TrialStream(rec.recorder, csv_path, columns, ready=lambda: rec.samples)
        reason = record_trial(rec, clock=MonotonicClock(), duration_s=args.duration,
                              timeout_s=args.timeout, progress=progress, stream=stream)
        progress.final(rec)
    finally:
        progress.done()
        node.close()
        rows = stream.close() if stream is not None else 0
    if rows == 0:
        abandon_trial(out, pair=args.pair, trial=args.trial)
        return finish("record", ExitCode.ENABLE_FAILED,
                      f"no frame from the rig ({reason}); nothing written", stopped=True)
    cols = rec.columns()
    finish_trial(out, pair=args.pair, trial=args.trial, samples=rows,
                 duration_s=float(cols["time_s"][-1]), stop_reason=reason,
                 columns=cols if tuple(cols) != columns else None,
                 comments=(comment,))
    session = {"stop_reason": reason, "samples": rows, "frames": rec.frames(),
               "frames_lost": rec.lost(), "sample_rate_hz": cfg.sample_rate_hz}
    atomic_write_text(csv_path.with_suffix(".session.json"), session_json_text(session))
    proc = load_dataset(out).process_trial(args.pair, args.trial)
    print(f"wrote {csv_path} ({rows} samples, {cols['time_s'][-1]:.2f} s, stopped: "
          f"{reason})", file=sys.stderr)
    for role in ("P1", "P2"):
        hs = proc.heel_strikes_s.get(role)
        print(f"  {role}: {0 if hs is None else len(hs)} heel strikes, "
              f"{len(proc.cycles.get(role, []))} cycles", file=sys.stderr)
    for w in proc.warnings:
        print(f"  warning: {w}", file=sys.stderr)
    sig = signal_from_reason(reason)
    return finish("record", ExitCode.OK if sig is None else sig,
                  f"pair {args.pair} trial {args.trial} written, {rec.samples} samples; "
                  f"{reason}", stopped=True)
