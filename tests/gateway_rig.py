"""A gateway on real buses for the recording / replay / status tests: python-can's virtual bus for
the ESCs, pymavlink over loopback UDP for the sensors and the ground station, the real controller
FMU, simulated loop time (cycle(now) with now = k * period)."""

from __future__ import annotations

import math
import socket
import time
import uuid
from pathlib import Path

import can
from dronecan.transport import Frame as DcFrame
from dronecan.transport import Transfer as DcTransfer

from gateway import dronecan as dc
from gateway import mavlink as gm
from gateway.config import load_config
from gateway.loop import FINALIZED, Gateway
from gateway.safety import MAV_CMD_COMPONENT_ARM_DISARM

EXAMPLE = Path(__file__).resolve().parents[1] / "gateway" / "example.toml"
GCS = 255
ESC_NODE = 20


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_config(tmp_path: Path, fmu: Path, *, channel: str = "vcan_test", port: int | None = None,
                 interface: str = "virtual", extra: str = "", loop_hz: float | None = None,
                 status_hz: float = 10) -> Path:
    """example.toml on a virtual bus and loopback UDP, with the given FMU."""
    text = EXAMPLE.read_text()
    port = port or free_port()
    for old, new in (('interface = "socketcan"', f'interface = "{interface}"'),
                     ('channel = "can0"', f'channel = "{channel}"'),
                     ('["udpin:0.0.0.0:14550"]', f'["udpin:127.0.0.1:{port}"]'),
                     ('path = "../build/fmus/fmi2/UVMSController.fmu"', f'path = "{fmu}"'),
                     ("status_hz = 1 ", f"status_hz = {status_hz:g} "),
                     ("esc_timeout = 0.5", "esc_timeout = 0.3")):
        assert old in text, old
        text = text.replace(old, new)
    if loop_hz is not None:
        assert "loop_hz = 100 " in text
        text = text.replace("loop_hz = 100 ", f"loop_hz = {loop_hz:g} ")
    p = tmp_path / f"gw_{uuid.uuid4().hex[:8]}.toml"
    p.write_text(text + "\n" + extra)
    return p


def sensor_messages(dialect, t: float):
    """ATTITUDE, LOCAL_POSITION_NED, ODOMETRY and JOINT_STATE of a slowly moving vehicle at time t."""
    ms = int(t * 1000)
    yaw = 0.1 + 0.05 * math.sin(3.0 * t)
    q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    return [dialect.MAVLink_attitude_message(ms, 0.01, -0.02, yaw, 0.0, 0.0, 0.15 * math.cos(3.0 * t)),
            dialect.MAVLink_local_position_ned_message(ms, 0.02 * t, 0.0, 0.3, 0.02, 0.0, 0.0),
            dialect.MAVLink_odometry_message(ms * 1000, 1, 12, 0.02 * t, 0.0, 0.3, q, 0.02, 0.0, 0.0,
                                             0.0, 0.0, 0.15 * math.cos(3.0 * t), [math.nan] * 21,
                                             [math.nan] * 21, 0, 0, 100),
            gm.joint_state_message(dialect, ms, [0.0, 0.5 + 0.1 * t, 0.5, 0.0], [0.0, 0.1, 0.0, 0.0])]


class Rig:
    def __init__(self, config_path: Path, dialect, gw_bus=None):
        self.dialect = dialect
        self.config_path = config_path
        self.config = load_config(config_path)
        channel = f"uvms_rig_{uuid.uuid4().hex}"
        self.gw_bus = gw_bus or can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.esc_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.port = int(self.config.mavlink.connections[0].rsplit(":", 1)[1])
        self.gw_mav = gm.connect(f"udpin:127.0.0.1:{self.port}", dialect, source_system=1, source_component=1)
        self.gcs = gm.connect(f"udpout:127.0.0.1:{self.port}", dialect, source_system=GCS, source_component=190)
        self.gw = Gateway(self.config, bus=self.gw_bus, mavlinks=[self.gw_mav], dialect=dialect)
        self.dt = self.config.rates.period
        self.now = 0.0
        self.k = 0
        self.esc_tid = 0
        self.pending: dict[int, list] = {}
        self.bus_raw_commands: list[tuple[int, ...]] = []  # decoded by the dronecan package

    def close(self):
        if self.gw.lifecycle != FINALIZED:
            self.gw.shutdown()
        self.collect()
        for c in (self.gw_mav, self.gcs):
            c.close()
        self.gw_bus.shutdown()
        self.esc_bus.shutdown()

    def sensors(self):
        for m in sensor_messages(self.dialect, self.now):
            self.gcs.mav.send(m)

    def esc_status(self):
        for i in range(8):
            s = dc.EscStatus(0, 16.0, 1.0, 300.0, 1000 + 10 * i, 10, i)
            for can_id, data in dc.encode_esc_status(s, source_node_id=ESC_NODE, transfer_id=self.esc_tid):
                self.esc_bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=True))
            self.esc_tid = dc.next_transfer_id(self.esc_tid)

    def configure_and_arm(self, cycles_after: int = 1) -> None:
        """configure(), three cycles of sensors, the ground station's arm command, then
        ``cycles_after`` cycles (the first of which handles the command)."""
        self.gw.configure()
        for _ in range(3):
            self.cycle()
        self.command(True)
        for _ in range(cycles_after):
            self.cycle()

    def command(self, arm: bool):
        self.gcs.mav.send(self.dialect.MAVLink_command_long_message(
            1, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0 if arm else 0.0, 0, 0, 0, 0, 0, 0))

    def cycle(self, sensors: bool = True):
        if sensors:
            self.sensors()
        if self.k % 5 == 0:
            self.esc_status()
        time.sleep(0.0005)  # loopback UDP: let the datagrams land
        out = self.gw.cycle(self.now)
        self.collect()
        self.k += 1
        self.now = round(self.k * self.dt, 9)
        return out

    def collect(self):
        while (msg := self.esc_bus.recv(timeout=0.0)) is not None:
            f = dc.parse_can_id(msg.arbitration_id)
            if f.data_type_id != dc.RAW_COMMAND_ID:
                continue
            start, end, _, tid = dc.parse_tail(msg.data[-1])
            if start:
                self.pending[tid] = []
            self.pending.setdefault(tid, []).append(DcFrame(msg.arbitration_id, bytes(msg.data)))
            if end:
                t = DcTransfer()
                t.from_frames(self.pending.pop(tid))
                self.bus_raw_commands.append(tuple(t.payload.cmd))

    def scripted_run(self, armed_cycles: int = 60):
        """Sensors, arm from the ground station, fly, disarm, a few more cycles."""
        for _ in range(3):
            self.cycle()
        self.command(True)
        self.cycle()
        for _ in range(armed_cycles):
            self.cycle()
        self.command(False)
        for _ in range(3):
            self.cycle()
