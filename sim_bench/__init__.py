"""sim_bench: the virtual CAN bench for exo_codmp.

Emulated actuator firmware and sensors speaking the real CAN protocol (through the
``exo_codmp.hw`` codec and profiles), a simulated human-exoskeleton leg (Pinocchio forward
dynamics, segments from ``exo_codmp.model.winter_segments``), fault injection and scenarios.
It uses ``exo_codmp``; ``exo_codmp`` never imports it. Full documentation: ``docs/bench.md``.

Public API
----------
::

    from sim_bench import Bench, load_scenario, list_scenarios

    load_scenario(name_or_path) -> Scenario     # bundled name ("nominal") or a .toml path;
                                                # ScenarioError(InputError) names file and key
    list_scenarios() -> list[str]               # nominal, cadence-change, stumble, frame-loss-10,
                                                # bus-silence, actuator-reboot, sensor-spike,
                                                # sensor-nan, standing; and latency-jitter,
                                                # bus-off, error-frames, wrong-dlc, unknown-id,
                                                # sensor-stuck, over-temperature
    Scenario: name, duration_s, seed, dt_s (bench tick, 1 ms), physics_dt_s, devices
              (actuator/sensor profile names, motor_id), walker, plant, firmware, events,
              faults (tuple[FaultSpec(kind, start_s, end_s, params)]), expectations (dict);
              .with_changes(**fields) -> Scenario (e.g. seed=..., duration_s=...)

    Bench(scenario, *, channel="exo_codmp_bench", interface="virtual", bus=None,
          lockstep=True)                        # opens its own bus unless one is given
      .step(dt_s=None)        # advance ONE tick (default scenario.dt_s): read what the
                              # controller sent, deliver/answer through the fault link,
                              # advance firmware + walker + plant, send replies/sensor frames
      .run(duration_s=None, clock=None)   # alone (no controller), lockstep or real time
      .t_s                    # bench (simulated) time, s; frames are stamped with it
      .truth() -> BenchTruth  # ground truth: knee_exo_rad, knee_human_rad, interaction_nm
                              # (+ = exo pushes the knee into flexion), actuator_torque_nm,
                              # walker_knee_ref_rad, walker_phase_rad, gait_cycles, stance...
      .faults_injected() -> list[dict]    # faults whose window has started
      .actuator_profile       # the ActuatorProfile the emulator speaks (ids, limits...)
      .actuator               # the ActuatorEmulator (motor_mode, counters, temperature_c)
      .sensors                # list[SensorEmulator] (role "interaction" | "foot" | "imu")
      .link.counters          # LinkCounters: frames dropped by loss/silence, delayed, injected
      .frames_sent / .frames_received
      .bus_state              # can.BusState.ERROR while a bus_off fault is active
      .close() / context manager

Lockstep, one thread (how ``exo-codmp bench`` interleaves a controller)::

    scenario = load_scenario("nominal")
    with Bench(scenario, channel="bench-1") as bench, \\
            can.Bus(interface="virtual", channel="bench-1") as bus:   # the controller's bus
        node = CanNode(bus); driver = ActuatorDriver(node, bench.actuator_profile) ...
        driver.enter_motor_mode(bench.t_s); bench.step()
        while bench.t_s < scenario.duration_s:
            now = bench.t_s
            node.poll(now)        # replies + sensor frames sent during the previous step
            ...compute...; driver.command(now, ...)     # goes onto the bus
            bench.step()          # the bench reads it at time `now`, answers, advances dt

Frames the controller sends before ``step()`` are processed at the bench time of that step's
START (``now``); the reply to a command carries the actuator state at ``now`` and is on the
bus when ``step()`` returns; sensor frames sample the state at the end of each internal step
at their profile's rate (interaction torque 1 kHz, foot insole and thigh IMU 500 Hz). So the
controller at tick k sees replies from tick k-1: one tick of transport delay, as on hardware.
A lockstep run is byte- and timestamp-identical for a seed (the bench's virtual bus keeps the
simulated timestamps it sets).

Real time / two processes (udp_multicast): the bench side is the command
``exo-codmp sim leg SCENARIO --interface udp_multicast --channel GROUP [--duration S]
[--seed N]`` (a whole Bench paced by ``MonotonicClock``, stops cleanly on SIGTERM); both
processes must share ONE private network namespace with no interface but loopback: re-exec
the controller through ``sim_bench.netns.run_in_netns`` (or any ``unshare -n`` with multicast
routed to ``lo``) and start ``sim leg`` beside it. Outside such a namespace
udp_multicast is refused (``TransportError``, an InputError: one line, exit 2). In Python:
``Bench(sc, interface="udp_multicast", channel=GROUP, lockstep=False)`` then
``bench.run(clock=MonotonicClock())``. Frames the bench sends come back to it on
udp_multicast; it drops its own echoes.

Counters for a summary: ``bench.frames_sent``, ``bench.frames_received``,
``bench.link.counters`` (``dropped_loss``, ``dropped_silence``, ``delayed``, ``injected``,
``error_frames``...), ``bench.actuator.counters`` (``replies``, ``commands``, ``timeouts``...).

Other commands: ``exo-codmp sim actuator --profile P --interface I --channel C`` (one
emulated actuator), ``exo-codmp sim rig --dataset D --pair K --trial N --interface I
--channel C [--realtime|--lockstep]`` (a trial as the rig's sensors; in Python
``sim_bench.rig.RigStreamer(raw.t_s, raw.columns, yaw0_deg=...)`` with ``.step(dt_s) ->
list[can.Message]`` for lockstep use, ``.stream(bus, clock=None)``).

Modules: ``bench`` (Bench), ``firmware`` (ActuatorEmulator: ``on_frame(msg, now_s)``,
``step(dt_s, load_torque)``), ``sensors`` (SensorEmulator), ``plant`` (LegPlant, PlantParams),
``walker`` (Walker, WalkerParams), ``faults`` (FaultSpec, FaultLink, FAULT_KINDS), ``scenario``,
``transports`` (open_bench_bus, make_clock), ``rig`` (three-legged rig streaming), ``netns``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["Bench", "BenchTruth", "Scenario", "ScenarioError", "list_scenarios",
           "load_scenario"]

if TYPE_CHECKING:
    from sim_bench.bench import Bench, BenchTruth
    from sim_bench.scenario import Scenario, ScenarioError, list_scenarios, load_scenario


def __getattr__(name: str) -> Any:  # lazy: importing sim_bench stays cheap (the CLI shell)
    if name in ("Bench", "BenchTruth"):
        from sim_bench import bench

        return getattr(bench, name)
    if name in ("Scenario", "ScenarioError", "list_scenarios", "load_scenario"):
        from sim_bench import scenario

        return getattr(scenario, name)
    raise AttributeError(f"module 'sim_bench' has no attribute {name!r}")
