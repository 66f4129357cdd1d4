"""The gateway loop end to end: python-can's virtual bus for the ESCs, pymavlink over loopback UDP
for the sensors and the ground station, the real controller FMU. Time is simulated: cycle(now) is
called with now = k * period, so the timeouts are exact and the test is fast."""

from __future__ import annotations

import math
import socket
import time

import can
import pytest

from gateway import dronecan as dc
from gateway import mavlink as gm
from gateway.config import parse_config
from gateway.loop import ACTIVE, FINALIZED, INACTIVE, LifecycleError
from gateway.safety import State

from gateway_rig import DT, GCS, Rig, drain, example_dict


@pytest.fixture
def rig(fmu, dialect):
    r = Rig(parse_config(example_dict(fmu), "test.toml"), dialect)
    r.gw.configure()
    try:
        yield r
    finally:
        r.close()


def test_arm_only_from_the_ground_station_then_commands_flow(rig):
    gw = rig.gw
    assert gw.lifecycle == INACTIVE and gw.state is State.DISARMED
    # arm with no sensor data yet: refused, and why
    rig.command(True)
    rig.cycle(sensors=False)
    assert gw.state is State.DISARMED
    assert rig.acks(rig.gcs) == [1]  # MAV_RESULT_TEMPORARILY_REJECTED
    assert any("missing input eta[4]" in e for e in gw.errors)
    for _ in range(3):
        rig.cycle()
    assert all(c == [0] * 8 for c in rig.raw_commands)  # disarmed: zeros, every cycle
    assert len(rig.raw_commands) == rig.k and rig.node_status >= 1
    # a system that is not a ground station: ignored, no ack
    rig.command(True, rig.rogue)
    rig.cycle()
    assert gw.state is State.DISARMED and gw.stats["arm_denied"] == 1 and rig.acks(rig.rogue) == []
    # another vehicle's id: ignored
    rig.command(True, target=7)
    rig.cycle()
    assert gw.state is State.DISARMED
    # the ground station
    rig.command(True)
    rig.cycle()
    assert gw.state is State.ARMED and gw.lifecycle == ACTIVE, gw.errors
    assert rig.acks(rig.gcs)[-1] == 0
    first = rig.raw_commands[-1]
    step = gw.config.safety.slew_rate * DT
    assert max(abs(c) for c in first) <= dc.commands_from_normalised(step) + 1  # slew-limited
    for _ in range(30):
        rig.cycle()
    last = rig.raw_commands[-1]
    assert any(c != 0 for c in last)
    assert last == [dc.commands_from_normalised(x) for x in gw.commands]
    limit = dc.commands_from_normalised(gw.config.safety.max_command)
    assert all(abs(c) <= limit for c in last)
    # direction reversal: outputs[1] (esc[2]) is reversed in the example
    o = gw.outputs
    for m in gw.config.outputs:
        v = gw.commands[m.esc_index]
        if abs(v) < gw.config.safety.max_command - 1e-9 and abs(o[m.fmu]) > 1e-3:
            assert v == pytest.approx(-o[m.fmu] if m.reverse else o[m.fmu])
    # the ground station disarms: zero in that cycle, and why
    rig.command(False)
    rig.cycle()
    assert gw.state is State.DISARMED and gw.reasons == [f"disarmed by system {GCS}"]
    assert rig.raw_commands[-1] == [0] * 8
    assert gw.stats["mav_errors"] == 0 and gw.stats["can_errors"] == 0, list(gw.errors)


def test_attitude_lost_failsafe_within_the_timeout(rig):
    rig.arm()
    gw = rig.gw
    for _ in range(20):
        rig.cycle()
    assert any(c != 0 for c in rig.raw_commands[-1])
    rig.send_attitude = False
    last_attitude = rig.now - DT
    timeout = next(i.timeout for i in gw.config.inputs if i.message == "ATTITUDE")
    while gw.state is State.ARMED:
        now = rig.now
        rig.cycle()
        assert now <= last_attitude + timeout + DT + 1e-9, "no failsafe within one cycle of the timeout"
    assert now > last_attitude + timeout
    assert gw.state is State.FAILSAFE
    assert any(r.startswith("stale input eta[4]") for r in gw.reasons), gw.reasons
    assert rig.raw_commands[-1] == [0] * 8  # zero in the same cycle
    # attitude back: still failsafe (latched) until the ground station arms again
    rig.send_attitude = True
    for _ in range(3):
        rig.cycle()
        assert rig.raw_commands[-1] == [0] * 8
    rig.command(True)
    rig.cycle()
    assert gw.state is State.ARMED


