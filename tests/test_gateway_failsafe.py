"""Every failsafe path of issue item 5, with safety.failsafe_action = "zero" and = "hold".

A hold keeps controlling to the pose latched at the failsafe's entry. Only a lost ground station
(no HEARTBEAT for safety.gcs_timeout) can be held: a stale or missing input, a non-finite FMU output
or an FMU error make it impossible (zero thrust in both modes), and a hold that meets one of them
falls back to zero thrust for good. Disarm is always zero. Real FMU, virtual CAN bus, loopback UDP.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gateway.config import parse_config
from gateway.fmu_host import FmuError
from gateway.safety import Output, State

from gateway_rig import DT, GCS, Rig, drain, example_dict

GCS_TIMEOUT = 0.5
ZERO8 = [0] * 8
f32 = lambda x: float(np.float32(x))  # noqa: E731


class HbRig(Rig):
    """Rig whose ground station also sends a HEARTBEAT every cycle (unless told not to)."""

    send_heartbeat = True

    def sensors(self):
        super().sensors()
        if self.send_heartbeat:
            d = self.dialect
            self.gcs.mav.send(d.MAVLink_heartbeat_message(d.MAV_TYPE_GCS, d.MAV_AUTOPILOT_INVALID, 0, 0,
                                                          d.MAV_STATE_ACTIVE, 3))


def make_rig(fmu, dialect, action):
    d = example_dict(fmu)
    d["safety"].update({"failsafe_action": action, "gcs_timeout": GCS_TIMEOUT})
    d["planner"] = {"mode": "vehicle", "duration": 5.0}
    r = HbRig(parse_config(d, f"{action}.toml"), dialect)
    r.gw.configure()
    return r


@pytest.fixture(params=["zero", "hold"])
def rig(request, fmu, dialect):
    r = make_rig(fmu, dialect, request.param)
    try:
        yield r
    finally:
        r.close()


def arm(r):
    r.arm(check=False)
    assert r.gw.state is State.ARMED, r.gw.reasons
    for _ in range(10):
        r.cycle()
    assert any(c != 0 for c in r.raw_commands[-1])


def status(r):
    return drain(r.gcs, "UVMS_CONTROLLER_STATUS")


def test_arm_refused_without_sensors_or_ground_station(rig):
    gw = rig.gw
    assert gw.activate(0.0)[0] == "missing input eta[1]: never received"
    rig.send_heartbeat = False
    for _ in range(3):
        rig.cycle()
    refused = gw.activate(rig.now)
    assert refused == [f"ground station lost: no HEARTBEAT from system ids [{GCS}] within {GCS_TIMEOUT:g} s"]
    assert gw.state is State.DISARMED and rig.raw_commands[-1] == ZERO8


def test_stale_input_is_zero_in_both_modes(rig):
    arm(rig)
    gw = rig.gw
    rig.send_attitude = False
    while gw.state is State.ARMED:
        rig.cycle()
    assert gw.output is Output.ZERO and rig.raw_commands[-1] == ZERO8
    assert any(x.startswith("stale input eta[4]") for x in gw.reasons)
    rig.send_attitude = True
    for _ in range(3):
        rig.cycle()
        assert rig.raw_commands[-1] == ZERO8  # latched


def test_nan_output_is_zero_in_both_modes(rig, monkeypatch):
    arm(rig)
    gw = rig.gw
    real = gw.fmu.step
    monkeypatch.setattr(gw.fmu, "step", lambda inputs, dt: {**real(inputs, dt), "esc[3]": math.nan})
    rig.cycle()
    assert gw.state is State.FAILSAFE and gw.reasons == ["non-finite FMU output esc[3]"]
    assert gw.output is Output.ZERO and rig.raw_commands[-1] == ZERO8


def test_fmu_error_is_zero_in_both_modes(rig, monkeypatch):
    arm(rig)
    gw = rig.gw

    def broken(inputs, dt):
        raise FmuError("UVMSController: doStep at t = 0.1 s failed: test")

    monkeypatch.setattr(gw.fmu, "step", broken)
    rig.cycle()
    assert gw.state is State.FAILSAFE and gw.reasons[0].startswith("FMU error: UVMSController")
    assert gw.output is Output.ZERO and rig.raw_commands[-1] == ZERO8
    assert gw.activate(rig.now) != []  # permanent: arming is refused


def test_disarm_is_zero_in_both_modes(rig):
    arm(rig)
    rig.command(False)
    rig.cycle()
    assert rig.gw.state is State.DISARMED and rig.gw.output is Output.ZERO
    assert rig.raw_commands[-1] == ZERO8


def test_ground_station_lost(rig):
    """zero: thrust cut. hold: the pose at entry is held while the sensors are fresh; a stale
    input then falls back to zero thrust, latched."""
    arm(rig)
    gw = rig.gw
    action = gw.config.safety.failsafe_action
    # a goal is running when the ground station goes away
    rig.gcs.mav.send(rig.dialect.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 0, 2.0, 0.0, 0.5, 0, 0, 0, 0, 0, 0, 0.0, 0))
    rig.cycle()
    assert gw.stats["goals"] == 1 and gw.trajectory is not None
    rig.send_heartbeat = False
    last_hb = rig.now - DT
    while gw.state is State.ARMED:
        now = rig.now
        rig.cycle()
    assert last_hb + GCS_TIMEOUT < now <= last_hb + GCS_TIMEOUT + DT + 1e-9  # within one cycle
    assert gw.reasons == [f"ground station lost: no HEARTBEAT from system ids [{GCS}] within {GCS_TIMEOUT:g} s"]
    if action == "zero":
        assert gw.output is Output.ZERO and rig.raw_commands[-1] == ZERO8
        status(rig)
        for _ in range(11):  # one UVMS_CONTROLLER_STATUS at least (status_hz = 10)
            rig.cycle()
            assert rig.raw_commands[-1] == ZERO8
        assert status(rig)[-1].failsafe_state == 3  # OUTPUTS_ZERO
        return
    # hold: x, y, z, yaw and the joints latched from the measurements, roll / pitch set points kept
    assert gw.output is Output.HOLD and gw.trajectory is None
    want = [0.0, 0.0, 0.0, 0.0, 0.0, f32(0.1), 0.0, 0.5, 0.5, 0.0]
    assert gw.hold_pose == want
    steps = gw.stats["fmu_steps"]
    status(rig)
    for _ in range(11):
        rig.cycle()
    assert gw.stats["fmu_steps"] == steps + 11  # still controlling
    names = [f"xi_d[{k}]" for k in range(1, 11)]
    assert gw.fmu.get(names) == want
    assert gw.fmu.get([f"xidot_d[{k}]" for k in range(1, 11)]) == [0.0] * 10
    assert any(c != 0 for c in rig.raw_commands[-1])
    assert status(rig)[-1].failsafe_state == 2  # HOLD
    # goals are not taken while in a failsafe
    rig.gcs.mav.send(rig.dialect.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 0, 3.0, 0.0, 0.5, 0, 0, 0, 0, 0, 0, 0.0, 0))
    rig.cycle()
    assert gw.stats["goal_rejected"] == 1 and gw.fmu.get(names) == want
    # a stale input while holding: zero thrust in that cycle, for good
    rig.send_attitude = False
    while gw.output is Output.HOLD:
        rig.cycle()
    assert gw.output is Output.ZERO and rig.raw_commands[-1] == ZERO8
    assert any(x.startswith("stale input eta[4]") for x in gw.reasons)
    rig.send_attitude = rig.send_heartbeat = True
    for _ in range(11):
        rig.cycle()
        assert rig.raw_commands[-1] == ZERO8
    assert status(rig)[-1].failsafe_state == 3
    # arming again leaves the failsafe (and the hold)
    rig.command(True)
    rig.cycle()
    assert gw.state is State.ARMED and gw.output is Output.RUN and gw.hold_pose is None
