"""CAN hardware layer: actuator and sensor profiles, a pure codec, and drivers over python-can.

This is the only layer of ``exo_codmp`` that imports python-can (cantools only in tests and
tools). It knows nothing of DMPs, models or controllers, and it never reads the clock:
every function that needs time takes ``now_s`` (seconds on the caller's monotonic base).

Profiles (``exo_codmp.hw.profiles``)
------------------------------------
Profiles are data (TOML beside a DBC file in ``hw/can_profiles/``); see
``docs/can-profiles.md`` for the field table.

- ``load_actuator_profile(name_or_path) -> ActuatorProfile``
- ``load_sensor_profile(name_or_path) -> SensorProfile``
- ``load_profile(name_or_path) -> ActuatorProfile | SensorProfile``
- ``list_profiles() -> list[ProfileInfo]`` (``ProfileInfo(name, kind, path)``, sorted by name)
- ``profile_search_path() -> list[Path]``
- ``ProfileError(InputError)``: names the file and the dotted key.

Lookup order for a name: (1) an explicit path (anything ending in ``.toml`` or containing a
path separator), (2) the folders of ``EXO_CODMP_PROFILE_PATH`` (``os.pathsep``-separated),
(3) the checkout's ``hw/can_profiles/``, (4) the installed data package ``exo_codmp_profiles``
(setup.py maps ``hw/can_profiles/`` to it; found with ``importlib.util.find_spec``).

Codec (``exo_codmp.hw.codec``; pure, SI units <-> bytes, no I/O)
----------------------------------------------------------------
Every frame builder returns a ``Frame(arbitration_id, data, is_extended_id, clamped=())``
(``Frame.to_message(timestamp=0.0) -> can.Message``).

Host side (controller -> actuator, and its replies)::

    make_enter_motor_mode(profile, motor_id=None) -> Frame
    make_exit_motor_mode(profile, motor_id=None) -> Frame
    make_set_zero(profile, motor_id=None) -> Frame
    make_command(profile, *, p_rad, v_rad_s, kp, kd, tau_ff_nm, motor_id=None) -> Frame
    parse_reply(profile, data, arbitration_id) -> MotorReply
    reply_id(profile, motor_id=None) -> int ; command_id(profile, motor_id=None) -> int

``make_command`` raises ``CommandRangeError`` (an ``InputError`` naming the field) for NaN/inf
always, and for out-of-range values when the profile says ``out_of_range = "refuse"``; with
``"clamp"`` the value is clamped and its field name listed in ``Frame.clamped``.
``MotorReply(motor_id, p_rad, v_rad_s, tau_nm, temperature_c, bus_voltage_v, error_code,
error_name, dlc)``: ``temperature_c``/``bus_voltage_v``/``error_code`` are ``None`` when the
profile or the frame length does not carry them.

Device side (the bench's firmware emulator)::

    parse_command(profile, arbitration_id, data) -> MotorCommand | SpecialCommand
    make_reply(profile, *, motor_id, p_rad, v_rad_s, tau_nm, temperature_c=None,
               error_code=0, bus_voltage_v=None) -> Frame

``MotorCommand(motor_id, p_rad, v_rad_s, kp, kd, tau_ff_nm)``;
``SpecialCommand(motor_id, kind)`` with ``kind: SpecialKind`` (``ENTER``, ``EXIT``, ``ZERO``).

Sensors::

    make_sensor_frame(profile, **values) -> Frame          # values in SI (names as in the TOML)
    parse_sensor_frame(profile, arbitration_id, data) -> SensorReading
    # SensorReading(values: dict[str, float], flags: frozenset[str], counter: int | None)

Malformed frames raise ``FrameError`` (``ExoCodmpError``, ``ValueError``) with a ``reason``
attribute (``"dlc"``, ``"id"``, ``"motor_id"``, ``"range"``); drivers catch and count them.

Output angle: ``p_rad`` is the actuator's OUTPUT shaft angle (after the gearbox, as the MIT
firmware reports it), relative to the last "set zero", in the exoskeleton's joint sign
convention: ``p_si = axis_direction * p_wire`` (likewise velocity and torque). The gear ratio
and torque constant are used only when the reply's torque field carries current
(``torque_field = "current"``: ``tau = axis_direction * i * torque_constant * gear_ratio``).

Buses and drivers (``exo_codmp.hw.bus``, ``exo_codmp.hw.drivers``)
-----------------------------------------------------------------
::

    open_bus(**kwargs) -> can.BusABC   # python-can config: explicit > can.rc > env > files;
                                       # refuses udp_multicast unless loopback-only
    open_udp_multicast_bus(channel=None, **kwargs) -> can.BusABC   # same refusal
    in_private_netns() -> bool         # the network namespace has no interface but loopback
    udp_multicast_refusal() -> str | None   # None, or the one-line reason udp is refused
    CanNode(bus, *, owns_bus=False, send_errors="raise", listeners=(), max_events=1024)
      .add(handler)                 # drivers call this themselves
      .poll(now_s, max_frames=None) -> int          # non-threaded: recv(timeout=0) until empty
      .dispatch(msg, now_s) -> None # route one received can.Message (never raises)
      .start(clock, *, recv_timeout_s=0.01) / .stop() / .running   # threaded: clock() -> s
      .check() -> None              # re-raises (as BusError) a reader-thread failure once
      .send(frame_or_message, now_s) -> bool   # BusError on can.CanOperationError (or False
                                    # + TX_FAILED event when send_errors="count")
      .drain_events() -> list[HwEvent] ; .counters: NodeCounters ; .bus_off: bool
      .close()                      # stops reader+listeners, shuts the bus if owns_bus;
                                    # idempotent; context manager
    ActuatorDriver(node, profile, *, motor_id=None, reply_timeout_s=None, max_events=256)
      .enter_motor_mode(now_s) / .exit_motor_mode(now_s) / .set_zero(now_s)  -> bool
      .command(now_s, *, p_rad, v_rad_s, kp, kd, tau_ff_nm) -> bool  # False: held (blackout)
          # raises DriverStateError before enter_motor_mode, CommandRangeError, BusError
      .command_torque(now_s, tau_ff_nm) -> bool   # command() with p = v = kp = kd = 0: the
          # same frame and counters, the fixed fields encoded once (the runtime's hot path)
      .latest -> ActuatorState | None  # the last reply, read by name (state: the same)
      .state -> ActuatorState | None   # motor_id, p_rad, v_rad_s, tau_nm, temperature_c,
                                       # bus_voltage_v, error_code, error_name, rx_time_s,
                                       # latency_s
      .is_stale(now_s, timeout_s) -> bool ; .in_blackout(now_s) -> bool ; .update(now_s)
      .watchdog_expired(now_s) -> bool   # no command for > timing.command_timeout_s
      .last_command_s, .motor_mode, .error_code, .over_temperature, .counters: ActuatorCounters,
      .drain_events() -> list[HwEvent]
    SensorDriver(node, profile, *, max_events=256)
      .state -> SensorState | None (values, flags, counter, rx_time_s)
      .latest -> SensorSample | None (values tuple, flags, counter, rx_time_s) ; .value_names
      .value_index(name) -> int        # position of a signal in latest.values
      .is_stale(now_s, timeout_s) -> bool ; .counters: SensorCounters ; .drain_events()

Events (``HwEvent(kind: EventKind, t_s, source, detail, code=None)``) are queued and read in
the caller's thread with ``drain_events()``; nothing is ever raised inside a receive thread.
``EventKind``: MOTOR_ERROR, MOTOR_ERROR_CLEARED, OVER_TEMPERATURE, TEMPERATURE_OK,
MALFORMED_FRAME, WRONG_MOTOR_ID, REPLY_DROPPED, SENSOR_FLAG, COUNTER_GAP, ERROR_FRAME, BUS_OFF,
TX_FAILED, RX_FAILED, HANDLER_FAILED.

DBC (``exo_codmp.hw.dbc``): ``profile_to_dbc(profile) -> str`` (``hw/can_profiles/make_dbc.py``
regenerates the committed files).

Bus budget (``exo_codmp.hw.budget``)::

    frame_bits(dlc, *, extended=False) -> tuple[int, int]   # (nominal, worst-case stuffed)
    bus_budget(actuators, sensors, *, bitrate) -> BudgetReport
"""

