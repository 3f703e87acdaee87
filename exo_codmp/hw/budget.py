"""Bus load of a configuration: bits per classic CAN frame, and a per-frame budget table.

A classic data frame with an 11-bit id has ``47 + 8*dlc`` bits (SOF, id, RTR, IDE, r0, DLC,
data, CRC, CRC delimiter, ACK slot + delimiter, EOF, and the 3-bit interframe space); with a
29-bit id ``67 + 8*dlc``. Bit stuffing applies from SOF to the end of the CRC
(``34 + 8*dlc`` bits, resp. ``54 + 8*dlc``); in the worst case one stuff bit follows every
four bits after the first, i.e. ``floor((stuffable - 1) / 4)`` extra bits. An 8-byte standard
frame is therefore 111 bits nominal and 135 bits worst case.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from exo_codmp.errors import InputError
from exo_codmp.hw.codec import command_id, reply_id
from exo_codmp.hw.profiles import ActuatorProfile, SensorProfile

__all__ = ["WARN_LOAD", "BudgetReport", "BudgetRow", "bus_budget", "frame_bits"]

#: Load (worst case) above which the budget warns: above ~70 % arbitration delays of the
#: lowest-priority frames grow and one retransmission burst can overrun a 1 kHz tick.
WARN_LOAD = 0.70


def frame_bits(dlc: int, *, extended: bool = False) -> tuple[int, int]:
    """(nominal, worst-case stuffed) bits of a classic data frame incl. the interframe space."""
    if not 0 <= dlc <= 8:
        raise InputError(f"classic CAN dlc must be 0..8, got {dlc}", key="dlc")
    nominal = (67 if extended else 47) + 8 * dlc
    stuffable = (54 if extended else 34) + 8 * dlc
    return nominal, nominal + (stuffable - 1) // 4


@dataclass(frozen=True)
class BudgetRow:
    """One periodic frame: who, id, length, rate, and its share of the bus."""

    name: str
    arbitration_id: int
    extended: bool
    dlc: int
    rate_hz: float
    bits_nominal: int
    bits_worst: int
    bitrate: int

    @property
    def load_nominal(self) -> float:
        return self.rate_hz * self.bits_nominal / self.bitrate

    @property
    def load_worst(self) -> float:
        return self.rate_hz * self.bits_worst / self.bitrate


@dataclass(frozen=True)
class BudgetReport:
    rows: tuple[BudgetRow, ...]
    bitrate: int

    @property
    def load_nominal(self) -> float:
        return sum(r.load_nominal for r in self.rows)

    @property
    def load_worst(self) -> float:
        return sum(r.load_worst for r in self.rows)

    @property
    def over_warning(self) -> bool:
        return self.load_worst > WARN_LOAD

    def table(self) -> str:
        """A human-readable table (one line per frame, then the total)."""
        head = (f"{'frame':<34} {'id':>8} {'dlc':>3} {'rate_hz':>8} {'bits':>9} "
                f"{'load_%':>13}")
        lines = [head, "-" * len(head)]
        for r in self.rows:
            lines.append(f"{r.name:<34} {r.arbitration_id:>#8x} {r.dlc:>3} {r.rate_hz:>8g} "
                         f"{r.bits_nominal:>4}-{r.bits_worst:<4} "
                         f"{100 * r.load_nominal:>6.2f}-{100 * r.load_worst:<6.2f}")
        lines.append("-" * len(head))
        lines.append(f"{'total at ' + format(self.bitrate, ',') + ' bit/s':<34} {'':>8} "
                     f"{'':>3} {'':>8} {'':>9} "
                     f"{100 * self.load_nominal:>6.2f}-{100 * self.load_worst:<6.2f}")
        return "\n".join(lines)


def bus_budget(
    actuators: Sequence[tuple[ActuatorProfile, float]] | Sequence[tuple[ActuatorProfile, float,
                                                                        int]],
    sensors: Sequence[tuple[SensorProfile, float]] = (),
    *,
    bitrate: int,
) -> BudgetReport:
    """Bus load of ``actuators`` (profile, command rate Hz[, motor id]: one command and one
    reply per tick) and ``sensors`` (profile, broadcast rate Hz) at ``bitrate`` bit/s."""
    if bitrate <= 0:
        raise InputError(f"must be > 0, got {bitrate}", key="bitrate")
    rows: list[BudgetRow] = []
    for entry in actuators:
        prof, rate = entry[0], float(entry[1])
        mid = int(entry[2]) if len(entry) > 2 else prof.default_motor_id  # type: ignore[misc]
        if not (math.isfinite(rate) and rate > 0):
            raise InputError(f"must be a finite number > 0, got {rate}", key="rate")
        n, w = frame_bits(8, extended=prof.command_extended)
        rows.append(BudgetRow(f"{prof.name} command", command_id(prof, mid),
                              prof.command_extended, 8, rate, n, w, bitrate))
        n, w = frame_bits(prof.reply_dlc, extended=prof.reply_extended)
        rows.append(BudgetRow(f"{prof.name} reply", reply_id(prof, mid), prof.reply_extended,
                              prof.reply_dlc, rate, n, w, bitrate))
    for sprof, srate in sensors:
        if not (math.isfinite(srate) and srate > 0):
            raise InputError(f"must be a finite number > 0, got {srate}", key="rate")
        n, w = frame_bits(sprof.dlc, extended=sprof.extended)
        rows.append(BudgetRow(sprof.name, sprof.arbitration_id, sprof.extended, sprof.dlc,
                              float(srate), n, w, bitrate))
    return BudgetReport(tuple(rows), bitrate)
