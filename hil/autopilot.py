"""The emulated autopilot, arm controller and ground station on MAVLink (the uvms dialect).

Pure message logic; the bench (hil/bench.py) owns the link and the clock.

* :class:`Autopilot` (system / component of ``[autopilot]``): HEARTBEAT (MAV_TYPE_SUBMARINE),
  ATTITUDE, LOCAL_POSITION_NED and ODOMETRY at their rates, from the plant's measured outputs plus
  seeded white noise, each message held for ``latency + U(0, jitter)`` before it leaves (in order).
  Fields: ATTITUDE roll / pitch / yaw = eta[4..6], rollspeed / pitchspeed / yawspeed = nu[4..6]
  (body rates p, q, r); LOCAL_POSITION_NED x / y / z = eta[1..3], vx / vy / vz = R(eta) nu[1..3]
  (NED velocity); ODOMETRY frame_id MAV_FRAME_LOCAL_NED, child_frame_id MAV_FRAME_BODY_FRD, x / y /
  z = eta[1..3], q = quaternion of (phi, theta, psi), vx / vy / vz = nu[1..3] (body), rates =
  nu[4..6], covariances NaN (unknown), estimator_type MAV_ESTIMATOR_TYPE_VIO.
* :class:`ArmController`: JOINT_STATE (position = q, velocity = qdot, effort = the applied torque)
  at its rate; JOINT_COMMAND with mode TORQUE addressed to it -> the plant's tau_q; other modes are
  counted in ``rejected`` and ignored; no command for ``command_timeout`` -> zero torque (limp).
* :class:`GroundStation`: HEARTBEAT (MAV_TYPE_GCS) at 1 Hz, COMMAND_LONG
  MAV_CMD_COMPONENT_ARM_DISARM to the gateway until its HEARTBEAT says armed (and again after a
  failsafe or a restart when ``rearm``), and the scenario's end-effector goal as
  SET_POSITION_TARGET_LOCAL_NED (position only, MAV_FRAME_LOCAL_NED) at the goal's t0.

Sensor faults (hil/faults.py): ``sensor_drop`` stops a stream, ``sensor_freeze`` repeats the
values of the fault's start (time stamps keep counting).
"""

from __future__ import annotations

import math
import random
from collections import deque

import numpy as np

from gateway import mavlink as gm
from gateway.attitude import quaternion_from_euler
from uvms_fmu.kinematics import rot_rpy

MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_MODE_FLAG_SAFETY_ARMED = 128
#: SET_POSITION_TARGET_LOCAL_NED type_mask: ignore velocity, acceleration, yaw, yaw rate.
POSITION_ONLY_MASK = 0b0000_1101_1111_1000


def attitude_fields(eta, nu) -> dict:
    return {"roll": float(eta[3]), "pitch": float(eta[4]), "yaw": float(eta[5]),
            "rollspeed": float(nu[3]), "pitchspeed": float(nu[4]), "yawspeed": float(nu[5])}


def local_position_fields(eta, nu) -> dict:
    v = rot_rpy(np.asarray(eta[3:6], float)) @ np.asarray(nu[0:3], float)
    return {"x": float(eta[0]), "y": float(eta[1]), "z": float(eta[2]),
            "vx": float(v[0]), "vy": float(v[1]), "vz": float(v[2])}


def odometry_fields(eta, nu) -> dict:
    return {"x": float(eta[0]), "y": float(eta[1]), "z": float(eta[2]),
            "q": list(quaternion_from_euler(float(eta[3]), float(eta[4]), float(eta[5]))),
            "vx": float(nu[0]), "vy": float(nu[1]), "vz": float(nu[2]),
            "rollspeed": float(nu[3]), "pitchspeed": float(nu[4]), "yawspeed": float(nu[5])}


class _Stream:
    def __init__(self, name: str, hz: float):
        self.name, self.hz = name, hz
        self.next = 0.0
        self.frozen: dict | None = None
        self.sent = 0

    def due(self, t: float) -> bool:
        if self.hz <= 0 or t < self.next:
            return False
        nxt = self.next + 1.0 / self.hz
        self.next = nxt if nxt > t else t + 1.0 / self.hz
        return True