from __future__ import annotations

from exo_codmp.hw.budget import BudgetReport, BudgetRow, bus_budget, frame_bits
from exo_codmp.hw.bus import (
    BusConfigError,
    BusError,
    CanNode,
    NodeCounters,
    in_private_netns,
    open_bus,
    open_udp_multicast_bus,
    udp_multicast_refusal,
)
from exo_codmp.hw.codec import (
    CommandRangeError,
    Frame,
    FrameError,
    MotorCommand,
    MotorReply,
    SensorReading,
    SpecialCommand,
    SpecialKind,
    command_id,
    make_command,
    make_enter_motor_mode,
    make_exit_motor_mode,
    make_reply,
    make_sensor_frame,
    make_set_zero,
    parse_command,
    parse_reply,
    parse_sensor_frame,
    reply_id,
)
from exo_codmp.hw.drivers import (
    ActuatorCounters,
    ActuatorDriver,
    ActuatorState,
    DriverStateError,
    EventKind,
    HwEvent,
    SensorCounters,
    SensorDriver,
    SensorSample,
    SensorState,
)
from exo_codmp.hw.profiles import (
    ActuatorProfile,
    ProfileError,
    ProfileInfo,
    SensorProfile,
    SignalSpec,
    list_profiles,
    load_actuator_profile,
    load_profile,
    load_sensor_profile,
    profile_search_path,
)

__all__ = [
    "ActuatorCounters",
    "ActuatorDriver",
    "ActuatorProfile",
    "ActuatorState",
    "BudgetReport",
    "BudgetRow",
    "BusConfigError",
    "BusError",
    "CanNode",
    "CommandRangeError",
    "DriverStateError",
    "EventKind",
    "Frame",
    "FrameError",
    "HwEvent",
    "MotorCommand",
    "MotorReply",
    "NodeCounters",
    "ProfileError",
    "ProfileInfo",
    "SensorCounters",
    "SensorDriver",
    "SensorProfile",
    "SensorReading",
    "SensorSample",
    "SensorState",
    "SignalSpec",
    "SpecialCommand",
    "SpecialKind",
    "bus_budget",
    "command_id",
    "frame_bits",
    "in_private_netns",
    "list_profiles",
    "load_actuator_profile",
    "load_profile",
    "load_sensor_profile",
    "make_command",
    "make_enter_motor_mode",
    "make_exit_motor_mode",
    "make_reply",
    "make_sensor_frame",
    "make_set_zero",
    "open_bus",
    "open_udp_multicast_bus",
    "parse_command",
    "parse_reply",
    "parse_sensor_frame",
    "profile_search_path",
    "reply_id",
    "udp_multicast_refusal",
]
