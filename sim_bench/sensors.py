"""Sensor emulators: encode SI values into a sensor profile's frame at the profile's rate.

Each emulator owns one ``SensorProfile`` (``exo_codmp.hw.load_sensor_profile``) and encodes
through its ``exo_codmp.hw.codec.SensorCodec`` (the codec the host's driver decodes with);
the frame counter increments per frame, and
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
from collections.abc import Iterable, Iterator, Mapping, Sequence
from collections.abc import Set as AbstractSet
from types import MappingProxyType

import can
import numpy as np

from exo_codmp.errors import InputError
from exo_codmp.hw.codec import COUNTER, STATUS, VALUE, SensorCodec, SignalCodec
from exo_codmp.hw.profiles import SensorProfile, load_sensor_profile
from sim_bench.transports import message

__all__ = ["FAULT_FLAGS", "SIGNAL_SOURCES", "NoiseSource", "SensorEmulator", "emulator_for"]

_NONE: frozenset[str] = frozenset()

#: Signal name -> bench truth key (the bench fills these; see ``Bench.truth``).
SIGNAL_SOURCES: dict[str, str] = {
    "torque_nm": "interaction_nm",
    "heel_force_n": "heel_force_n",
    "toe_force_n": "toe_force_n",
    "hip_angle_rad": "hip_rad",
    "hip_rate_rad_s": "hip_rate_rad_s",
}
#: Status flag names that mean "this sensor's value is invalid" (set by the NaN fault).
FAULT_FLAGS = ("sensor_fault", "amplifier_fault")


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
        #: the profile's codec (the frame's layout and raw codes), built once
        self.codec = codec = SensorCodec(profile)
        sigs = codec.signals
        #: frame_values: the value signals in signal_names order (slot in frame order, the
        #: signal, its noise std)
        self._fast_values = [(slot, s, self.noise_std.get(s.name, 0.0))
                             for slot, s in enumerate(sigs) if s.kind == VALUE]
        self._noisy = any(std > 0.0 for _slot, _sig, std in self._fast_values)
        # the status and counter with identity scaling (every bundled profile) are written
        # directly: _status_counter = (status slot, its lowest and highest raw, counter slot,
        # counter modulus), slot -1: none or another scaling; those go through _other_codes
        status_slot, status_raw, counter_slot, counter_mod = -1, (0, 0), -1, 1
        #: (slot, signal) of a status or counter with another scaling (codec.raw_code)
        self._other_codes: list[tuple[int, SignalCodec]] = []
        for slot, s in enumerate(sigs):
            if s.kind == VALUE:
                continue
            mod = 1 << (8 * (s.end - s.start))
            ident = s.scale == 1.0 and s.offset == 0.0
            if s.kind == STATUS and ident:
                status_slot, status_raw = slot, (s.raw_lo, s.raw_hi)
            elif s.kind == COUNTER and ident and s.raw_lo <= 0 and s.raw_hi >= mod - 1:
                counter_slot, counter_mod = slot, mod
            else:
                self._other_codes.append((slot, s))
        self._status_counter = (status_slot, *status_raw, counter_slot, counter_mod)
        self._raws = [0] * len(sigs)
        self._value_names = [sg.name for sg in self._value_signals]
        self._arbitration_id = profile.arbitration_id
        self._extended = profile.extended

    @property
    def signal_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self._value_signals)

    def due(self, t_s: float) -> bool:
        return t_s + 1e-12 >= self.next_due_s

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
        if not (stuck or spikes or nan_signals):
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
        status = 0
        for name in flagset:
            bit = self._flag_bits.get(name)
            if bit is not None:
                status |= 1 << bit
        data = self._encode([vals[name] for name in self._value_names], status, counter,
                            nan_set)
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

    def _encode(self, values: Sequence[float], status: int, counter: int,
                nan_names: AbstractSet[str]) -> bytes:
        """The frame's bytes: each value (SI, :attr:`signal_names` order) saturated to its
        ``[min, max]`` (the "not available" code for a signal in ``nan_names``), the status
        bit field and the counter, through the codec's raw codes."""
        raws = self._raws  # frame order; every slot is overwritten below
        raw_code = self.codec.raw_code
        for (slot, sig, _std), x in zip(self._fast_values, values, strict=True):
            if nan_names and sig.name in nan_names:
                raws[slot] = sig.raw_lo if sig.signed else sig.raw_hi
                continue
            smin, smax = sig.min, sig.max
            x = x if x > smin else smin  # min(smax, max(smin, x))
            raws[slot] = raw_code(sig, x if x < smax else smax)
        slot, lo, hi, cslot, mod = self._status_counter
        if slot >= 0:  # status, identity scaling: raw = round(float(status)) = status
            raws[slot] = lo if status < lo else hi if status > hi else status
        if cslot >= 0:  # counter, identity scaling, raw range holding [0, mod): counter % mod
            raws[cslot] = counter % mod
        for slot, sig in self._other_codes:  # other scalings
            if sig.kind == COUNTER:  # the counter wraps at its width
                raws[slot] = raw_code(sig, float(counter % (1 << 8 * (sig.end - sig.start))))
            else:
                raws[slot] = raw_code(sig, float(status))
        return self.codec.pack(raws)

    def frame_values(self, values: Sequence[float], t_s: float, status: int = 0) -> can.Message:
        """The fault-free :meth:`frame` from the value signals' SI values (Python floats) in
        :attr:`signal_names` order and the status bit field ``status`` (``flag_mask`` of each
        flag set, OR-ed): the same noise draws, saturation, rounding and bytes as the general
        path (tested), with the per-signal constants computed once per profile."""
        due = self.next_due_s + self.period_s
        # fell behind (real time): skip, do not burst
        self.next_due_s = due if due > t_s else t_s + self.period_s
        self._stuck = None
        counter = (self.counter + 1) & 0xFFFFFFFF
        if self._noisy:
            normal = self._noise.normal
            values = [x + std * normal() if std > 0.0 else x
                      for (_slot, _sig, std), x in zip(self._fast_values, values, strict=True)]
        data = self._encode(values, status, counter, _NONE)
        self.counter = counter
        self.frames += 1
        return message(t_s, self._arbitration_id, self._extended, False, False, None,
                       len(data), data)


def emulator_for(name: str, role: str, *, noise_std: Mapping[str, float] | None, seed: int,
                 stream: int, key: str, source: str | None = None) -> SensorEmulator:
    """The emulator of sensor profile ``name`` (a bundled name or a .toml path) in ``role``
    (the bench's and ``sim sensors``' one way to make one). Every signal of the profile must
    be one the emulators can make (:data:`SIGNAL_SOURCES`), else ``InputError`` naming
    ``key`` (and ``source``)."""
    prof = load_sensor_profile(name)
    emu = SensorEmulator(prof, role, noise_std=noise_std, seed=seed, stream=stream)
    missing = [n for n in emu.signal_names if n not in SIGNAL_SOURCES]
    if missing:
        raise InputError(f"sensor profile {prof.name!r} has signal {missing[0]!r} the "
                         "emulators cannot make", source=source, key=key)
    return emu
