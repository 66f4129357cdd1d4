"""ODOMETRY as a sensor input: the configuration accepts its fields, the quaternion conversions
(against pymavlink's own Quaternion class and rotations worked out by hand), and the loop feeding
body velocity nu[1..3] and attitude eta[4..6] from ODOMETRY over loopback UDP into the real FMU."""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from pymavlink.quaternion import QuaternionBase as Quaternion  # numpy version

from gateway import attitude as att
from gateway import mavlink as gm
from gateway.config import parse_config
from gateway.safety import State
from uvms_fmu.errors import ConfigError

from gateway_rig import Rig, example_dict


def with_inputs(sources: dict[str, str], fmu_path=None):
    d = example_dict(fmu_path)
    ins = [i for i in d["inputs"] if i["fmu"] not in sources]
    ins += [{"fmu": k, "source": v, "timeout": 0.2} for k, v in sources.items()]
    d["inputs"] = ins
    return parse_config(d, "odo.toml")


# --------------------------------------------------------------------------- configuration
def test_config_accepts_odometry_fields():
    c = with_inputs({"nu[1]": "ODOMETRY.vx", "nu[2]": "ODOMETRY.vy", "nu[3]": "ODOMETRY.vz",
                     "eta[4]": "ODOMETRY.roll", "eta[6]": "ODOMETRY.q[3]"})
    by = {i.fmu: i for i in c.inputs}
    assert (by["nu[1]"].message, by["nu[1]"].field, by["nu[1]"].index) == ("ODOMETRY", "vx", None)
    assert (by["eta[6]"].field, by["eta[6]"].index, by["eta[6]"].source) == ("q", 3, "ODOMETRY.q[3]")
    assert by["eta[4]"].source == "ODOMETRY.roll"


@pytest.mark.parametrize("src", ["ODOMETRY.q", "ODOMETRY.q[4]", "ODOMETRY.vx[0]", "ODOMETRY.speed",
                                 "ODOMETRY.frame_id", "ATTITUDE.q[0]"])
def test_config_rejects_bad_odometry_sources(src):
    with pytest.raises(ConfigError) as ei:
        with_inputs({"nu[1]": src})
    assert ei.value.field.endswith(".source") and src in str(ei.value)
    assert "ODOMETRY.q[i] (i = 0..3)" in str(ei.value) and "ODOMETRY.vx" in str(ei.value)


# --------------------------------------------------------------------------- conversions
def rot_zyx(phi, theta, psi):
    """Fossen eq. 2.18, written out independently: R = Rz(psi) Ry(theta) Rx(phi)."""
    cx, sx, cy, sy, cz, sz = (math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta),
                              math.cos(psi), math.sin(psi))
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def test_known_rotations():
    h = math.sqrt(0.5)
    assert att.euler_from_quaternion([h, 0, 0, h]) == pytest.approx((0, 0, math.pi / 2), abs=1e-12)
    assert att.euler_from_quaternion([h, h, 0, 0]) == pytest.approx((math.pi / 2, 0, 0), abs=1e-12)
    assert att.euler_from_quaternion([h, 0, h, 0])[1] == pytest.approx(math.pi / 2, abs=1e-7)
    assert att.euler_from_quaternion([0, 0, 0, 1])[2] == pytest.approx(math.pi, abs=1e-12)
    # not normalised: same angles
    assert att.euler_from_quaternion([2 * h, 0, 0, 2 * h]) == pytest.approx((0, 0, math.pi / 2), abs=1e-12)
    for bad in ([0, 0, 0, 0], [math.nan, 0, 0, 0], [1, math.inf, 0, 0]):
        with pytest.raises(ValueError):
            att.euler_from_quaternion(bad)


def test_against_pymavlink_and_the_rotation_matrix():
    rng = random.Random(4)
    for _ in range(200):
        phi, psi = rng.uniform(-3.1, 3.1), rng.uniform(-3.1, 3.1)
        theta = rng.uniform(-1.5, 1.5)
        q = att.quaternion_from_euler(phi, theta, psi)
        assert np.allclose(q, Quaternion([phi, theta, psi]).q, atol=1e-12)
        assert att.euler_from_quaternion(q) == pytest.approx((phi, theta, psi), abs=1e-9)
        assert np.allclose(att.euler_from_quaternion(q), Quaternion(list(q)).euler, atol=1e-9)
        # q rotates body vectors into NED as Fossen's R(Theta) does
        assert np.allclose(Quaternion(list(q)).dcm, rot_zyx(phi, theta, psi), atol=1e-12)


