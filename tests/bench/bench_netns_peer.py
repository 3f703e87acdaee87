"""Run INSIDE a private network namespace (spawned by test_bench_netns.py via run_in_netns).

Starts ``exo-codmp sim actuator`` or ``exo-codmp sim leg`` as a separate process on
udp_multicast, then acts as the controller in this process; prints one JSON line.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import can

from exo_codmp.hw import codec, load_actuator_profile, load_sensor_profile

GROUP = "239.74.163.2"


def main(mode: str) -> int:
    prof = load_actuator_profile("ak80-9_mit_v2")
    argv = [sys.executable, "-m", "exo_codmp", "sim"]
    if mode == "actuator":
        argv += ["actuator", "--profile", prof.name, "--interface", "udp_multicast",
                 "--channel", GROUP, "--duration", "6"]
    else:
        argv += ["leg", "nominal", "--interface", "udp_multicast", "--channel", GROUP,
                 "--duration", "6"]
    peer = subprocess.Popen(argv, stderr=subprocess.PIPE, text=True)
    bus = can.Bus(interface="udp_multicast", channel=GROUP)
    out: dict[str, object] = {"mode": mode}
    try:
        rid = codec.reply_id(prof)
        enter = codec.make_enter_motor_mode(prof).to_message()
        deadline = time.monotonic() + 60.0  # the peer process may take long to start
        first = None
        while first is None and time.monotonic() < deadline:
            bus.send(enter)
            t_end = time.monotonic() + 0.02
            while time.monotonic() < t_end:
                msg = bus.recv(timeout=0.005)
                if msg is not None and msg.arbitration_id == rid and msg.dlc == prof.reply_dlc:
                    first = msg
                    break
        out["answered"] = first is not None
        cmd = codec.make_command(prof, p_rad=0.0, v_rad_s=0.0, kp=0.0, kd=0.0, tau_ff_nm=2.0)
        n_rep, torques, sensor_ids, rtts = 0, [], set(), []
        for _ in range(300):
            t_send = time.monotonic()
            bus.send(cmd.to_message())
            got = False
            t_end = t_send + 0.01
            while time.monotonic() < t_end:
                msg = bus.recv(timeout=0.002)
                if msg is None:
                    continue
                if msg.arbitration_id == rid and msg.dlc == prof.reply_dlc:
                    if not got:
                        rtts.append(time.monotonic() - t_send)
                    got = True
                    n_rep += 1
                    torques.append(codec.parse_reply(prof, bytes(msg.data), rid).tau_nm)
                elif msg.arbitration_id != cmd.arbitration_id:
                    sensor_ids.add(msg.arbitration_id)
                if got and mode == "actuator":
                    break
        out["replies"] = n_rep
        out["last_torque_nm"] = torques[-1] if torques else None
        out["sensor_ids"] = sorted(sensor_ids)
        out["interaction_id"] = load_sensor_profile("interaction_torque").arbitration_id
        rtts.sort()
        out["rtt_median_us"] = 1e6 * rtts[len(rtts) // 2] if rtts else None
    finally:
        bus.shutdown()
        peer.terminate()
        try:
            _, err = peer.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            peer.kill()
            _, err = peer.communicate()
        out["peer_rc"] = peer.returncode
        out["peer_stderr"] = err.strip().splitlines()[-1:] if err else []
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
