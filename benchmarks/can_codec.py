"""CAN codec and virtual-bus timings: ``python3 benchmarks/can_codec.py [--n N]``.

Prints a table, then one JSON object per line (``name``, ``median_us``, ``p99_us``, ``n``).
Round trips: one command from an ActuatorDriver through python-can's ``virtual`` bus to a
device-side responder (the device codec) and its reply back, either polled in one thread
(lockstep) or with the responder in a second thread.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can
import numpy as np

from exo_codmp.hw import (
    ActuatorDriver,
    CanNode,
    load_actuator_profile,
    load_sensor_profile,
    make_command,
    make_reply,
    make_sensor_frame,
    parse_command,
    parse_reply,
    parse_sensor_frame,
)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "hw"))
from hw_helpers import Responder


def _time(fn: Callable[[], object], n: int) -> np.ndarray:
    for _ in range(min(200, n)):
        fn()
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out * 1e6


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5000)
    args = ap.parse_args()
    n = args.n
    prof = load_actuator_profile("ak80-9_mit_v2")
    sens = load_sensor_profile("interaction_torque")
    cmd = make_command(prof, p_rad=0.4, v_rad_s=-1.0, kp=40.0, kd=1.0, tau_ff_nm=2.0)
    rep = make_reply(prof, motor_id=1, p_rad=0.4, v_rad_s=-1.0, tau_nm=2.0, temperature_c=35.0)
    sf = make_sensor_frame(sens, torque_nm=3.2, status=0, counter=1)
    results: dict[str, np.ndarray] = {
        "make_command": _time(lambda: make_command(prof, p_rad=0.4, v_rad_s=-1.0, kp=40.0,
                                                   kd=1.0, tau_ff_nm=2.0), n),
        "parse_reply": _time(lambda: parse_reply(prof, rep.data, 0), n),
        "parse_command": _time(lambda: parse_command(prof, 1, cmd.data), n),
        "make_reply": _time(lambda: make_reply(prof, motor_id=1, p_rad=0.4, v_rad_s=-1.0,
                                               tau_nm=2.0, temperature_c=35.0), n),
        "make_sensor_frame": _time(lambda: make_sensor_frame(sens, torque_nm=3.2, status=0,
                                                             counter=1), n),
        "parse_sensor_frame": _time(lambda: parse_sensor_frame(sens, 0x110, sf.data), n),
    }
    # the codec objects a driver or emulator keeps (built once per profile), the pure-torque
    # command encoding of the runtime (p = v = kp = kd = 0), the drivers' receive paths
    # (decode + state + counters, no bus)
    from exo_codmp.hw import SensorDriver
    from exo_codmp.hw.codec import ActuatorCodec, SensorCodec

    ac, sc = ActuatorCodec(prof), SensorCodec(sens)
    results["codec.encode_command"] = _time(lambda: ac.encode_command(
        p_rad=0.4, v_rad_s=-1.0, kp=40.0, kd=1.0, tau_ff_nm=2.0), n)
    results["codec.decode_reply"] = _time(lambda: ac.decode_reply(rep.data, 0), n)
    results["codec.command_fields"] = _time(lambda: ac.command_fields(cmd.data), n)
    results["codec.reply_data"] = _time(lambda: ac.reply_data(1, 0.4, -1.0, 2.0, 35.0, 0, 24.0),
                                        n)
    results["codec.sensor_decode"] = _time(lambda: sc.decode(sf.data, 0x110), n)
    results["torque_only_encode"] = _time(lambda: ac.torque_only_data(2.0), n)
    host = can.Bus(interface="virtual", channel="bench_on_frame")
    node = CanNode(host)
    act = ActuatorDriver(node, prof)
    sdrv = SensorDriver(node, sens)
    rep_msg = rep.to_message()
    clock = [0.0]

    def act_frame() -> None:
        clock[0] += 1e-3
        act.on_frame(rep_msg, clock[0])

    frames = [make_sensor_frame(sens, torque_nm=3.2, status=0, counter=c % 256).to_message()
              for c in range(256)]

    def sensor_frame() -> None:
        clock[0] += 1e-3
        sdrv.on_frame(frames[round(clock[0] * 1e3) % 256], clock[0])

    results["actuator_on_frame"] = _time(act_frame, n)
    results["sensor_on_frame"] = _time(sensor_frame, n)
    node.close()
    host.shutdown()
    # lockstep round trip on virtual, one thread
    host = can.Bus(interface="virtual", channel="bench_lockstep")
    dev = can.Bus(interface="virtual", channel="bench_lockstep")
    node = CanNode(host)
    act = ActuatorDriver(node, prof)
    resp = Responder(dev, prof, None)
    act.enter_motor_mode(0.0)
    resp.poll()
    node.poll(0.0)

    def lockstep() -> None:
        t = time.perf_counter()
        act.command(t, p_rad=0.1, v_rad_s=0.0, kp=10.0, kd=0.2, tau_ff_nm=0.5)
        resp.poll()
        node.poll(time.perf_counter())

    results["virtual_lockstep_round_trip"] = _time(lockstep, n)
    node.close()
    host.shutdown()
    dev.shutdown()
    # round trip with the responder in its own thread (blocking receive on both ends)
    host = can.Bus(interface="virtual", channel="bench_threaded")
    dev = can.Bus(interface="virtual", channel="bench_threaded")
    node = CanNode(host)
    act = ActuatorDriver(node, prof, reply_timeout_s=1.0)
    resp = Responder(dev, prof, None)
    stop = threading.Event()
    th = threading.Thread(target=resp.serve, args=(stop, 0.05), daemon=True)
    th.start()
    act.enter_motor_mode(time.perf_counter())

    def threaded() -> None:
        before = act.counters.replies
        act.command(time.perf_counter(), p_rad=0.1, v_rad_s=0.0, kp=10.0, kd=0.2,
                    tau_ff_nm=0.5)
        while act.counters.replies == before:
            msg = host.recv(timeout=1.0)
            if msg is None:
                raise RuntimeError("no reply")
            node.dispatch(msg, time.perf_counter())

    results["virtual_threaded_round_trip"] = _time(threaded, min(n, 2000))
    stop.set()
    th.join()
    node.close()
    host.shutdown()
    dev.shutdown()

    print(f"{'name':<30} {'median_us':>10} {'p99_us':>10} {'n':>6}")
    for name, us in results.items():
        print(f"{name:<30} {np.median(us):>10.2f} {np.percentile(us, 99):>10.2f} {len(us):>6}")
    for name, us in results.items():
        print(json.dumps({"name": f"can.{name}", "median_us": round(float(np.median(us)), 3),
                          "p99_us": round(float(np.percentile(us, 99)), 3), "n": len(us)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
