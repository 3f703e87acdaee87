"""The runtime layer: the fixed-rate loop that wires model, controller and hardware.

It is the only part of exo_codmp that reads the wall clock (through :mod:`.clock`).
See ``docs/runtime.md`` (the loop, the plug-in API, the recorder) and ``docs/deploying.md``.

Public API
----------
Clocks (``exo_codmp.runtime.clock``)::

    Clock (Protocol: now() -> s, sleep_until(t_s))
    MonotonicClock(spin_s=200e-6, sleep_chunk_s=50e-6)
        # sleeps in chunks of at most sleep_chunk_s over the last ms, then spins spin_s;
        # .sleep_until_polling(t_s, poll, guard_s) calls poll(now) in the spin window
    SimulatedClock(t0_s=0.0) (.advance(dt_s)); LockstepClock(step, t0_s=0.0, max_dt_s=None)
        # sleep_until(t) calls step(dt) (e.g. a bench's step) until t: lockstep simulation
    wall_time_s() -> float                       # a stopwatch

The loop (``exo_codmp.runtime.loop``)::

    FixedRateLoop(tick, *, rate_hz=1000.0, clock=None, stopwatch=None, on_stop=None,
                  capacity=None, realtime=False, rt_priority=50, freeze_gc=True,
                  handle_signals=True, idle=None, idle_guard_s=50e-6)
        # idle(now_s), e.g. CanNode.prefetch, runs while the loop waits for a release
        .run(duration_s=None, max_ticks=None) -> LoopResult
        .request_stop(reason) ; .stop_requested ; .signals_received ; .stats (TickStats)
        # tick(t_s, dt_s); on_stop(reason) runs once after the last tick (also on a signal
        # or an exception), with the signal handlers still installed
    LoopResult(stop_reason, stats: dict, realtime: RealtimeReport, t_start_s, t_end_s, wall_s)
        .realtime_factor
    TickStats(period_s, capacity) .record(lateness_s, compute_s) -> missed ; .summary()
        # summary: ticks, periods, deadline_misses, skipped_periods, miss_rate,
        # tick_latency_us / compute_us / lateness_us = {median, p99, max}
    RealtimeReport(requested, sched_fifo, sched_priority, mlockall, gc_frozen,
                   signals_handled, notes)
    gc_frozen() ; realtime_priority(priority=50, lock_memory=True)   # context managers

The plug-in API (``exo_codmp.runtime.reference``)::

    Measurements (mutable, SI, NaN = not available): knee_rad, knee_rad_s, hip_rad,
        hip_rad_s, interaction_torque_nm, heel_force_n, toe_force_n
    Reference(q_rad, qd_rad_s, qdd_rad_s2, phase_rad, valid=True, heel_strike=False)
    ReferenceGenerator (Protocol): name; reset(t_s, measurements);
        update(t_s, dt_s, measurements) -> Reference; summary() -> dict
    load_reference_generator(name, options=None, **kwargs) -> ReferenceGenerator
        # entry-point group "exo_codmp.reference_generators" (built-ins "codmp", "fourier"),
        # or "module:factory"
    available_reference_generators() -> dict[name, "module:attr"]
    GaitClock(period_s) .update(t_s, heel_force_n) -> (phase_rad, heel_strike)
    FourierReference(a, b, period_s) ; FourierReference.from_samples(q_rad, period_s)

The Co-DMP generator (``exo_codmp.runtime.codmp_reference``)::

    CoDMPReference(dmp, ilc=None, *, coupling_sign=1, lever_arm_m=0.15, interaction_sign=1,
                   c1=1.0, c2=0.0, e_max_n=300, spike_gate_n=60, spike_hold_s=0.02,
                   phase_gain=4.0, online_regression=False, memory_cycles=3.0,
                   cuff_stiffness_nm_rad=300, period_s=None, ilc_Q=None, ilc_L=None,
                   ilc_c=None, ilc_bound=60)
    CoDMPReference.from_model_file(path, *, pair=None, participant="P1", **options)
    codmp_factory(model=..., **options)          # the "codmp" entry point

The controller (``exo_codmp.runtime.controller``, ``exo_codmp.runtime.config``)::

    RuntimeConfig (frozen; rate_hz, realtime, bus, actuator, sensors, reference, enable,
                   model, controller, safety) ; load_runtime_config(path)
    ExoController.from_config(cfg, *, bus=None, generator=None, recovery=None, record=True,
                              listeners=())
        .start(t_s) ; .tick(t_s, dt_s) ; .stop_sequence(clock, period_s, abort=None) -> dict
        .summary() -> dict ; .faults (list[FaultRecord]) ; .state ; .recorder ; .close()
    RecoveryConfig(auto_reenable=False, settle_s=0.2, max_reenables=3)
    SESSION_COLUMNS                                # the session recording's columns
    exo_only_urdf(thigh_length_m, link_mass_kg, link_com_m, link_inertia_kgm2, armature_kgm2)

Recording (``exo_codmp.runtime.recorder``, ``exo_codmp.runtime.stream``,
``exo_codmp.runtime.acquisition``)::

    SessionRecorder(columns, block_rows=60000, max_rows=None) .row_buffer() .append(row)
        .rows_between(start, stop) .array() .column_dict() .clear()
    TrialStream(recorder, csv_path, columns, *, ready=None, write_s=0.25, fsync_s=1.0,
                rows_per_call=2)           # streams rows into a begin_trial CSV
        .pump(now_s) (the loop's idle) ; .catch_up(now_s) ; .close() -> rows written
    begin_session(out_dir, recorder, *, name, participants=None, comments=()) -> SessionStream
        .pump(now_s) ; .finish(stop_reason, session) -> rows   # run/bench --record
    StreamWriteError                           # the disk refused: one line, at close
    write_session(out_dir, columns, *, session, name=..., participants=None, pair=1, trial=1)
    append_recorded_trial(dataset_dir, columns, *, pair, trial, yaw0_deg=None, session=None)
    RigConfig / load_rig_config(path) ; RIG_COLUMNS
    RigRecorder(node, config) .samples (rows through the last frame) .stream_columns()
        .duration_s .columns()
"""
