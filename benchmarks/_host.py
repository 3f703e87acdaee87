"""What the host did to this VM while a benchmark ran: CPU time stolen by the hypervisor.

``steal`` in ``/proc/stat`` is the time a virtual CPU was ready to run but the hypervisor ran
something else instead. On this shared 2-vCPU machine it is the main source of deadline misses
that no code of ours can remove, so the timing benchmarks report it next to their miss rates.
"""

from __future__ import annotations

from pathlib import Path

_STAT = Path("/proc/stat")


def cpu_times() -> tuple[int, int] | None:
    """(steal, total) jiffies summed over all CPUs, or None where /proc/stat has no steal."""
    try:
        first = _STAT.read_text().split("\n", 1)[0].split()
    except OSError:
        return None
    if len(first) < 9 or first[0] != "cpu":
        return None
    fields = [int(x) for x in first[1:]]
    # user nice system idle iowait irq softirq steal [guest guest_nice]: guest time is
    # already counted in user/nice
    return fields[7], sum(fields[:8])


class StealMeter:
    """``with StealMeter() as m: ...`` then ``m.percent``: the share of all CPUs' time in the
    block that the hypervisor stole (None where the kernel does not report it)."""

    def __init__(self) -> None:
        self.percent: float | None = None
        self._start: tuple[int, int] | None = None

    def __enter__(self) -> StealMeter:
        self._start = cpu_times()
        return self

    def __exit__(self, *exc: object) -> None:
        end = cpu_times()
        if self._start is None or end is None:
            return
        total = end[1] - self._start[1]
        if total > 0:
            self.percent = round(100.0 * (end[0] - self._start[0]) / total, 2)
