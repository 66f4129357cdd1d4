"""The shipped gateway examples load, and the ODOMETRY one (signing, hold, end-effector planner)
configures with the real FMUs; the message ids the loop hard-codes are the dialect's."""

from __future__ import annotations

import tomllib
import uuid
from pathlib import Path

import can
import pytest

from gateway import loop as gl
from gateway import mavlink as gm
from gateway.config import load_config, parse_config
from uvms_fmu.errors import ConfigError
from uvms_fmu.fmu.testing import build_once

from gateway_rig import free_port

GW = Path(__file__).resolve().parents[1] / "gateway"
KEY = bytes(range(7, 39))


def test_example_and_vesc_example_load():
    c = load_config(GW / "example.toml")
    assert c.can.esc_protocol == "dronecan" and c.planner.mode == "vehicle" and c.planner.path is None
    assert c.joint_command.outputs == tuple(f"tau_q[{j}]" for j in range(1, 5))
    assert c.safety.failsafe_action == "zero" and c.safety.gcs_timeout is None and c.mavlink.signing is None
    v = load_config(GW / "example_vesc.toml")
    assert v.can.esc_protocol == "vesc" and v.vesc.command == "rpm" and v.vesc.max_erpm == 25000
    assert [o.esc_index for o in v.outputs] == list(range(23, 31))


def odometry_example(tmp_path, fmus=None):
    data = tomllib.loads((GW / "example_odometry.toml").read_text())
    key = tmp_path / "signing.key"
    key.write_text(KEY.hex())
    data["mavlink"]["signing"]["key_file"] = str(key)
    if fmus is not None:
        data["fmu"]["path"] = str(fmus["UVMSController", 2])
        data["planner"]["path"] = str(fmus["UVMSPlanner", 2])
    return parse_config(data, "example_odometry.toml", base_dir=GW)


def test_odometry_example_needs_its_key_file():
    if (GW / "signing.key").exists():
        pytest.skip("gateway/signing.key exists (made by a user, as the example says)")
    with pytest.raises(ConfigError) as ei:
        load_config(GW / "example_odometry.toml")
    assert ei.value.field == "mavlink.signing.key_file" and "readable key file" in str(ei.value)


def test_odometry_example_configures_with_the_fmus(tmp_path, tmp_path_factory, dialect):
    fmus = build_once(tmp_path_factory.getbasetemp() / "fmus")
    c = odometry_example(tmp_path, fmus)
    assert c.mavlink.signing.key == KEY and c.mavlink.signing.unsigned_sensors
    assert c.safety.failsafe_action == "hold" and c.planner.mode == "end_effector"
    assert {i.source for i in c.inputs} >= {"ODOMETRY.vx", "ODOMETRY.yaw", "ODOMETRY.rollspeed"}
    bus = can.Bus(interface="virtual", channel=f"ex_{uuid.uuid4().hex}")
    conn = gm.connect(f"udpin:127.0.0.1:{free_port()}", dialect, source_system=1, source_component=1)
    gw = gl.Gateway(c, bus=bus, mavlinks=[conn], dialect=dialect)
    try:
        gw.configure()
        assert gw.planner.slave is not None and conn.mav.signing.secret_key == KEY
        assert gw.setpoint["xi_d"][2] == 0.5
        gw.cycle(0.0)
        assert gw.activate(0.0)[0].startswith("missing input")
    finally:
        gw.shutdown()
        conn.close()
        bus.shutdown()


def test_hard_coded_message_ids_are_the_dialects(dialect):
    for name, msg_id in gl.SENSOR_MESSAGE_IDS.items():
        assert getattr(dialect, f"MAVLINK_MSG_ID_{name}") == msg_id
    assert dialect.MAVLINK_MSG_ID_COMMAND_LONG == gl._MSG_COMMAND_LONG
    assert dialect.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED == gl._MSG_SET_POSITION_TARGET_LOCAL_NED
    assert dialect.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE == gl.ATTITUDE_TARGET_THROTTLE_IGNORE
    assert (dialect.MAV_FRAME_LOCAL_NED, dialect.MAV_FRAME_BODY_FRD, dialect.MAV_FRAME_LOCAL_FRD) == \
        (gm.MAV_FRAME_LOCAL_NED, gm.MAV_FRAME_BODY_FRD, gm.MAV_FRAME_LOCAL_FRD)
    from gateway import goals

    assert (dialect.POSITION_TARGET_TYPEMASK_X_IGNORE, dialect.POSITION_TARGET_TYPEMASK_Y_IGNORE,
            dialect.POSITION_TARGET_TYPEMASK_Z_IGNORE, dialect.POSITION_TARGET_TYPEMASK_YAW_IGNORE) == \
        (goals.X_IGNORE, goals.Y_IGNORE, goals.Z_IGNORE, goals.YAW_IGNORE)