class Autopilot:
    """ATTITUDE / LOCAL_POSITION_NED / ODOMETRY / HEARTBEAT from the plant, with noise and latency."""

    def __init__(self, dialect, cfg, schedule):
        self.d = dialect
        self.cfg = cfg
        self.schedule = schedule
        self.mav = gm.new_mavlink(dialect, cfg.system_id, cfg.component_id)
        self.rng = random.Random(cfg.seed)
        self.streams = {s.name: s for s in (_Stream("HEARTBEAT", cfg.heartbeat_hz),
                                            _Stream("ATTITUDE", cfg.attitude_hz),
                                            _Stream("LOCAL_POSITION_NED", cfg.local_position_hz),
                                            _Stream("ODOMETRY", cfg.odometry_hz))}
        self.queue: deque = deque()  # (release time, message)

    def _noisy(self, eta, nu):
        c, g = self.cfg, self.rng.gauss
        eta = np.array(eta, float)
        nu = np.array(nu, float)
        if c.noise_position:
            eta[0:3] += [g(0, c.noise_position) for _ in range(3)]
        if c.noise_attitude:
            eta[3:6] += [g(0, c.noise_attitude) for _ in range(3)]
        if c.noise_velocity:
            nu[0:3] += [g(0, c.noise_velocity) for _ in range(3)]
        if c.noise_rate:
            nu[3:6] += [g(0, c.noise_rate) for _ in range(3)]
        return eta, nu

    def _fields(self, name: str, eta, nu) -> dict:
        return {"ATTITUDE": attitude_fields, "LOCAL_POSITION_NED": local_position_fields,
                "ODOMETRY": odometry_fields}[name](eta, nu)

    def _message(self, name: str, f: dict, t_boot: float):
        d = self.d
        ms = int(t_boot * 1000) & 0xFFFFFFFF
        if name == "ATTITUDE":
            return d.MAVLink_attitude_message(ms, f["roll"], f["pitch"], f["yaw"], f["rollspeed"],
                                              f["pitchspeed"], f["yawspeed"])
        if name == "LOCAL_POSITION_NED":
            return d.MAVLink_local_position_ned_message(ms, f["x"], f["y"], f["z"], f["vx"], f["vy"], f["vz"])
        nan21 = [math.nan] * 21
        return d.MAVLink_odometry_message(int(t_boot * 1e6), d.MAV_FRAME_LOCAL_NED, d.MAV_FRAME_BODY_FRD,
                                          f["x"], f["y"], f["z"], f["q"], f["vx"], f["vy"], f["vz"],
                                          f["rollspeed"], f["pitchspeed"], f["yawspeed"], nan21, nan21,
                                          0, d.MAV_ESTIMATOR_TYPE_VIO, 100)

    def tick(self, t: float, now: float, t_boot: float, eta, nu) -> None:
        """Queue the messages due at bench time t (now: the release clock; t_boot: time stamps)."""
        noisy = None
        for name, s in self.streams.items():
            fault = self.schedule.stream_state(t, name)
            due = s.due(t_boot)
            if not due:
                continue
            if fault is not None and fault.kind == "sensor_drop":
                continue
            if name == "HEARTBEAT":
                d = self.d
                msg = d.MAVLink_heartbeat_message(d.MAV_TYPE_SUBMARINE, d.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                  0, 19, d.MAV_STATE_ACTIVE, 3)
            else:
                if fault is not None and fault.kind == "sensor_freeze" and s.frozen is not None:
                    f = s.frozen
                else:
                    if noisy is None:
                        noisy = self._noisy(eta, nu)
                    f = self._fields(name, *noisy)
                    s.frozen = f  # the last values: repeated if a freeze starts
                msg = self._message(name, f, t_boot)
            s.sent += 1
            release = now + self.cfg.latency + (self.rng.uniform(0, self.cfg.jitter) if self.cfg.jitter else 0.0)
            if self.queue and release < self.queue[-1][0]:
                release = self.queue[-1][0]
            self.queue.append((release, msg))

    def due(self, now: float) -> list:
        out = []
        while self.queue and self.queue[0][0] <= now:
            out.append(self.queue.popleft()[1])
        return out