def test_esc_telemetry_loss_fails_the_thruster_and_tells_the_fmu(rig):
    rig.arm()
    gw = rig.gw
    for _ in range(10):
        rig.cycle()
    assert gw.fmu.get(["thruster_enabled[4]"]) == [True]
    rig.silent_escs = {3}
    for _ in range(40):
        rig.cycle()
    assert gw.failed_escs == {3}
    assert gw.fmu.get(["thruster_enabled[4]", "thruster_enabled[3]"]) == [False, True]
    assert gw.state is State.ARMED  # degraded, not failsafe: the FMU re-allocates
    assert rig.raw_commands[-1][3] == 0 and any(c != 0 for c in rig.raw_commands[-1])
    status = drain(rig.gcs, "UVMS_CONTROLLER_STATUS")
    assert status and status[-1].thruster_failed == 1 << 3 and status[-1].failsafe_state == 1
    rig.silent_escs = set()  # telemetry back: the thruster is usable again
    for _ in range(6):
        rig.cycle()
    assert gw.failed_escs == set() and gw.fmu.get(["thruster_enabled[4]"]) == [True]


def test_nan_from_the_fmu_is_a_failsafe(rig, monkeypatch):
    rig.arm()
    gw = rig.gw
    rig.cycle()
    real = gw.fmu.step
    monkeypatch.setattr(gw.fmu, "step", lambda inputs, dt: {**real(inputs, dt), "esc[2]": math.nan})
    rig.cycle()
    assert gw.state is State.FAILSAFE and gw.reasons == ["non-finite FMU output esc[2]"]
    assert rig.raw_commands[-1] == [0] * 8


def test_garbage_from_the_buses_does_not_crash_the_loop(rig):
    rig.arm()
    gw = rig.gw
    d = rig.dialect
    # a NaN attitude is not passed to the FMU; a JOINT_STATE with count > 8 is rejected
    rig.gcs.mav.send(d.MAVLink_attitude_message(0, math.nan, 0, 0, 0, 0, 0))
    bad = gm.joint_state_message(d, 0, [0.0] * 4)
    bad.count = 9
    rig.gcs.mav.send(bad)
    # then bytes that are not MAVLink (the parser resynchronises after them)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    port = rig.gw_mav.port.getsockname()[1]
    for junk in (b"\xfd\xff" + bytes(range(40)), b"\xfe\x09" + bytes(20), bytes(300)):
        sock.sendto(junk, ("127.0.0.1", port))
    sock.close()
    for can_id, data in [(0x123, b"\x01"), (0x0704060A, b""), (0x0704060A, b"\x00" * 8),
                         (dc.message_can_id(16, dc.ESC_STATUS_ID, 21), b"\x01\x02\x03\x04\x05\x06\x07\x80"),
                         (0x1FFFFFFF, b"\xff" * 8)]:
        rig.esc_bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=can_id > 0x7FF))
    rig.cycle(sensors=False)
    assert gw.stats["can_rejected"] >= 1 and gw.stats["sensor_rejected"] >= 1
    assert gw.stats["mav_errors"] >= 1 and any("JOINT_STATE" in e for e in gw.errors)
    assert math.isfinite(gw.values["eta[4]"]) and gw.values["eta[4]"] == pytest.approx(0.01)
    for _ in range(5):
        rig.cycle()
    assert gw.state is State.ARMED


def test_lifecycle(fmu, dialect):
    r = Rig(parse_config(example_dict(fmu), "test.toml"), dialect)
    try:
        gw = r.gw
        with pytest.raises(LifecycleError):
            gw.cycle(0.0)
        with pytest.raises(LifecycleError):
            gw.activate(0.0)
        gw.configure()
        with pytest.raises(LifecycleError):
            gw.configure()
        assert gw.activate(0.0)[0] == "missing input eta[1]: never received"
        for _ in range(3):
            r.cycle()
        assert gw.activate(r.now) == [] and gw.lifecycle == ACTIVE
        r.cycle()
        gw.deactivate()
        assert gw.lifecycle == INACTIVE and gw.reasons == ["disarmed"]
        r.collect()
        assert r.raw_commands[-1] == [0] * 8
        gw.shutdown()
        assert gw.lifecycle == FINALIZED and gw.fmu.slave is None
        r.collect()
        assert r.raw_commands[-1] == [0] * 8
        gw.shutdown()  # idempotent
    finally:
        r.close()


def test_run_at_a_fixed_rate(rig):
    gw = rig.gw
    t = time.monotonic()
    gw.run(cycles=10)
    assert 0.08 <= time.monotonic() - t < 1.0
    assert gw.stats["cycles"] == 10
