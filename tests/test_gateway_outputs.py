"""MAVLink outputs of the gateway: JOINT_COMMAND with the FMU's joint torques every cycle (zeros
unless armed), and the optional SET_ATTITUDE_TARGET of the set point. Real FMU, pymavlink over
loopback UDP, python-can virtual bus (tests/gateway_rig.py's Rig)."""

from __future__ import annotations

import copy
import math
import tomllib

import numpy as np
import pytest

from gateway import attitude as att
from gateway import mavlink as gm
from gateway.config import parse_config
from gateway.fmu_host import FmuHost
from gateway.safety import State
from uvms_fmu.errors import ConfigError

from gateway_rig import EXAMPLE, Rig, drain, example_dict

BASE = tomllib.loads(EXAMPLE.read_text())
ARM_SYS, ARM_COMP = 2, 154
TAU = ["tau_q[1]", "tau_q[2]", "tau_q[3]", "tau_q[4]"]


def f32(x):
    return float(np.float32(x))


def make_config(fmu_path, **extra):
    d = example_dict(fmu_path)
    d.update(copy.deepcopy(extra))
    return parse_config(d, "out.toml")


def test_joint_command_config_errors(fmu):
    for value, actual in [([], "[]"), (["tau_q[1]", "tau_q[1]"], "tau_q[1]"), (["tau"], "'tau'"),
                          ([f"tau_q[{k}]" for k in range(1, 10)], "tau_q[9]")]:
        with pytest.raises(ConfigError) as ei:
            make_config(fmu, joint_command={"outputs": value, "target_system": 2})
        assert ei.value.field == "joint_command.outputs" and actual in str(ei.value)
    with pytest.raises(ConfigError) as ei:
        make_config(fmu, joint_command={"outputs": TAU})
    assert ei.value.field == "joint_command.target_system"
    with pytest.raises(ConfigError) as ei:
        make_config(fmu, attitude_target={"target_system": 0})
    assert ei.value.field == "attitude_target.target_system"
    # names the FMU does not have as outputs: at configure time
    for bad in (["tau_q[5]"], ["eta[1]"]):
        cfg = make_config(fmu, joint_command={"outputs": bad, "target_system": 2})
        with pytest.raises(ConfigError) as ei:
            FmuHost(cfg).load()
        assert ei.value.field == "joint_command.outputs[0]", str(ei.value)


def test_joint_command_every_cycle_zero_unless_armed(fmu, dialect):
    cfg = make_config(fmu, joint_command={"outputs": TAU, "target_system": ARM_SYS,
                                          "target_component": ARM_COMP})
    r = Rig(cfg, dialect)
    try:
        gw = r.gw
        gw.configure()
        for _ in range(4):
            r.cycle()
        jc = drain(r.gcs, "JOINT_COMMAND")
        assert len(jc) == 4
        for m in jc:
            c = gm.read_joint_command(m)
            assert (c.target_system, c.target_component, c.mode) == (ARM_SYS, ARM_COMP, gm.MODE_TORQUE)
            assert c.value == (0.0, 0.0, 0.0, 0.0) and m.get_srcSystem() == 1
        r.arm()
        drain(r.gcs, "JOINT_COMMAND")
        for _ in range(10):
            r.cycle()
            m = drain(r.gcs, "JOINT_COMMAND")
            assert len(m) == 1
            sent = gm.read_joint_command(m[0]).value
            assert sent == tuple(f32(gw.outputs[n]) for n in TAU)
        assert any(abs(v) > 1e-3 for v in sent)  # the arm is away from its set point: torque
        # the FMU's own tau_q after that step
        assert list(sent) == [f32(x) for x in gw.fmu.get(TAU)]
        # failsafe: zero torque in the cycle it starts
        r.send_attitude = False
        while gw.state is State.ARMED:
            r.cycle()
        assert gm.read_joint_command(drain(r.gcs, "JOINT_COMMAND")[-1]).value == (0.0,) * 4
        # disarm and shutdown send zeros too
        r.send_attitude = True
        r.cycle()
        r.command(True)
        r.cycle()
        assert gw.state is State.ARMED
        gw.deactivate()
        assert gm.read_joint_command(drain(r.gcs, "JOINT_COMMAND")[-1]).value == (0.0,) * 4
    finally:
        r.close()


def test_attitude_target_carries_the_set_point(fmu, dialect):
    d = copy.deepcopy(BASE["fmu"])
    cfg = make_config(fmu, attitude_target={"target_system": 1, "target_component": 1},
                      fmu={**d, "path": str(fmu), "inputs": {"xi_d[3]": 0.5, "xi_d[6]": 0.7,
                                                             "xi_d[4]": 0.05}})
    r = Rig(cfg, dialect)
    try:
        r.gw.configure()
        for _ in range(3):
            r.cycle()
        assert drain(r.gcs, "SET_ATTITUDE_TARGET") == []  # disarmed: no target
        r.arm()
        for _ in range(3):
            r.cycle()
        got = drain(r.gcs, "SET_ATTITUDE_TARGET")
        assert len(got) == 3  # one per armed cycle (arm() drained the arming cycle's)
        m = got[-1]
        assert m.type_mask == 64 and m.thrust == 0.0  # thrust not used
        assert (m.target_system, m.target_component) == (1, 1)
        assert list(m.q) == [f32(x) for x in att.quaternion_from_euler(0.05, 0.0, 0.7)]
        assert att.euler_from_quaternion(m.q) == pytest.approx((0.05, 0.0, 0.7), abs=1e-6)
        assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate) == (0.0, 0.0, 0.0)
        assert math.isfinite(m.q[0])
    finally:
        r.close()
