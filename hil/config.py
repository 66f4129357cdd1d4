"""The bench configuration: a TOML file -> frozen dataclasses; every error a ConfigError naming the
file, the field, what was expected and what was found. Reference: docs/hil.md; examples hil/*.toml.

    [bench]      scenario (name or file: the plant's presets, initial state, current, duration),
                 plant_fmu (default build/fmus/fmi2/UVMSPlant.fmu), duration (s, default the
                 scenario's), io_hz (bus poll rate), hold_until_armed, record_dir
    [can]        python-can bus: interface, channel (+ bitrate)
    [esc]        node_ids (one per ESC index = plant thruster), reverse (wiring, per ESC),
                 status_hz, node_status_hz, command_timeout (s), voltage (V)
    [autopilot]  system_id, component_id, connection, heartbeat_hz, attitude_hz,
                 local_position_hz, odometry_hz, latency, jitter (s), seed,
                 noise_position (m), noise_attitude (rad), noise_velocity (m/s), noise_rate (rad/s)
    [arm]        system_id, component_id, joint_state_hz, command_timeout (s), noise_q, noise_qdot
    [gcs]        system_id, component_id, arm (bool: arm the gateway when it reports disarmed),
                 gateway_system_id, gateway_component_id, rearm (re-arm after a failsafe / restart)
    [[fault]]    kind, t (start, s of bench time), duration (s; absent: to the end), and the
                 kind's own keys (hil/faults.py FAULT_KINDS)

Times of faults are bench time: 0 when the plant starts (when the gateway is first armed, with
hold_until_armed).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from uvms_fmu.errors import ConfigError
from uvms_fmu.preset import _Table

from .faults import Fault, parse_fault

REPO = Path(__file__).resolve().parent.parent
DEFAULT_PLANT_FMU = REPO / "build" / "fmus" / "fmi2" / "UVMSPlant.fmu"


@dataclass(frozen=True)
class CanBusConfig:
    interface: str
    channel: str
    bitrate: int = 1_000_000

    def bus_kwargs(self) -> dict:
        kw = {"interface": self.interface, "channel": self.channel}
        if self.interface not in ("udp_multicast",):
            kw["bitrate"] = self.bitrate
        return kw


@dataclass(frozen=True)
class EscConfig:
    node_ids: tuple[int, ...]  # ESC index i -> its DroneCAN node id; drives plant thruster i + 1
    reverse: tuple[bool, ...]  # motor wiring: command sign flipped before the plant
    status_hz: float = 20.0
    node_status_hz: float = 1.0
    command_timeout: float = 0.25  # s without RawCommand -> the ESC stops its motor
    voltage: float = 16.0  # V, reported in esc.Status


@dataclass(frozen=True)
class AutopilotConfig:
    connection: str = "udpout:127.0.0.1:14550"
    system_id: int = 1
    component_id: int = 1
    heartbeat_hz: float = 1.0
    attitude_hz: float = 50.0
    local_position_hz: float = 50.0
    odometry_hz: float = 50.0
    latency: float = 0.0  # s, added to every sensor message
    jitter: float = 0.0  # s, uniform extra latency in [0, jitter]
    seed: int = 0
    noise_position: float = 0.0  # m (std, white)
    noise_attitude: float = 0.0  # rad
    noise_velocity: float = 0.0  # m/s
    noise_rate: float = 0.0  # rad/s


@dataclass(frozen=True)
class ArmConfig:
    system_id: int = 1
    component_id: int = 154
    joint_state_hz: float = 50.0
    command_timeout: float = 0.25  # s without JOINT_COMMAND -> zero torque (limp)
    noise_q: float = 0.0
    noise_qdot: float = 0.0


@dataclass(frozen=True)
class GcsConfig:
    system_id: int = 255
    component_id: int = 190
    arm: bool = True
    rearm: bool = True  # arm again when the gateway reports disarmed / failsafe (after a restart)
    gateway_system_id: int = 1
    gateway_component_id: int = 191
    arm_retry: float = 0.5  # s between arm attempts


@dataclass(frozen=True)
class BenchConfig:
    source: str
    scenario: str
    plant_fmu: Path
    duration: float | None
    io_hz: float
    hold_until_armed: bool
    record_dir: Path | None
    can: CanBusConfig
    esc: EscConfig
    autopilot: AutopilotConfig
    arm: ArmConfig
    gcs: GcsConfig
    faults: tuple[Fault, ...] = field(default_factory=tuple)
    realtime: bool = True  # SCHED_RR (or nice -10) for the bench process when permitted
    plant_dt: float | None = None  # s, the plant's step on the bench (None: the scenario's dt)


def _int(t: _Table, key: str, default, lo: int, hi: int) -> int:
    v = t.number(key, default=default)
    if v != int(v) or not lo <= v <= hi:
        raise ConfigError(t.source, t._name(key), f"an integer in [{lo}, {hi}]", t.data.get(key, default))
    return int(v)


def _rate(t: _Table, key: str, default: float, lo: float = 0.0) -> float:
    v = t.number(key, default=default)
    if not v >= lo:
        raise ConfigError(t.source, t._name(key), f"a rate >= {lo:g} Hz", v)
    return v


def load_bench_config(path: str | Path, overrides: dict | None = None) -> BenchConfig:
    path = Path(path)
    src = str(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(src, "(file)", "a readable file", exc.strerror) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(src, "(file)", "valid TOML", str(exc)) from None
    for k, v in (overrides or {}).items():  # dotted keys: "bench.duration" = 10
        sec, key = k.split(".", 1)
        data.setdefault(sec, {})[key] = v
    return parse_bench_config(data, src, path.parent)


def parse_bench_config(data: dict, source: str = "<bench>", base_dir: Path | None = None) -> BenchConfig:
    root = _Table(source, data, "")
    b = root.table("bench")
    scenario = b.string("scenario")
    p = Path(b.string("plant_fmu", default=str(DEFAULT_PLANT_FMU)))
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    duration = b.number("duration", positive=True, default=-1.0) if "duration" in b.data else None
    io_hz = b.number("io_hz", positive=True, default=200.0)
    hold = b.boolean("hold_until_armed", default=True)
    realtime = b.boolean("realtime", default=True)
    plant_dt = b.number("plant_dt", positive=True) if "plant_dt" in b.data else None
    rec = b.data.get("record_dir")
    rec_dir = None
    if rec is not None:
        rec_dir = Path(b.string("record_dir"))
        if not rec_dir.is_absolute() and base_dir is not None:
            rec_dir = base_dir / rec_dir
    b.close()

    c = root.table("can")
    can_cfg = CanBusConfig(c.string("interface"), c.string("channel"),
                           _int(c, "bitrate", 1_000_000, 10_000, 1_000_000))
    c.close()

    e = root.table("esc")
    ids = e.data.get("node_ids")
    e.used.add("node_ids")
    if not (isinstance(ids, list) and ids and all(isinstance(x, int) and not isinstance(x, bool)
                                                  and 1 <= x <= 127 for x in ids)) or len(set(ids)) != len(ids):
        raise ConfigError(source, "esc.node_ids", "a non-empty list of distinct node ids in [1, 127]", ids)
    rev = e.data.get("reverse", [False] * len(ids))
    e.used.add("reverse")
    if not (isinstance(rev, list) and len(rev) == len(ids) and all(isinstance(x, bool) for x in rev)):
        raise ConfigError(source, "esc.reverse", f"a list of {len(ids)} true/false (one per ESC)", rev)
    esc = EscConfig(tuple(ids), tuple(rev), _rate(e, "status_hz", 20.0, 0.1),
                    _rate(e, "node_status_hz", 1.0, 0.1), e.number("command_timeout", positive=True, default=0.25),
                    e.number("voltage", positive=True, default=16.0))
    e.close()

    def section(key):
        return root.table(key) if key in data else _Table(source, {}, key)

    a = section("autopilot")
    ap = AutopilotConfig(a.string("connection", default=AutopilotConfig.connection),
                         _int(a, "system_id", 1, 1, 255), _int(a, "component_id", 1, 1, 255),
                         _rate(a, "heartbeat_hz", 1.0), _rate(a, "attitude_hz", 50.0),
                         _rate(a, "local_position_hz", 50.0), _rate(a, "odometry_hz", 50.0),
                         a.number("latency", nonneg=True, default=0.0), a.number("jitter", nonneg=True, default=0.0),
                         _int(a, "seed", 0, 0, 2**32 - 1),
                         a.number("noise_position", nonneg=True, default=0.0),
                         a.number("noise_attitude", nonneg=True, default=0.0),
                         a.number("noise_velocity", nonneg=True, default=0.0),
                         a.number("noise_rate", nonneg=True, default=0.0))
    a.close()
    r = section("arm")
    arm = ArmConfig(_int(r, "system_id", 1, 1, 255), _int(r, "component_id", 154, 1, 255),
                    _rate(r, "joint_state_hz", 50.0), r.number("command_timeout", positive=True, default=0.25),
                    r.number("noise_q", nonneg=True, default=0.0), r.number("noise_qdot", nonneg=True, default=0.0))
    r.close()
    g = section("gcs")
    gcs = GcsConfig(_int(g, "system_id", 255, 1, 255), _int(g, "component_id", 190, 1, 255),
                    g.boolean("arm", default=True), g.boolean("rearm", default=True),
                    _int(g, "gateway_system_id", 1, 1, 255), _int(g, "gateway_component_id", 191, 1, 255),
                    g.number("arm_retry", positive=True, default=0.5))
    g.close()
    faults = []
    if "fault" in data:
        for i, ft in enumerate(root.tables("fault")):
            faults.append(parse_fault(ft, len(ids)))
    root.close()
    return BenchConfig(source, scenario, p, duration, io_hz, hold, rec_dir, can_cfg, esc, ap, arm, gcs,
                       tuple(faults), realtime, plant_dt)