def test_body_rates_invert_fossen_T():
    rng = random.Random(5)
    for _ in range(50):
        phi, theta = rng.uniform(-3, 3), rng.uniform(-1.4, 1.4)
        pqr = np.array([rng.uniform(-1, 1) for _ in range(3)])
        T = np.array([[1, math.sin(phi) * math.tan(theta), math.cos(phi) * math.tan(theta)],
                      [0, math.cos(phi), -math.sin(phi)],
                      [0, math.sin(phi) / math.cos(theta), math.cos(phi) / math.cos(theta)]])
        rates = T @ pqr  # Fossen eq. 2.29: Euler-angle rates of body rates
        assert np.allclose(att.body_rates_from_euler_rates(phi, theta, *rates), pqr, atol=1e-12)


def test_odometry_values_frames(dialect):
    d = dialect
    q = att.quaternion_from_euler(0.1, -0.2, 0.3)

    def odo(frame, child, qq=q):
        return d.MAVLink_odometry_message(0, frame, child, 1.0, 2.0, 3.0, list(qq), 0.4, 0.5, 0.6,
                                          0.01, 0.02, 0.03, [math.nan] * 21, [math.nan] * 21)

    v = gm.odometry_values(odo(gm.MAV_FRAME_LOCAL_NED, gm.MAV_FRAME_BODY_FRD))
    assert v[("vx", None)] == 0.4 and v[("x", None)] == 1.0 and v[("q", 3)] == q[3]
    assert (v[("roll", None)], v[("pitch", None)], v[("yaw", None)]) == pytest.approx((0.1, -0.2, 0.3))
    v = gm.odometry_values(odo(gm.MAV_FRAME_LOCAL_NED, gm.MAV_FRAME_LOCAL_NED))  # NED velocity: not nu
    assert ("vx", None) not in v and ("x", None) in v and ("rollspeed", None) in v
    v = gm.odometry_values(odo(8, gm.MAV_FRAME_BODY_FRD))  # MAV_FRAME_BODY_NED pose: not used
    assert ("x", None) not in v and ("roll", None) not in v and ("vx", None) in v
    v = gm.odometry_values(odo(gm.MAV_FRAME_LOCAL_NED, gm.MAV_FRAME_BODY_FRD, [math.nan, 0, 0, 0]))
    assert ("roll", None) not in v and math.isnan(v[("q", 0)])


# --------------------------------------------------------------------------- the loop
class OdoRig(Rig):
    child_frame = gm.MAV_FRAME_BODY_FRD
    vel = (0.3, -0.1, 0.05)
    euler = (0.02, -0.03, 0.4)

    def sensors(self):
        d, ms = self.dialect, int(self.now * 1000)
        self.gcs.mav.send(d.MAVLink_attitude_message(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        self.gcs.mav.send(d.MAVLink_local_position_ned_message(ms, 0.0, 0.0, 0.0, 9.0, 9.0, 9.0))
        self.gcs.mav.send(gm.joint_state_message(d, ms, [0.0, 0.5, 0.5, 0.0], [0.0] * 4))
        q = att.quaternion_from_euler(*self.euler)
        self.gcs.mav.send(d.MAVLink_odometry_message(
            int(self.now * 1e6), gm.MAV_FRAME_LOCAL_NED, self.child_frame, 0.0, 0.0, 0.0, list(q),
            *self.vel, 0.0, 0.0, 0.0, [math.nan] * 21, [math.nan] * 21))


def test_odometry_feeds_body_velocity_and_attitude(fmu, dialect):
    cfg = with_inputs({"nu[1]": "ODOMETRY.vx", "nu[2]": "ODOMETRY.vy", "nu[3]": "ODOMETRY.vz",
                       "eta[4]": "ODOMETRY.roll", "eta[5]": "ODOMETRY.pitch", "eta[6]": "ODOMETRY.yaw"},
                      fmu)
    r = OdoRig(cfg, dialect)
    try:
        r.gw.configure()
        r.arm()
        r.cycle()
        gw = r.gw
        f32 = lambda x: float(np.float32(x))  # noqa: E731  (MAVLink floats)
        assert [gw.values[f"nu[{k}]"] for k in (1, 2, 3)] == [f32(v) for v in OdoRig.vel]
        assert [gw.values[f"eta[{k}]"] for k in (4, 5, 6)] == pytest.approx(OdoRig.euler, abs=1e-6)
        # what the FMU got in its last step
        assert gw.fmu.get(["nu[1]", "nu[2]", "nu[3]"]) == [f32(v) for v in OdoRig.vel]
        assert gw.fmu.get(["eta[6]"])[0] == pytest.approx(0.4, abs=1e-6)
        assert gw.stats["sensor_rejected"] == 0 and gw.state is State.ARMED
        # an ODOMETRY whose velocity is not body-frame: rejected, nu[1..3] go stale -> failsafe
        r.child_frame = gm.MAV_FRAME_LOCAL_NED
        for _ in range(25):
            r.cycle()
        assert gw.stats["sensor_rejected"] >= 3 * 20
        assert gw.state is State.FAILSAFE and any(x.startswith("stale input nu[1]") for x in gw.reasons)
    finally:
        r.close()
