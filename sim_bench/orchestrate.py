"""Run orchestration of ``exo-codmp bench``: the deployable controller against the bench.

The controller is exactly what ``exo-codmp run`` deploys (:class:`exo_codmp.runtime.ExoController`)
talking CAN to the bench's emulated actuator and sensors (:class:`sim_bench.Bench`).
:func:`run_bench` runs both in one process over python-can ``virtual`` or the in-process
``lockstep`` transport (lockstep in simulated time, or paced on the wall clock);
:func:`run_two_process` runs the bench in a child process (``python -m sim_bench.orchestrate
--bench-process``) over a real transport in real time. Both return a :class:`BenchRun` whose
summary :mod:`sim_bench.scoring` builds the same way for every bus. A :class:`Progress` line
on a text stream (the CLI: stderr) tells how far a run is.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from exo_codmp.errors import ExoCodmpError, InputError
from exo_codmp.output_contract import OutputClaim, claim_output, output_file
from sim_bench.bench_config import BENCH, bench_runtime_config, default_model_path
from sim_bench.scoring import checks, miss_breakdown, reference_shift, summarize

__all__ = ["BenchRun", "Progress", "TruthLog", "bench_process_main", "check_can_log_name",
           "open_can_log", "run_bench", "run_two_process"]


class Progress:
    """A context manager printing, every ``period_s`` of wall-clock time (default
    :attr:`BenchSettings.progress_period_s`), how far a run is: ``bench NAME: 12.0 / 60.0 s
    (20 %), 10.9x real time``. On a terminal it rewrites one line (``\\r``) and clears it
    at the end; otherwise it writes plain lines. A daemon thread reads ``sim_time_s()`` (the
    run's time so far); the control tick does no work for it. ``stream`` None: nothing."""

    def __init__(self, stream: Any, label: str, duration_s: float,
                 sim_time_s: Callable[[], float], period_s: float | None = None) -> None:
        self._stream = stream
        self._label = label
        self._duration_s = duration_s
        self._sim_time_s = sim_time_s
        self._period_s = BENCH.progress_period_s if period_s is None else period_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self._width = 0

    def line(self, sim_s: float, wall_s: float) -> str:
        """The progress text at ``sim_s`` simulated after ``wall_s`` of wall-clock time."""
        pct = 100.0 * sim_s / self._duration_s if self._duration_s > 0 else 0.0
        rate = f", {sim_s / wall_s:.1f}x real time" if wall_s > 0 else ""
        return (f"bench {self._label}: {sim_s:.1f} / {self._duration_s:g} s "
                f"({pct:.0f} %){rate}")

    def _write(self, text: str) -> None:
        stream = self._stream
        if self._tty:
            stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
        else:
            stream.write(text + "\n")
        stream.flush()

    def _run(self, t0: float) -> None:
        while not self._stop.wait(self._period_s):
            self._write(self.line(self._sim_time_s(), time.monotonic() - t0))

    def __enter__(self) -> Progress:
        if self._stream is not None:
            self._thread = threading.Thread(target=self._run, args=(time.monotonic(),),
                                            name="bench-progress", daemon=True)
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join()
        self._thread = None
        if self._tty and self._width:  # clear the line for what follows
            self._stream.write("\r" + " " * self._width + "\r")
            self._stream.flush()


@dataclass
class BenchRun:
    """What one run produced: the summary dict, and the per-tick arrays for plots."""

    summary: dict[str, Any]
    arrays: dict[str, np.ndarray]


class TruthLog:
    """The bench's ground truth (:meth:`sim_bench.Bench.truth`) per tick, up to a capacity;
    :meth:`arrays` gives the :attr:`names` columns as float64 arrays."""

    names = ("t_s", "knee_exo_rad", "knee_human_rad", "interaction_nm", "actuator_torque_nm",
             "gait_cycles", "walker_knee_ref_rad", "walker_phase_rad")

    def __init__(self, n: int) -> None:
        self.n = 0
        self.capacity = n
        # one BenchTruth per tick (appending costs a tenth of writing an array row); arrays()
        # turns the named fields into float64 columns
        self._rows: list[tuple[Any, ...]] = []
        self._append = self._rows.append

    def sample(self, bench: Any) -> None:
        if self.n >= self.capacity:
            return
        self._append(bench.truth())
        self.n += 1

    def arrays(self) -> dict[str, np.ndarray]:
        from sim_bench.bench import BenchTruth

        idx = [BenchTruth._fields.index(k) for k in self.names]
        a = np.array([[row[i] for i in idx] for row in self._rows],
                     dtype=np.float64).reshape(len(self._rows), len(self.names))
        return {k: a[:, i].copy() for i, k in enumerate(self.names)}


def _claim(out: str | os.PathLike[str] | OutputClaim | None,
           kind: Any) -> OutputClaim | None:
    if out is None or isinstance(out, OutputClaim):
        return out
    return claim_output(out, command="bench", kind=kind)


def run_bench(
    scenario: Any,
    *,
    model_path: Path | None = None,
    realtime: bool = False,
    can_log: str | OutputClaim | None = None,
    record_dir: Path | OutputClaim | None = None,
    channel: str | None = None,
    twin: bool = True,
    bus: str = "virtual",
    progress: Any = None,
    settings: Any = None,
) -> BenchRun:
    """Run the controller against the bench in one process over python-can ``virtual``
    (default) or the in-process ``lockstep`` transport (:class:`sim_bench.transports.LockstepBus`:
    the same frames, without python-can's per-frame deep copy).

    Parameters
    ----------
    scenario:
        A loaded :class:`sim_bench.Scenario`.
    realtime:
        Pace the loop on the wall clock (default: lockstep, simulated time).
    can_log:
        Write every frame the controller sends and receives with python-can's logger
        (``.asc``, ``.blf``, ``.log``, ``.csv``...); a path or a claim (the output contract,
        ``docs/outputs.md``: a path is claimed as command ``bench``). The log is written
        beside it and swapped in when the run ends.
    record_dir:
        Write the session recording (dataset format + session.json) there (a path, claimed
        as command ``bench``, or a claim).
    twin:
        For a sensor-spike scenario, also run the same seed without the spike (lockstep only)
        and report how much the reference moved in the next gait cycle.
    bus:
        ``"virtual"`` (python-can's virtual bus, the default) or ``"lockstep"``.
    progress:
        A text stream (e.g. ``sys.stderr``) for the progress line (:class:`Progress`), or
        None (default) for none.
    settings:
        The controller's :class:`~sim_bench.bench_config.BenchSettings` (None: :data:`BENCH`;
        a population's tuning runs pass others).
    """
    import can

    from sim_bench.transports import LOCKSTEP_INTERFACE, LockstepBus

    if bus not in ("virtual", "lockstep"):
        raise InputError(f"unknown in-process bus {bus!r} (virtual, lockstep)", key="bus")

    from exo_codmp.runtime.clock import LockstepClock, MonotonicClock
    from exo_codmp.runtime.controller import ExoController, RecoveryConfig
    from exo_codmp.runtime.loop import FixedRateLoop
    from exo_codmp.runtime.stream import begin_session, finish_claimed_session
    from sim_bench import Bench

    model = model_path if model_path is not None else default_model_path()
    ch = channel or f"exo_codmp_bench_{os.getpid()}_{id(scenario):x}"
    n_ticks = round(scenario.duration_s / scenario.dt_s)
    listeners: list[Any] = []
    log_claim = _claim(can_log, "file")
    rec_claim = _claim(record_dir, "dir")
    with tempfile.TemporaryDirectory(prefix="exo_codmp_bench_") as tmp, \
            contextlib.ExitStack() as log_files:
        if log_claim is not None:
            listeners.append(open_can_log(str(log_files.enter_context(output_file(log_claim)))))
        cfg = bench_runtime_config(scenario, model, Path(tmp), channel=ch, settings=settings)
        if bus == "lockstep":
            bench = Bench(scenario, channel=ch, interface=LOCKSTEP_INTERFACE,
                          lockstep=not realtime)
            host_bus: can.BusABC = LockstepBus(channel=ch, preserve_timestamps=False)
        else:
            bench = Bench(scenario, channel=ch, interface="virtual", lockstep=not realtime)
            host_bus = can.Bus(interface="virtual", channel=ch, preserve_timestamps=False)
        ctl = None
        session = None
        finished = False
        try:
            ctl = ExoController.from_config(
                cfg, bus=host_bus, recovery=RecoveryConfig(auto_reenable=True),
                listeners=tuple(listeners))
            if rec_claim is not None:
                # streamed into --record's folder from the loop's idle time (a crash keeps
                # the rows so far); the manifest is written at the clean stop
                rec_claim.make_room()
                session = begin_session(rec_claim.path, _recorder(ctl),
                                        name=f"bench {scenario.name}",
                                        comments=(f"recorded by exo-codmp bench "
                                                  f"{scenario.name}",))
            truth = TruthLog(n_ticks + 8)
            mono = MonotonicClock() if realtime else None

            def advance(dt_s: float) -> None:
                bench.step(dt_s)
                truth.sample(bench)

            clock: Any
            if realtime:
                assert mono is not None
                wall_clock = mono
                t_origin = wall_clock.now()

                class _Paced(LockstepClock):
                    def sleep_until(self, t_s: float) -> None:
                        super().sleep_until(t_s)
                        wall_clock.sleep_until(t_origin + t_s)

                clock = _Paced(advance, max_dt_s=scenario.dt_s)
            else:
                clock = LockstepClock(advance, max_dt_s=scenario.dt_s)
            period = scenario.dt_s
            loop = FixedRateLoop(ctl.tick, rate_hz=1.0 / period, clock=clock,
                                 realtime=realtime, capacity=n_ticks + 8,
                                 idle=session.pump if session is not None else None)
            stop_info: dict[str, Any] = {}

            def on_stop(reason: str) -> None:
                stop_info.update(ctl.stop_sequence(clock, period))
                stop_info["reason"] = reason

            loop.on_stop = on_stop
            ctl.start(0.0)
            with Progress(progress, f"{scenario.name} over {bus}", scenario.duration_s,
                          lambda: bench.t_s):
                res = loop.run(duration_s=scenario.duration_s)
            s = ctl.summary()
            link = bench.link.counters
            summary = summarize(scenario, s, _recording(ctl), truth.arrays(), res, stop_info,
                                faults_injected=bench.faults_injected(),
                                frames_lost=link.dropped_loss + link.dropped_silence,
                                enable_failed=ctl.enable_failed,
                                actuator_timeout_s=ctl.monitor.config.actuator_timeout_s)
            summary["bus"] = bus
            recorded = _recording(ctl)
            arrays = {**recorded, **{f"truth_{k}": v for k, v in truth.arrays().items()}}
            if session is not None and rec_claim is not None:
                session.finish(str(stop_info.get("reason", res.stop_reason)),
                               {**summary, "config": _config_dict(cfg)})
                finish_claimed_session(rec_claim)  # the folder is now bench's output
            finished = True
        finally:
            if session is not None and not finished:
                session.stream.close()  # the rows so far stay on disk, the entry "recording"
            if ctl is not None:
                ctl.close()
            host_bus.shutdown()
            bench.close()
            for lis in listeners:
                lis.stop()
    if twin and not realtime and any(f.kind == "sensor_spike" for f in scenario.faults):
        clean = scenario.with_changes(faults=tuple(f for f in scenario.faults
                                                   if f.kind != "sensor_spike"))
        other = run_bench(clean, model_path=model, twin=False, bus=bus, progress=progress,
                          settings=settings)
        summary["reference_shift_deg"] = reference_shift(scenario, arrays, other.arrays)
    summary["checks"] = checks(scenario, summary, as_fast_as_possible=(
        bus == "lockstep" and not realtime))
    return BenchRun(summary, arrays)


def _recorder(ctl: Any) -> Any:
    """The controller's session recorder (``bench_runtime_config`` always records)."""
    rec = ctl.recorder
    if rec is None:
        raise RuntimeError("the bench's controller has no recorder")
    return rec


def _recording(ctl: Any) -> dict[str, np.ndarray]:
    """The session columns a bench run recorded."""
    return dict(_recorder(ctl).column_dict())


def _config_dict(cfg: Any) -> dict[str, Any]:
    import dataclasses

    return dataclasses.asdict(cfg)


def check_can_log_name(path: str) -> None:
    """Refuse a ``--can-log`` name whose suffix python-can cannot write (before any run)."""
    from can.io.logger import MESSAGE_WRITERS

    suffixes = [s.lower() for s in Path(path).suffixes]
    if suffixes and suffixes[-1] == ".gz":
        suffixes = suffixes[:-1]
    if not suffixes or suffixes[-1] not in MESSAGE_WRITERS:
        known = ", ".join(sorted(MESSAGE_WRITERS))
        raise InputError(f"unknown CAN log format {''.join(Path(path).suffixes) or '(none)'!r}"
                         f" for {path!r} (python-can writes {known}; add .gz to compress)",
                         key="--can-log")


def open_can_log(path: str) -> Any:
    """``can.Logger(path)``; a name python-can refuses is the user's mistake (one line)."""
    import can

    check_can_log_name(path)
    try:
        return can.Logger(path)
    except ValueError as err:
        raise InputError(f"{err}", key="--can-log") from err
    except OSError as err:
        raise InputError(f"cannot write {path!r}: {err.strerror or err}",
                         key="--can-log") from err


def bench_process_main(argv: list[str]) -> int:
    """Child process: the bench alone in real time on a shared bus; writes its truth log."""
    p = argparse.ArgumentParser(prog="sim_bench.orchestrate --bench-process")
    p.add_argument("--scenario", required=True)
    p.add_argument("--interface", required=True)
    p.add_argument("--channel", required=True)
    p.add_argument("--duration", type=float, required=True)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--truth-out", required=True)
    a = p.parse_args(argv)
    from exo_codmp.runtime.clock import MonotonicClock
    from exo_codmp.runtime.loop import gc_frozen, realtime_priority
    from sim_bench import Bench, load_scenario

    sc = load_scenario(a.scenario)
    ch = {"duration_s": a.duration}
    if a.seed is not None:
        ch["seed"] = a.seed
    sc = sc.with_changes(**ch)
    n = round(sc.duration_s / sc.dt_s)
    truth = TruthLog(n + 8)
    try:
        bench_cm = Bench(sc, channel=a.channel, interface=a.interface, lockstep=False)
    except (ExoCodmpError, OSError) as err:  # the parent prints it as its one error line
        print(f"error: {err}", flush=True)
        return 2
    with bench_cm as bench:
        clock = MonotonicClock()
        print("ready", flush=True)
        line = sys.stdin.readline()  # the controller says when it is ready
        if line.strip() != "go":
            return 1
        with realtime_priority(40), gc_frozen():
            t0 = clock.now()
            for k in range(n):
                clock.sleep_until(t0 + k * sc.dt_s)
                bench.step()
                truth.sample(bench)
        saved: dict[str, Any] = {**truth.arrays(), "link_dropped": np.array(
            [bench.link.counters.dropped_loss + bench.link.counters.dropped_silence])}
        np.savez(a.truth_out, **saved)
        Path(a.truth_out + ".json").write_text(
            json.dumps({"faults_injected": bench.faults_injected()}))
    return 0


def run_two_process(scenario_name: str, scenario: Any, interface: str, channel: str, *,
                    model_path: Path | None, can_log: str | OutputClaim | None,
                    threaded: bool = False, progress: Any = None) -> BenchRun:
    """Controller here, bench in a child process, real time over a real transport."""

    from exo_codmp.hw import open_bus
    from exo_codmp.runtime.clock import MonotonicClock
    from exo_codmp.runtime.controller import ExoController, RecoveryConfig
    from exo_codmp.runtime.loop import FixedRateLoop

    model = model_path if model_path is not None else default_model_path()
    log_claim = _claim(can_log, "file")
    with tempfile.TemporaryDirectory(prefix="exo_codmp_bench2_") as tmp, \
            contextlib.ExitStack() as log_files:
        truth_out = str(Path(tmp) / "truth.npz")
        child = subprocess.Popen(
            [sys.executable, "-m", "sim_bench.orchestrate", "--bench-process",
             "--scenario", scenario_name, "--interface", interface, "--channel", channel,
             "--duration", str(scenario.duration_s + 1.0), "--seed", str(scenario.seed),
             "--truth-out", truth_out],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert child.stdin is not None and child.stdout is not None
        try:
            first = child.stdout.readline().strip()
            if first.startswith("error: "):
                raise InputError(f"the bench process could not start: {first[7:]}",
                                 key="--bus")
            if first != "ready":
                raise InputError("the bench process did not start", key="--bus")
            cfg = bench_runtime_config(scenario, model, Path(tmp), interface=interface,
                                       channel=channel)
            bus = open_bus(**cfg.bus.kwargs())
            listeners: list[Any] = [] if log_claim is None else [
                open_can_log(str(log_files.enter_context(output_file(log_claim))))]
            ctl = ExoController.from_config(cfg, bus=bus, recovery=RecoveryConfig(
                auto_reenable=True), listeners=tuple(listeners))
            clock = MonotonicClock()
            if threaded:
                ctl.use_reader_thread(clock.now)
            period = scenario.dt_s
            n = round(scenario.duration_s / period)
            # receive and decode the frames of the period while waiting for the release (in
            # the spin window), not inside the next tick: CanNode.prefetch (docs/runtime.md)
            loop = FixedRateLoop(ctl.tick, rate_hz=1.0 / period, clock=clock, realtime=True,
                                 capacity=n + 8,
                                 idle=None if threaded else ctl.node.prefetch)
            stop_info: dict[str, Any] = {}

            def on_stop(reason: str) -> None:
                stop_info.update(ctl.stop_sequence(clock, period))
                stop_info["reason"] = reason

            loop.on_stop = on_stop
            child.stdin.write("go\n")
            child.stdin.flush()
            t_go = clock.now()
            ctl.start(t_go)
            with Progress(progress, f"{scenario.name} over {interface} (two processes)",
                          scenario.duration_s, lambda: clock.now() - t_go):
                res = loop.run(duration_s=scenario.duration_s)
            ctl.close()
            bus.shutdown()
            for lis in listeners:
                lis.stop()
            child.wait(timeout=30)
            tr = dict(np.load(truth_out))
            extra = json.loads(Path(truth_out + ".json").read_text())
        finally:
            if child.poll() is None:
                child.kill()
                child.wait()
        cols = _recording(ctl)
        # the two processes have different time origins: the tracking error is taken from
        # the actuator's encoder (truth_aligned=False)
        stats = res.stats
        summary = summarize(scenario, ctl.summary(), cols, tr, res, stop_info,
                            faults_injected=extra["faults_injected"],
                            frames_lost=int(tr["link_dropped"][0]),
                            enable_failed=ctl.enable_failed,
                            actuator_timeout_s=ctl.monitor.config.actuator_timeout_s,
                            truth_aligned=False)
        summary.update({
            "bus": interface,
            "tracking_source": "actuator encoder (two processes: no shared truth clock)",
            "miss_rate": stats["miss_rate"],
            "lateness_us": {k: round(v, 2) for k, v in stats["lateness_us"].items()},
            "compute_us": {k: round(v, 2) for k, v in stats["compute_us"].items()},
            "miss_breakdown": miss_breakdown(loop.stats, cols["safety_state"]),
            "receive": "prefetch in the spin window" if not threaded else "reader thread",
        })
        summary["checks"] = checks(scenario, summary, as_fast_as_possible=False)
        return BenchRun(summary, cols)


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--bench-process":
        sys.exit(bench_process_main(sys.argv[2:]))
    sys.exit(2)
