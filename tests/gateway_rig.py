"""The gateway on real buses, for the gateway tests: python-can's virtual bus for the ESCs, pymavlink
over loopback UDP for the sensors, the ground station and a rogue system, the real controller FMU,
simulated loop time (cycle(now) with now = k * period, so the timeouts are exact and the tests fast).
The RawCommand frames the gateway sends are decoded with the dronecan package.

Rig: a vehicle at rest (static ATTITUDE, LOCAL_POSITION_NED, JOINT_STATE); MovingRig: a slowly
moving one (sensor_messages, with ODOMETRY). Configurations: example_dict (example.toml as a dict)
or write_config (as a file, on a virtual bus and loopback UDP)."""

from __future__ import annotations

import math
import socket
import time
import tomllib
import uuid
from pathlib import Path

import can
from dronecan.transport import Frame as DcFrame
from dronecan.transport import Transfer as DcTransfer

from gateway import dronecan as dc
from gateway import mavlink as gm
from gateway.config import load_config
from gateway.loop import FINALIZED, Gateway
from gateway.safety import MAV_CMD_COMPONENT_ARM_DISARM, State

EXAMPLE = Path(__file__).resolve().parents[1] / "gateway" / "example.toml"
DT = 0.01  # the example's loop period (rates.loop_hz = 100)
ESC_NODE = 20
GCS, ROGUE = 255, 42


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def example_dict(fmu_path=None) -> dict:
    """example.toml as a dict with the given FMU, status at 10 Hz and esc_timeout = 0.3 s."""
    d = tomllib.loads(EXAMPLE.read_text())
    if fmu_path is not None:
        d["fmu"]["path"] = str(fmu_path)
    d["rates"]["status_hz"] = 10
    d["safety"]["esc_timeout"] = 0.3
    return d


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


def drain(conn, kind: str | None = None) -> list:
    """Every message waiting on a connection (of type kind only, if given)."""
    time.sleep(0.002)
    out = []
    while (m := conn.recv_msg()) is not None:
        if kind is None or m.get_type() == kind:
            out.append(m)
    return out


class Rig:
    """The gateway with its two buses, a ground station, a rogue system and simulated ESCs, on a
    vehicle at rest. config: a parsed configuration or the path of a file; gw_bus: the gateway's
    CAN bus (default: a new virtual channel shared with esc_bus)."""

    def __init__(self, config, dialect, gw_bus=None):
        self.config_path = None
        if isinstance(config, (str, Path)):
            self.config_path, config = Path(config), load_config(config)
        self.config = config
        self.dialect = dialect
        channel = f"uvms_rig_{uuid.uuid4().hex}"
        self.gw_bus = gw_bus or can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        self.esc_bus = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
        port = free_port()
        self.gw_mav = gm.connect(f"udpin:127.0.0.1:{port}", dialect, source_system=1, source_component=1)
        self.gcs = gm.connect(f"udpout:127.0.0.1:{port}", dialect, source_system=GCS, source_component=190)
        self.rogue = gm.connect(f"udpout:127.0.0.1:{port}", dialect, source_system=ROGUE, source_component=190)
        self.gw = Gateway(config, bus=self.gw_bus, mavlinks=[self.gw_mav], dialect=dialect)
        self.dt = config.rates.period
        self.now = 0.0
        self.k = 0
        self.esc_tid = 0
        self.send_attitude = True
        self.silent_escs: set[int] = set()
        self.pending: dict[int, list] = {}  # RawCommand frames being collected, by transfer id
        self.raw_commands: list[list[int]] = []  # decoded by the dronecan package
        self.node_status = 0

    def close(self):
        if self.gw.lifecycle != FINALIZED:
            self.gw.shutdown()
        self.collect()
        for c in (self.gw_mav, self.gcs, self.rogue):
            c.close()
        self.gw_bus.shutdown()
        self.esc_bus.shutdown()

    # ------------------------------------------------------------------ what the vehicle sends
    def sensors(self):
        d, ms = self.dialect, int(self.now * 1000)
        if self.send_attitude:
            self.gcs.mav.send(d.MAVLink_attitude_message(ms, 0.01, -0.02, 0.1, 0.0, 0.0, 0.0))
        self.gcs.mav.send(d.MAVLink_local_position_ned_message(ms, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
        self.gcs.mav.send(gm.joint_state_message(d, ms, [0.0, 0.5, 0.5, 0.0], [0.0] * 4))

    def rpm(self, i: int) -> int:
        """What ESC i reports turning at (esc.Status, every 5 cycles)."""
        return 1000

    def esc_status(self):
        for i in range(8):
            if i in self.silent_escs:
                continue
            s = dc.EscStatus(0, 16.0, 1.0, 300.0, self.rpm(i), 10, i)
            for can_id, data in dc.encode_esc_status(s, source_node_id=ESC_NODE, transfer_id=self.esc_tid):
                self.esc_bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=True))
            self.esc_tid = dc.next_transfer_id(self.esc_tid)

    def command(self, arm: bool, conn=None, target=1):
        """An arm / disarm COMMAND_LONG from conn (default: the ground station)."""
        (conn or self.gcs).mav.send(self.dialect.MAVLink_command_long_message(
            target, 1, MAV_CMD_COMPONENT_ARM_DISARM, 0, 1.0 if arm else 0.0, 0, 0, 0, 0, 0, 0))
        time.sleep(0.002)

    # ------------------------------------------------------------------ cycles
    def cycle(self, sensors=True):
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
        """Decode every RawCommand the gateway sent with the dronecan package; count NodeStatus."""
        while (msg := self.esc_bus.recv(timeout=0.0)) is not None:
            f = dc.parse_can_id(msg.arbitration_id)
            if f.data_type_id == dc.NODE_STATUS_ID:
                self.node_status += 1
                continue
            assert f.data_type_id == dc.RAW_COMMAND_ID and f.source_node_id == 10
            start, end, _, tid = dc.parse_tail(msg.data[-1])
            if start:
                self.pending[tid] = []
            self.pending.setdefault(tid, []).append(DcFrame(msg.arbitration_id, bytes(msg.data)))
            if end:
                t = DcTransfer()
                t.from_frames(self.pending.pop(tid))
                self.raw_commands.append(list(t.payload.cmd))

    def acks(self, conn):
        """The results of the COMMAND_ACKs waiting on conn (the other messages are dropped)."""
        return [m.result for m in drain(conn, "COMMAND_ACK")]

    def arm(self, cycles_after: int = 1, check: bool = True):
        """Three cycles of sensors, the ground station's arm command, then cycles_after cycles (the
        first of which handles the command). check: assert that it armed and was accepted."""
        for _ in range(3):
            self.cycle()
        self.command(True)
        for n in range(cycles_after):
            self.cycle()
            if check and n == 0:
                assert self.gw.state is State.ARMED, self.gw.reasons
                assert self.acks(self.gcs)[-1] == 0  # MAV_RESULT_ACCEPTED

    def scripted_run(self, armed_cycles: int = 60):
        """Sensors, arm from the ground station, fly, disarm, a few more cycles."""
        self.arm(armed_cycles + 1, check=False)
        self.command(False)
        for _ in range(3):
            self.cycle()


class MovingRig(Rig):
    """The Rig on a slowly moving vehicle (sensor_messages), whose ESCs report distinct rpm."""

    def sensors(self):
        for m in sensor_messages(self.dialect, self.now):
            self.gcs.mav.send(m)

    def rpm(self, i: int) -> int:
        return 1000 + 10 * i
