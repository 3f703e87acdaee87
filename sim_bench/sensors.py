"""Sensor emulators: encode SI values into a sensor profile's frame at the profile's rate.

Each emulator owns one ``SensorProfile`` (``exo_codmp.hw.load_sensor_profile``) and encodes
through ``exo_codmp.hw.codec.make_sensor_frame``; the frame counter increments per frame, and
named status flags set the status signal's bits. Values are saturated to the signal's
``[min, max]`` (a real sensor saturates).

Faults applied at the value level (see ``sim_bench.faults``):

- stuck: the values (and the counter, unless the fault's counter runs) repeat the ones held
  at the start of the window;
- spike: ``magnitude`` added to one signal (then saturated);
- NaN: the signal carries its "not available" raw code (the most negative code of a signed
  signal, all ones of an unsigned one; outside ``[min, max]`` in every bundled profile, so
  ``parse_sensor_frame`` rejects it with ``reason="range"``) and the profile's fault flag
  (``sensor_fault`` / ``amplifier_fault``, when it has one) is set.

Which bench quantity feeds which signal (:data:`SIGNAL_SOURCES`): ``torque_nm`` the cuff's
interaction torque; ``heel_force_n``/``toe_force_n`` the foot load split by gait phase, with
status ``heel_contact``/``toe_contact``; ``hip_angle_rad``/``hip_rate_rad_s`` the thigh IMU.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Iterator, Mapping, Sequence
from types import MappingProxyType
from typing import Literal

import can
import numpy as np

from exo_codmp.errors import InputError
from exo_codmp.hw.codec import make_sensor_frame
from exo_codmp.hw.profiles import SensorProfile
from sim_bench.transports import message

__all__ = ["FAULT_FLAGS", "SIGNAL_SOURCES", "NoiseSource", "SensorEmulator"]

#: Signal name -> bench truth key (the bench fills these; see ``Bench.truth_values``).
SIGNAL_SOURCES: dict[str, str] = {
    "torque_nm": "interaction_nm",
    "heel_force_n": "heel_force_n",
    "toe_force_n": "toe_force_n",
    "hip_angle_rad": "hip_rad",
    "hip_rate_rad_s": "hip_rate_rad_s",
}
#: Status flag names that mean "this sensor's value is invalid" (set by the NaN fault).
FAULT_FLAGS = ("sensor_fault", "amplifier_fault")


def _inside(smin: float, smax: float, offset: float, scale: float, lo: int, hi: int) -> bool:
    """Whether ``round((x - offset) / scale)`` stays in ``[lo, hi]`` for every ``x`` in
    ``[smin, smax]`` (the rounded map is monotonic, so its ends decide)."""
    ends = (round((smin - offset) / scale), round((smax - offset) / scale))
    return lo <= min(ends) and max(ends) <= hi


class NoiseSource:
    """Seeded Gaussian noise drawn in blocks (deterministic for a seed)."""

    def __init__(self, seed: int, stream: int, block: int = 4096) -> None:
        self._rng = np.random.default_rng([int(seed), int(stream)])
        self._block = block
        self._it: Iterator[float] = iter(())

    def normal(self) -> float:
        try:
            return next(self._it)
        except StopIteration:  # the next block, drawn when first needed
            self._it = iter(self._rng.standard_normal(self._block).tolist())
            return next(self._it)


class SensorEmulator:
    """One sensor broadcasting its profile's frame.

    Parameters
    ----------
    profile:
        The sensor's profile.
    role:
        A short name (``interaction``, ``foot``, ``imu``, ``load_cell``...) used by faults.
    rate_hz:
        Frames per second (default: the profile's).
    noise_std:
        Per-signal Gaussian noise standard deviation (SI units), e.g. ``{"torque_nm": 0.05}``.
    """

    def __init__(self, profile: SensorProfile, role: str, *, rate_hz: float | None = None,
                 noise_std: Mapping[str, float] | None = None, seed: int = 0,
                 stream: int = 0) -> None:
        self.profile = profile
        self.role = role
        self.rate_hz = float(profile.rate_hz if rate_hz is None else rate_hz)
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise InputError("sensor rate must be > 0", key=f"{role}.rate_hz")
        self.period_s = 1.0 / self.rate_hz
        self.next_due_s = self.period_s
        self.counter = 0
        self.frames = 0
        #: Per-signal noise standard deviation (read-only: the fast path holds it per signal).
        self.noise_std: Mapping[str, float] = MappingProxyType(dict(noise_std or {}))
        self._noise = NoiseSource(seed, stream)
        self._stuck: tuple[dict[str, float], frozenset[str], int] | None = None
        self._status = profile.status_signal
        self._counter_name = profile.counter_signal
        self._value_signals = [s for s in profile.signals
                               if s.name not in (self._status, self._counter_name)]
        self._flag_bits: dict[str, int] = {}
        if self._status is not None:
            flags = profile.signal(self._status).flags
            self._flag_bits = {name: bit for bit, name in flags.items()}
        self._fault_flag = next((f for f in FAULT_FLAGS if f in self._flag_bits), None)
        self._order: Literal["little", "big"] = (
            "little" if profile.byte_order == "little_endian" else "big")
        self._layout = [(sg.name, sg.start_byte, sg.start_byte + sg.bits // 8, sg.signed,
                         sg.scale, sg.offset, *sg.raw_range, sg.name == self._counter_name,
                         sg.name == self._status) for sg in profile.signals]
        #: Encode through ``make_sensor_frame`` (slower, validating) instead of :meth:`encode`.
        self.use_codec = False
        # the fault-free path of :meth:`frame` in one pass: per signal in frame order,
        # (kind 0 value / 1 status / 2 counter, name, first byte, end byte, signed, scale,
        # offset, lowest raw, highest raw, min, max)
        self._plain = [(2 if sg.name == self._counter_name else 1 if sg.name == self._status
                        else 0, sg.name, sg.start_byte, sg.start_byte + sg.bits // 8, sg.signed,
                        sg.scale, sg.offset, *sg.raw_range, sg.min, sg.max)
                       for sg in profile.signals]
        # frame_values: the value signals in signal_names order (slot in frame order, noise
        # std, offset, scale, lowest raw or None when [min, max] maps inside the raw range,
        # highest raw, min, max)
        self._fast_values = [
            (slot, self.noise_std.get(name, 0.0), offset, scale,
             None if _inside(smin, smax, offset, scale, lo, hi) else int(lo), int(hi),
             smin, smax)
            for slot, (kind, name, _a, _b, _signed, scale, offset, lo, hi, smin,
                       smax) in enumerate(self._plain) if kind == 0]
        # the status and counter with identity scaling (every bundled profile) are written
        # directly: _status_counter = (status slot, its lowest and highest raw, counter slot,
        # counter modulus), slot -1: none or another scaling; those go through _fast_codes
        # (slot, is the counter, offset, scale, lowest raw, highest raw, counter modulus)
        status_slot, status_raw, counter_slot, counter_mod = -1, (0, 0), -1, 1
        self._fast_codes: list[tuple[int, bool, float, float, int, int, int]] = []
        for slot, (kind, _name, a, b, _signed, scale, offset, lo, hi, _smin,
                   _smax) in enumerate(self._plain):
            if kind == 0:
                continue
            mod = 1 << (8 * (b - a))
            ident = scale == 1.0 and offset == 0.0
            if kind == 1 and ident:
                status_slot, status_raw = slot, (int(lo), int(hi))
            elif kind == 2 and ident and lo <= 0 and hi >= mod - 1:
                counter_slot, counter_mod = slot, mod
            else:
                self._fast_codes.append((slot, kind == 2, offset, scale, int(lo), int(hi), mod))
        self._status_counter = (status_slot, *status_raw, counter_slot, counter_mod)
        self._raws = [0] * len(self._plain)
        self._value_names = [sg.name for sg in self._value_signals]
        self._arbitration_id = profile.arbitration_id
        self._extended = profile.extended
        # the whole frame as one struct when the signals are 1/2/4/8-byte fields in byte order
        # without overlap (every bundled profile); else int.to_bytes per signal
        codes = {(1, False): "B", (1, True): "b", (2, False): "H", (2, True): "h",
                 (4, False): "I", (4, True): "i", (8, False): "Q", (8, True): "q"}
        fmt, pos = ("<" if self._order == "little" else ">"), 0
        self._struct: struct.Struct | None = None
        for _, _, a, b, signed, *_ in self._plain:
            if a < pos or (b - a, signed) not in codes or b > profile.dlc:
                break
            fmt += "x" * (a - pos) + codes[(b - a, signed)]
            pos = b
        else:
            self._struct = struct.Struct(fmt + "x" * (profile.dlc - pos))

    @property
    def signal_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self._value_signals)

    def due(self, t_s: float) -> bool:
        return t_s + 1e-12 >= self.next_due_s

    def encode(self, values: Mapping[str, float]) -> bytes:
        """The frame's bytes for SI ``values`` of EVERY signal (status and counter included),
        byte for byte what ``exo_codmp.hw.codec.make_sensor_frame`` builds (tested), without
        its per-call validation: values must already be inside ``[min, max]``."""
        data = bytearray(self.profile.dlc)
        order = self._order
        for name, a, b, signed, scale, offset, lo, hi, is_counter, _ in self._layout:
            x = values[name]
            if is_counter:
                x = float(int(x) % (1 << (8 * (b - a))))  # kept a float: exact, <= 32 bits
            raw = round((x - offset) / scale)
            raw = lo if raw < lo else hi if raw > hi else raw
            data[a:b] = int(raw).to_bytes(b - a, order, signed=signed)
        return bytes(data)

    def frame(
        self,
        values: Mapping[str, float],
        t_s: float,
        *,
        flags: Iterable[str] = (),
        stuck: bool = False,
        nan_signals: Iterable[str] = (),
        spikes: Mapping[str, float] | None = None,
        stuck_counter_runs: bool = False,
    ) -> can.Message:
        """Encode one frame stamped ``t_s`` and schedule the next one (``stuck``: the values
        held at the start of the window; ``stuck_counter_runs``: the counter still
        advances meanwhile)."""
        if not (stuck or spikes or nan_signals or self.use_codec):
            return self._plain_frame(values, t_s, flags)
        self.next_due_s += self.period_s
        if self.next_due_s <= t_s:  # fell behind (real time): skip, do not burst
            self.next_due_s = t_s + self.period_s
        if stuck and self._stuck is not None:
            vals, flagset, counter = self._stuck
            if stuck_counter_runs:
                self.counter = counter = (self.counter + 1) & 0xFFFFFFFF
        else:
            vals = {}
            noise = self.noise_std
            for s in self._value_signals:
                x = float(values[s.name])
                std = noise.get(s.name, 0.0)
                if std > 0.0:
                    x += std * self._noise.normal()
                vals[s.name] = x
            flagset = frozenset(flags)
            self.counter = (self.counter + 1) & 0xFFFFFFFF
            counter = self.counter
            if stuck:
                self._stuck = (vals, flagset, counter)
        if not stuck:
            self._stuck = None
        if spikes:
            vals = dict(vals)
            for name, magnitude in spikes.items():
                if name in vals:
                    vals[name] += magnitude
        nan_set = set(nan_signals) if nan_signals else set()
        if nan_set:
            flagset = flagset | ({self._fault_flag} if self._fault_flag else set())
        out: dict[str, float] = {}
        for s in self._value_signals:
            out[s.name] = min(s.max, max(s.min, vals[s.name])) if s.name not in nan_set else 0.0
        if self._status is not None:
            status = 0
            for name in flagset:
                bit = self._flag_bits.get(name)
                if bit is not None:
                    status |= 1 << bit
            out[self._status] = float(status)
        if self._counter_name is not None:
            out[self._counter_name] = float(counter)
        data = self.encode(out) if not self.use_codec else make_sensor_frame(
            self.profile, **out).data
        if nan_set:
            buf = bytearray(data)
            for s in self._value_signals:
                if s.name in nan_set:
                    lo, hi = s.raw_range
                    raw = lo if s.signed else hi
                    a, b = s.start_byte, s.start_byte + s.bits // 8
                    buf[a:b] = int(raw).to_bytes(b - a, self._order, signed=s.signed)
            data = bytes(buf)
        self.frames += 1
        return can.Message(arbitration_id=self.profile.arbitration_id, data=data,
                           dlc=len(data), is_extended_id=self.profile.extended, timestamp=t_s)

    def _plain_frame(self, values: Mapping[str, float], t_s: float,
                     flags: Iterable[str]) -> can.Message:
        """:meth:`frame` without a fault: the same noise draws, saturation, rounding and bytes
        (tested against the general path), in one pass over the signals."""
        status = 0
        bits = self._flag_bits
        for name in flags:
            bit = bits.get(name)
            if bit is not None:
                status |= 1 << bit
        return self.frame_values([float(values[name]) for name in self._value_names], t_s,
                                 status)

    def flag_mask(self, name: str) -> int:
        """The status bit field with only flag ``name`` set (0 if the profile has no such flag)."""
        bit = self._flag_bits.get(name)
        return 0 if bit is None else 1 << bit

    def frame_values(self, values: Sequence[float], t_s: float, status: int = 0) -> can.Message:
        """The fault-free :meth:`frame` from the value signals' SI values (Python floats) in
        :attr:`signal_names` order and the status bit field ``status`` (``flag_mask`` of each
        flag set, OR-ed): the same noise draws, saturation, rounding and bytes as the general
        path (tested), with the per-signal constants computed once per profile."""
        if self.use_codec:  # through make_sensor_frame: the general path
            flags = [name for name, bit in self._flag_bits.items() if status >> bit & 1]
            return self.frame(dict(zip(self._value_names, values, strict=True)), t_s,
                              flags=flags)
        due = self.next_due_s + self.period_s
        # fell behind (real time): skip, do not burst
        self.next_due_s = due if due > t_s else t_s + self.period_s
        self._stuck = None
        counter = (self.counter + 1) & 0xFFFFFFFF
        normal = self._noise.normal
        raws = self._raws  # frame order; every slot is overwritten below
        for (slot, std, offset, scale, lo, hi, smin, smax), x in zip(self._fast_values, values,
                                                                     strict=True):
            if std > 0.0:  # self.noise_std.get(name, 0.0)
                x += std * normal()
            x = x if x > smin else smin  # min(smax, max(smin, x))
            x = x if x < smax else smax
            raw = round((x - offset) / scale)
            # clamped to the raw range, unless [min, max] maps inside it (raw is monotonic)
            raws[slot] = raw if lo is None else lo if raw < lo else hi if raw > hi else raw
        slot, lo, hi, cslot, mod = self._status_counter
        if slot >= 0:  # status, identity scaling: raw = round(float(status)) = status
            raws[slot] = lo if status < lo else hi if status > hi else status
        if cslot >= 0:  # counter, identity scaling, raw range holding [0, mod): counter % mod
            raws[cslot] = counter % mod
        for slot, is_counter, offset, scale, lo, hi, mod in self._fast_codes:  # other scalings
            if is_counter:  # int(float(counter)) % 2^bits (exact: counter < 2^32)
                raw = round((counter % mod - offset) / scale)
            else:
                raw = round((float(status) - offset) / scale)
            raws[slot] = lo if raw < lo else hi if raw > hi else raw
        st = self._struct
        if st is not None:
            data = st.pack(*raws)
        else:
            buf = bytearray(self.profile.dlc)
            for (_, _, a, b, signed, *_), raw in zip(self._plain, raws, strict=True):
                buf[a:b] = raw.to_bytes(b - a, self._order, signed=signed)
            data = bytes(buf)
        self.counter = counter
        self.frames += 1
        return message(t_s, self._arbitration_id, self._extended, False, False, None,
                       len(data), data)
