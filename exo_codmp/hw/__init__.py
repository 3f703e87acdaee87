"""The CAN hardware layer: actuator and sensor profiles, their codec, and drivers over
python-can.

The only layer that imports python-can; it knows nothing of DMPs or controllers and never
reads the clock (every call that needs time takes ``now_s``). Profiles are data in
``hw/can_profiles/`` (:func:`load_actuator_profile`, :func:`load_sensor_profile`); the
drivers (:class:`ActuatorDriver`, :class:`SensorDriver`) speak them over a bus from
:func:`open_bus`. ``docs/can-profiles.md`` has the profile fields and the wire formats.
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
