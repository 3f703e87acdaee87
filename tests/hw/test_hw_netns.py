"""udp_multicast is allowed exactly where it cannot leave the machine: a network namespace whose
only interface is loopback, detected from the interfaces themselves (no environment variable).

The namespaces are made here (``unshare -n``, as ``sim_bench.netns`` does); the oracle for the
host is ``ip -o link`` (iproute2), not the package's own listing.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from exo_codmp.hw.bus import BusConfigError, in_private_netns, open_bus, udp_multicast_refusal
from sim_bench.netns import netns_available, netns_command

PROBE = textwrap.dedent("""
    import json, os
    from exo_codmp.hw.bus import udp_multicast_refusal
    print(json.dumps({"refusal": udp_multicast_refusal(),
                      "env": sorted(k for k in os.environ if "NETNS" in k)}))
""")


def _host_links() -> list[str]:
    if shutil.which("ip") is None:
        pytest.skip("ip(8) is not installed")
    out = subprocess.run(["ip", "-o", "link", "show"], capture_output=True, text=True,
                         check=True).stdout
    return [ln.split(":")[1].strip().split("@")[0] for ln in out.splitlines() if ":" in ln]


def _probe_in_namespace(setup: str) -> dict:
    ok, why = netns_available()
    if not ok:
        pytest.skip(f"no private network namespace: {why}")
    script = f"set -e\n{setup}\nexec {sys.executable} -c '{PROBE}'"
    env = {k: v for k, v in os.environ.items() if "NETNS" not in k}
    proc = subprocess.run(["unshare", "-n", "sh", "-c", script], capture_output=True,
                          text=True, timeout=60, env=env, check=False)
    if proc.returncode != 0 and "Unknown device type" in proc.stderr:
        pytest.skip(f"the kernel cannot make that interface: {proc.stderr.strip()}")
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_the_host_with_other_interfaces_is_refused_with_one_line() -> None:
    others = [n for n in _host_links() if n != "lo"]
    if not others:
        pytest.skip("this machine has no interface but loopback")
    why = udp_multicast_refusal()
    assert why is not None and "\n" not in why
    assert others[0] in why  # names what could carry the frames out
    assert in_private_netns() is False
    with pytest.raises(BusConfigError, match="private network namespace"):
        open_bus(interface="udp_multicast", channel="239.74.163.2")


@pytest.mark.netns
def test_a_loopback_only_namespace_is_allowed_without_any_variable() -> None:
    out = _probe_in_namespace("ip link set lo up && ip link set lo multicast on && "
                              "ip route add 224.0.0.0/4 dev lo")
    assert out == {"refusal": None, "env": []}


@pytest.mark.netns
def test_loopback_down_still_cannot_leave_the_machine() -> None:
    assert _probe_in_namespace("true")["refusal"] is None  # a fresh namespace: lo down


@pytest.mark.netns
@pytest.mark.parametrize("add", ["ip link add d0 type dummy",
                                 "ip link add v0 type veth peer name v1"])
def test_a_namespace_with_another_interface_is_refused(add: str) -> None:
    out = _probe_in_namespace(f"ip link set lo up && {add}")  # left DOWN: still refused
    name = add.split()[3]
    assert out["refusal"] is not None and name in out["refusal"], out


@pytest.mark.netns
def test_the_bench_helper_namespace_opens_a_bus() -> None:
    ok, why = netns_available()
    if not ok:
        pytest.skip(f"no private network namespace: {why}")
    code = ("from exo_codmp.hw.bus import open_bus; "
            "b = open_bus(interface='udp_multicast', channel='239.74.163.9'); b.shutdown(); "
            "print('opened')")
    env = {k: v for k, v in os.environ.items() if "NETNS" not in k}
    proc = subprocess.run(netns_command([sys.executable, "-c", code]), capture_output=True,
                          text=True, timeout=60, env=env, check=False)
    assert proc.returncode == 0 and proc.stdout.strip() == "opened", proc.stderr
