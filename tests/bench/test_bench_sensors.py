"""Sensor emulators: byte-identical to the codec, at their rate, with counter and flags."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from exo_codmp.hw import codec, list_profiles, load_sensor_profile
from sim_bench.sensors import SensorEmulator

SENSORS = [p.name for p in list_profiles() if p.kind == "sensor"]
PROFILES = Path(__file__).resolve().parents[2] / "hw" / "can_profiles"


@pytest.mark.parametrize("name", SENSORS)
@settings(max_examples=40)
@given(data=st.data())
def test_emulated_frame_is_what_cantools_decodes(name: str, data: st.DataObject) -> None:
    # the independent check: the project's DBC decoded by cantools (values within half a
    # code: the emulator rounds to the nearest code, as a DBC does)
    import cantools

    prof = load_sensor_profile(name)
    db = cantools.database.load_file(str(PROFILES / f"{name}.dbc"))
    emu = SensorEmulator(prof, "x")
    flags = sorted(set().union(*(s.flags.values() for s in prof.signals)))
    values = {n: data.draw(st.floats(prof.signal(n).min, prof.signal(n).max,
                                     allow_nan=False)) for n in emu.signal_names
              if n != prof.status_signal}
    names = data.draw(st.lists(st.sampled_from(flags), max_size=3)) if flags else []
    msg = emu.frame(values, emu.period_s, flags=names)
    got = db.get_message_by_frame_id(prof.arbitration_id).decode(bytes(msg.data),
                                                                 decode_choices=False)
    for n, x in values.items():
        assert abs(got[n] - x) <= abs(prof.signal(n).scale) * 0.5000001, n
    if prof.counter_signal is not None:
        assert got[prof.counter_signal] == 1
    if prof.status_signal is not None:
        bits = prof.signal(prof.status_signal).flags
        assert got[prof.status_signal] == sum(1 << b for b, f in bits.items() if f in names)


def test_frames_carry_rate_counter_flags_and_saturate() -> None:
    prof = load_sensor_profile("foot_insole")
    emu = SensorEmulator(prof, "foot")
    t, frames = 0.0, []
    for _ in range(1000):  # 1 s in 1 ms steps
        t += 1e-3
        if emu.due(t):
            frames.append(emu.frame({"heel_force_n": 1e6, "toe_force_n": 10.0}, t,
                                    flags=["heel_contact"]))
    assert len(frames) == pytest.approx(prof.rate_hz, abs=1)
    readings = [codec.parse_sensor_frame(prof, m.arbitration_id, bytes(m.data)) for m in frames]
    counters = [int(r.counter or 0) for r in readings]
    assert counters[:3] == [1, 2, 3]
    assert all((b - a) % 256 == 1 for a, b in itertools.pairwise(counters))
    assert readings[0].flags == frozenset({"heel_contact"})
    assert readings[0].values["heel_force_n"] == pytest.approx(prof.signal("heel_force_n").max)
    assert readings[0].values["toe_force_n"] == pytest.approx(10.0)


def test_noise_is_seeded() -> None:
    prof = load_sensor_profile("interaction_torque")

    def draw(seed: int) -> list[bytes]:
        emu = SensorEmulator(prof, "interaction", noise_std={"torque_nm": 0.5}, seed=seed)
        return [bytes(emu.frame({"torque_nm": 1.0}, k * 1e-3).data) for k in range(50)]

    assert draw(1) == draw(1) and draw(1) != draw(2)
    vals = [codec.parse_sensor_frame(prof, prof.arbitration_id, d).values["torque_nm"]
            for d in draw(1)]
    assert 0.1 < math.sqrt(sum((v - 1.0) ** 2 for v in vals) / len(vals)) < 1.0
