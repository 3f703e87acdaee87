"""Run commands inside a private network namespace whose only interface is loopback.

python-can's ``udp_multicast`` interface sends to a multicast group on the default
network interface. The bench, its tests and benchmarks use it only inside a namespace made
here: ``unshare -n`` (a fresh namespace, root or user namespaces needed), ``lo`` brought up
with multicast enabled and ``224.0.0.0/4`` routed to it. No frame can leave the machine.
Whether a process may use udp_multicast is decided from its namespace's interfaces alone
(``exo_codmp.hw.bus.in_private_netns``: no interface but loopback); nothing here marks the
processes it starts.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
from collections.abc import Mapping, Sequence

__all__ = ["netns_available", "netns_command", "run_in_netns"]

_SETUP = (
    "ip link set lo up && ip link set lo multicast on && "
    "ip route add 224.0.0.0/4 dev lo && exec \"$@\""
)


def netns_command(argv: Sequence[str]) -> list[str]:
    """The argv that runs ``argv`` in a new private network namespace with multicast on lo."""
    unshare = shutil.which("unshare")
    if unshare is None:
        raise OSError("unshare(1) not found: cannot make a private network namespace")
    return [unshare, "-n", "sh", "-c", _SETUP, "netns", *argv]


@functools.lru_cache(maxsize=1)
def netns_available() -> tuple[bool, str]:
    """Whether private namespaces work here, and a one-line reason when they do not."""
    if shutil.which("unshare") is None:
        return False, "unshare(1) is not installed"
    if shutil.which("ip") is None:
        return False, "ip(8) from iproute2 is not installed"
    try:
        proc = subprocess.run(
            netns_command(["true"]), capture_output=True, text=True, timeout=10, check=False
        )
    except (OSError, subprocess.TimeoutExpired) as err:
        return False, f"unshare -n failed: {err}"
    if proc.returncode != 0:
        msg = (proc.stderr or proc.stdout).strip().splitlines()
        return False, f"unshare -n failed: {msg[-1] if msg else proc.returncode}"
    return True, ""


def run_in_netns(
    argv: Sequence[str],
    *,
    env: Mapping[str, str] | None = None,
    timeout: float | None = None,
    check: bool = False,
) -> subprocess.CompletedProcess[str]:
    """Run ``argv`` (``[sys.executable, "-m", ...]``) in a private namespace, capturing output."""
    return subprocess.run(
        netns_command(argv),
        env=dict(os.environ if env is None else env),
        capture_output=True,
        text=True,
        timeout=timeout,
        check=check,
    )