class ArmController:
    """JOINT_COMMAND (torque) in -> plant tau_q; JOINT_STATE out."""

    def __init__(self, dialect, cfg, schedule, n_joints: int, seed: int = 0):
        self.d = dialect
        self.cfg = cfg
        self.schedule = schedule
        self.n = n_joints
        self.mav = gm.new_mavlink(dialect, cfg.system_id, cfg.component_id)
        self.stream = _Stream("JOINT_STATE", cfg.joint_state_hz)
        self.tau = np.zeros(n_joints)
        self.last_command_t: float | None = None
        self.commands = 0
        self.rejected = 0
        self.rng = random.Random(seed + 7919)

    def on_message(self, msg, now: float) -> None:
        if msg.get_type() != "JOINT_COMMAND":
            return
        if msg.target_system != self.cfg.system_id or msg.target_component not in (0, self.cfg.component_id):
            return
        try:
            jc = gm.read_joint_command(msg)
        except gm.MessageError:
            self.rejected += 1
            return
        if jc.mode != gm.MODE_TORQUE or len(jc.value) != self.n or not all(math.isfinite(v) for v in jc.value):
            self.rejected += 1
            return
        self.tau = np.array(jc.value, float)
        self.last_command_t = now
        self.commands += 1

    def torque(self, now: float) -> np.ndarray:
        if self.last_command_t is None or now - self.last_command_t > self.cfg.command_timeout:
            return np.zeros(self.n)
        return self.tau.copy()

    def tick(self, t: float, t_boot: float, q, qdot, tau_applied):
        """The JOINT_STATE message due now, or None."""
        fault = self.schedule.stream_state(t, "JOINT_STATE")
        if not self.stream.due(t_boot):
            return None
        if fault is not None and fault.kind == "sensor_drop":
            return None
        if fault is not None and fault.kind == "sensor_freeze" and self.stream.frozen is not None:
            pos, vel = self.stream.frozen["q"], self.stream.frozen["qdot"]
        else:
            g = self.rng.gauss
            pos = [float(x) + (g(0, self.cfg.noise_q) if self.cfg.noise_q else 0.0) for x in q]
            vel = [float(x) + (g(0, self.cfg.noise_qdot) if self.cfg.noise_qdot else 0.0) for x in qdot]
            self.stream.frozen = {"q": pos, "qdot": vel}
        self.stream.sent += 1
        return gm.joint_state_message(self.d, int(t_boot * 1000) & 0xFFFFFFFF, pos, vel,
                                      [float(x) for x in tau_applied])


class GroundStation:
    """Arms the gateway (and re-arms it after a failsafe or a restart) and sends the goal."""

    def __init__(self, dialect, cfg):
        self.d = dialect
        self.cfg = cfg
        self.mav = gm.new_mavlink(dialect, cfg.system_id, cfg.component_id)
        self.next_heartbeat = 0.0
        self.next_arm = 0.0
        self.gateway_armed = False
        self.gateway_seen: float | None = None
        self.gateway_state: int | None = None  # HEARTBEAT.system_status
        self.ever_armed = False
        self.arm_requests = 0
        self.acks: list[tuple[float, int]] = []
        self.goal_sent = False

    def on_message(self, msg, now: float) -> str | None:
        """Returns 'armed' / 'disarmed' on a change of the gateway's armed flag."""
        if msg.get_srcSystem() != self.cfg.gateway_system_id or msg.get_srcComponent() != self.cfg.gateway_component_id:
            return None
        kind = msg.get_type()
        if kind == "COMMAND_ACK" and msg.command == MAV_CMD_COMPONENT_ARM_DISARM:
            self.acks.append((now, msg.result))
            return None
        if kind != "HEARTBEAT":
            return None
        self.gateway_seen = now
        self.gateway_state = msg.system_status
        armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
        change = None
        if armed != self.gateway_armed:
            change = "armed" if armed else "disarmed"
        self.gateway_armed = armed
        self.ever_armed |= armed
        return change

    def tick(self, now: float) -> list:
        d, out = self.d, []
        if now >= self.next_heartbeat:
            self.next_heartbeat = now + 1.0
            out.append(d.MAVLink_heartbeat_message(d.MAV_TYPE_GCS, d.MAV_AUTOPILOT_INVALID, 0, 0,
                                                   d.MAV_STATE_ACTIVE, 3))
        want = self.cfg.arm and (not self.ever_armed or self.cfg.rearm)
        if want and not self.gateway_armed and self.gateway_seen is not None and now >= self.next_arm:
            self.next_arm = now + self.cfg.arm_retry
            self.arm_requests += 1
            out.append(d.MAVLink_command_long_message(self.cfg.gateway_system_id, self.cfg.gateway_component_id,
                                                      MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        return out

    def goal_message(self, t_boot: float, ee_goal):
        d = self.d
        self.goal_sent = True
        return d.MAVLink_set_position_target_local_ned_message(
            int(t_boot * 1000) & 0xFFFFFFFF, self.cfg.gateway_system_id, self.cfg.gateway_component_id,
            d.MAV_FRAME_LOCAL_NED, POSITION_ONLY_MASK, float(ee_goal[0]), float(ee_goal[1]), float(ee_goal[2]),
            0, 0, 0, 0, 0, 0, 0, 0)
