"""Gateway configuration: a TOML file -> frozen dataclasses, every error a ConfigError naming the
file, the field (dotted, with list indices: ``outputs[2].esc_index``), what was expected and what
was found. The reference is docs/gateway.md; the complete example is gateway/example.toml.

What is checked here is what can be checked without the FMU. Whether the FMU has the named
parameters, inputs and outputs is checked when the gateway is configured (gateway/fmu_host.py),
with the same kind of error.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uvms_fmu.errors import ConfigError

from .busio import ReopenConfig, parse_reopen  # [can.reopen] (G2)
from .recording import RecordingConfig, parse_recording  # [recording] (G2)

#: Sensor fields that can feed an FMU input: message -> field names. ODOMETRY.roll / pitch / yaw
#: are not MAVLink fields: they are derived from ODOMETRY.q (gateway.attitude.euler_from_quaternion).
SENSOR_FIELDS = {
    "ATTITUDE": ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"),
    "LOCAL_POSITION_NED": ("x", "y", "z", "vx", "vy", "vz"),
    "ODOMETRY": ("x", "y", "z", "vx", "vy", "vz", "rollspeed", "pitchspeed", "yawspeed", "q",
                 "roll", "pitch", "yaw"),
    "JOINT_STATE": ("position", "velocity", "effort"),
}
#: Array fields and their length: the source names an entry, ``JOINT_STATE.position[2]``, ``ODOMETRY.q[0]``.
SENSOR_ARRAYS = {("JOINT_STATE", "position"): 8, ("JOINT_STATE", "velocity"): 8,
                 ("JOINT_STATE", "effort"): 8, ("ODOMETRY", "q"): 4}
MAX_ESC = 20  # RawCommand: int14[<=20]
MAX_VESC_ID = 254  # 255 is the VESC broadcast id
ESC_PROTOCOLS = ("dronecan", "vesc")
VESC_COMMANDS = ("rpm", "current")
FAILSAFE_ACTIONS = ("zero", "hold")
PLANNER_MODES = ("vehicle", "end_effector")
#: Planner FMU parameters the gateway sets itself for each goal (not settable in [planner.parameters]).
PLANNER_OWNED = re.compile(r"^(mode|xi0\[[0-9]+\]|n_segments|segment\[[0-9]+\]\..*|ee\.goal\[[0-9]+\]|"
                           r"ee\.goal_relative|ee\.t0|ee\.T)$")
SETPOINT_VECTORS = ("xi_d", "xidot_d", "xiddot_d")
_SOURCE_RE = re.compile(r"^([A-Z_]+)\.([a-z]+)(?:\[([0-9]+)\])?$")
_FMU_OUT_RE = re.compile(r"^esc\[([1-9][0-9]*)\]$")
_FMU_IN_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\[[1-9][0-9]*\]$")
_SIGNING_KEY_LEN = 32


@dataclass(frozen=True)
class FmuConfig:
    path: Path
    parameters: dict[str, float | int | bool] = field(default_factory=dict)
    inputs: dict[str, float | bool] = field(default_factory=dict)  # constant inputs (e.g. xi_d[3])


@dataclass(frozen=True)
class CanConfig:
    interface: str
    channel: str
    bitrate: int
    node_id: int
    esc_protocol: str = "dronecan"  # "dronecan" | "vesc"
    reopen: ReopenConfig = ReopenConfig()  # [can.reopen]: backoff of a bus that went away (gateway/busio.py)

    def bus_kwargs(self) -> dict:
        """Arguments of ``can.Bus(...)``."""
        return {"interface": self.interface, "channel": self.channel, "bitrate": self.bitrate}


@dataclass(frozen=True)
class VescConfig:
    command: str  # "rpm" (SET_RPM) | "current" (SET_CURRENT)
    max_erpm: float  # ERPM sent for a normalised command of 1 (command = "rpm")
    max_current: float  # A sent for a normalised command of 1 (command = "current")


@dataclass(frozen=True)
class SigningConfig:
    key: bytes = field(repr=False)  # 32 bytes; never printed
    link_id: int = 0
    unsigned_sensors: bool = False  # accept unsigned sensor messages (ATTITUDE, ..., JOINT_STATE)


@dataclass(frozen=True)
class MavlinkConfig:
    connections: tuple[str, ...]
    system_id: int
    component_id: int
    gcs_system_ids: frozenset[int]
    signing: SigningConfig | None = None
    reopen: ReopenConfig = ReopenConfig()  # [mavlink.reopen]: links the gateway opened itself


WAIT_MODES = ("sleep", "spin")


@dataclass(frozen=True)
class RatesConfig:
    loop_hz: float
    node_status_hz: float
    status_hz: float  # UVMS_CONTROLLER_STATUS and HEARTBEAT on MAVLink
    wait: str = "sleep"  # between cycles: "sleep" (the thread blocks) or "spin" (busy-waits)
    # after a late cycle, the most missed ticks run back to back to get back on the schedule;
    # ticks missed beyond that are dropped (stats ticks_dropped)
    max_catch_up: int = 5

    @property
    def period(self) -> float:
        return 1.0 / self.loop_hz


@dataclass(frozen=True)
class SafetyConfig:
    max_command: float  # |normalised ESC command| limit, 0 < x <= 1
    slew_rate: float  # normalised units per second
    esc_timeout: float  # s without esc.Status -> thruster failed
    failsafe_action: str = "zero"  # "zero" | "hold"
    gcs_timeout: float | None = None  # s without a ground-station HEARTBEAT -> failsafe (None: off)
    stall_timeout: float | None = None  # s of rpm 0 at |command| >= stall_command -> thruster failed
    stall_command: float = 0.15  # normalised command above which a motor must turn


@dataclass(frozen=True)
class JointCommandConfig:
    outputs: tuple[str, ...]  # FMU outputs, JOINT_COMMAND.value[0..]
    target_system: int
    target_component: int
    rate_hz: float | None = None  # None: every cycle; else at most this often (zeros sent at once)


@dataclass(frozen=True)
class AttitudeTargetConfig:
    target_system: int
    target_component: int


@dataclass(frozen=True)
class PlannerConfig:
    mode: str  # "vehicle" | "end_effector"
    duration: float  # s, length of each goal's move
    path: Path | None  # planner FMU; None: the built-in minimum-jerk move (vehicle mode only)
    parameters: dict[str, float | int | bool] = field(default_factory=dict)


@dataclass(frozen=True)
class OutputMap:
    fmu: str  # "esc[k]"
    esc_index: int  # 0..19, index into RawCommand.cmd
    reverse: bool
    scale: float

    @property
    def thruster(self) -> int:
        """k of esc[k]: the FMU's thruster number (1-based, as thruster_enabled[k])."""
        return int(_FMU_OUT_RE.match(self.fmu).group(1))


# What the controller FMU refuses outright (its step fails): the pitch must stay below 89 deg
# (the Euler-angle kinematics' singularity at 90 deg, uvms_fmu.kinematics). A sensor value outside is
# rejected like a NaN (the input goes stale), so one absurd frame cannot put the FMU in error.
DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    "eta[5]": (-math.nextafter(math.radians(89.0), 0.0), math.nextafter(math.radians(89.0), 0.0)),
}


@dataclass(frozen=True)
class InputMap:
    fmu: str  # e.g. "eta[4]"
    message: str  # ATTITUDE, LOCAL_POSITION_NED, ODOMETRY, JOINT_STATE
    field: str  # roll, x, position, q, ...
    index: int | None  # array entries (JOINT_STATE.*, ODOMETRY.q; 0-based); None otherwise
    scale: float
    offset: float
    timeout: float
    lo: float = -math.inf  # plausible range of the value (after scale and offset); outside: rejected
    hi: float = math.inf
    freeze_timeout: float | None = None  # s of a bit-identical value -> failsafe (None: not checked)

    @property
    def source(self) -> str:
        return f"{self.message}.{self.field}" + ("" if self.index is None else f"[{self.index}]")


@dataclass(frozen=True)
class GatewayConfig:
    source: str
    fmu: FmuConfig
    can: CanConfig
    mavlink: MavlinkConfig
    rates: RatesConfig
    safety: SafetyConfig
    outputs: tuple[OutputMap, ...]
    inputs: tuple[InputMap, ...]
    vesc: VescConfig | None = None
    joint_command: JointCommandConfig | None = None
    attitude_target: AttitudeTargetConfig | None = None
    planner: PlannerConfig | None = None
    recording: RecordingConfig | None = None  # [recording] (gateway/recording.py)

    @property
    def esc_count(self) -> int:
        """Length of the RawCommand array: every ESC up to the highest mapped index."""
        return max(o.esc_index for o in self.outputs) + 1


# --------------------------------------------------------------------------- helpers
class _Reader:
    def __init__(self, source: str):
        self.source = source

    def err(self, fld: str, expected: str, actual: Any) -> ConfigError:
        return ConfigError(self.source, fld, expected, actual)

    def table(self, d: dict, key: str, prefix: str = "", required: bool = True) -> dict:
        fld = prefix + key
        if key not in d:
            if required:
                raise self.err(fld, "a table", "nothing (missing)")
            return {}
        v = d[key]
        if not isinstance(v, dict):
            raise self.err(fld, "a table", v)
        return v

    def unknown(self, d: dict, known: tuple[str, ...], prefix: str) -> None:
        for k in d:
            if k not in known:
                raise self.err(prefix + k, f"one of {list(known)}", f"unknown key {k!r}")

    def get(self, d: dict, key: str, prefix: str, kind: str, default: Any = ..., lo=None, hi=None,
            lo_open: bool = False):
        fld = prefix + key
        if key not in d:
            if default is ...:
                raise self.err(fld, _describe(kind, lo, hi, lo_open), "nothing (missing)")
            return default
        v = d[key]
        ok = {"str": lambda x: isinstance(x, str) and x != "",
              "int": lambda x: isinstance(x, int) and not isinstance(x, bool),
              "float": lambda x: isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x),
              "bool": lambda x: isinstance(x, bool)}[kind](v)
        if ok and lo is not None and (v <= lo if lo_open else v < lo):
            ok = False
        if ok and hi is not None and v > hi:
            ok = False
        if not ok:
            raise self.err(fld, _describe(kind, lo, hi, lo_open), v)
        return float(v) if kind == "float" else v


def _describe(kind: str, lo, hi, lo_open: bool) -> str:
    name = {"str": "a non-empty string", "int": "an integer", "float": "a finite number",
            "bool": "true or false"}[kind]
    if lo is not None and hi is not None:
        return f"{name} in {'(' if lo_open else '['}{lo:g}, {hi:g}]"
    if lo is not None:
        return f"{name} {'>' if lo_open else '>='} {lo:g}"
    return name


# --------------------------------------------------------------------------- parse
def load_config(path: str | Path) -> GatewayConfig:
    """Read and validate a gateway TOML file (relative FMU paths are relative to the file)."""
    path = Path(path)
    source = str(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(source, "(file)", "a readable file", exc.strerror) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(source, "(file)", "valid TOML", str(exc)) from None
    return parse_config(data, source, base_dir=path.parent)


def parse_config(data: dict, source: str = "<config>", base_dir: Path | None = None) -> GatewayConfig:
    r = _Reader(source)
    r.unknown(data, ("fmu", "can", "vesc", "mavlink", "rates", "safety", "outputs", "inputs",
                     "joint_command", "attitude_target", "planner", "recording"), "")

    def resolve(p: str) -> Path:
        q = Path(p)
        return base_dir / q if not q.is_absolute() and base_dir is not None else q

    # [fmu]
    f = r.table(data, "fmu")
    r.unknown(f, ("path", "parameters", "inputs"), "fmu.")
    p = resolve(r.get(f, "path", "fmu.", "str"))
    params = r.table(f, "parameters", "fmu.", required=False)
    _check_parameters(r, params, "fmu.parameters.")
    consts = r.table(f, "inputs", "fmu.", required=False)
    for k, v in consts.items():
        if not _FMU_IN_RE.match(k):
            raise r.err(f"fmu.inputs.{k}", "an FMU input name such as 'xi_d[3]'", k)
        if not (isinstance(v, bool) or (isinstance(v, (int, float)) and math.isfinite(v))):
            raise r.err(f"fmu.inputs.{k}", "a finite number or true/false", v)
    fmu = FmuConfig(p, dict(params), dict(consts))

    # [can]
    c = r.table(data, "can")
    r.unknown(c, ("interface", "channel", "bitrate", "node_id", "esc_protocol", "reopen"), "can.")
    proto = r.get(c, "esc_protocol", "can.", "str", "dronecan")
    if proto not in ESC_PROTOCOLS:
        raise r.err("can.esc_protocol", f"one of {list(ESC_PROTOCOLS)}", proto)
    can_cfg = CanConfig(r.get(c, "interface", "can.", "str"), str(r.get(c, "channel", "can.", "str")),
                        r.get(c, "bitrate", "can.", "int", 1_000_000, lo=10_000, hi=1_000_000),
                        r.get(c, "node_id", "can.", "int", lo=1, hi=127), proto, parse_reopen(c, source))

    # [vesc]
    vesc = None
    if proto == "vesc":
        v = r.table(data, "vesc")
        r.unknown(v, ("command", "max_erpm", "max_current"), "vesc.")
        cmd = r.get(v, "command", "vesc.", "str")
        if cmd not in VESC_COMMANDS:
            raise r.err("vesc.command", f"one of {list(VESC_COMMANDS)}", cmd)
        # the scale of the command in use is required; the other one may be given (and is checked)
        max_erpm = r.get(v, "max_erpm", "vesc.", "float", ... if cmd == "rpm" else math.nan, lo=0, lo_open=True)
        max_current = r.get(v, "max_current", "vesc.", "float", ... if cmd == "current" else math.nan,
                            lo=0, lo_open=True)
        vesc = VescConfig(cmd, max_erpm, max_current)
    elif "vesc" in data:
        raise r.err("vesc", "no [vesc] table unless can.esc_protocol = 'vesc'", "a [vesc] table")

    # [mavlink]
    m = r.table(data, "mavlink")
    r.unknown(m, ("connections", "system_id", "component_id", "gcs_system_ids", "signing", "reopen"), "mavlink.")
    conns = m.get("connections")
    if not (isinstance(conns, list) and conns and all(isinstance(x, str) and x for x in conns)):
        raise r.err("mavlink.connections", "a non-empty list of connection strings "
                    "(e.g. 'udpin:0.0.0.0:14550')", conns if "connections" in m else "nothing (missing)")
    sysid = r.get(m, "system_id", "mavlink.", "int", lo=1, hi=255)
    compid = r.get(m, "component_id", "mavlink.", "int", lo=1, hi=255)
    gcs = m.get("gcs_system_ids")
    if not (isinstance(gcs, list) and gcs and all(isinstance(x, int) and not isinstance(x, bool)
                                                  and 1 <= x <= 255 for x in gcs)):
        raise r.err("mavlink.gcs_system_ids", "a non-empty list of system ids in [1, 255]",
                    gcs if "gcs_system_ids" in m else "nothing (missing)")
    if sysid in gcs:
        raise r.err("mavlink.gcs_system_ids", f"ids other than our own system_id {sysid}", gcs)
    signing = None
    if "signing" in m:
        sg = r.table(m, "signing", "mavlink.")
        signing = _signing(r, sg, resolve)
    mav = MavlinkConfig(tuple(conns), sysid, compid, frozenset(gcs), signing, parse_reopen(m, source, "mavlink"))

    # [rates]
    rt = r.table(data, "rates")
    r.unknown(rt, ("loop_hz", "node_status_hz", "status_hz", "wait", "max_catch_up"), "rates.")
    loop_hz = r.get(rt, "loop_hz", "rates.", "float", lo=1, hi=1000)
    wait = r.get(rt, "wait", "rates.", "str", "sleep")
    if wait not in WAIT_MODES:
        raise r.err("rates.wait", f"one of {list(WAIT_MODES)}", wait)
    rates = RatesConfig(loop_hz,
                        r.get(rt, "node_status_hz", "rates.", "float", 1.0, lo=1, hi=min(loop_hz, 500)),
                        r.get(rt, "status_hz", "rates.", "float", 1.0, lo=0.1, hi=loop_hz), wait,
                        r.get(rt, "max_catch_up", "rates.", "int", 5, lo=0, hi=1000))
    _check_step(r, params, "fmu.parameters.h", rates)

    # [safety]
    s = r.table(data, "safety")
    r.unknown(s, ("max_command", "slew_rate", "esc_timeout", "failsafe_action", "gcs_timeout",
                  "stall_timeout", "stall_command"), "safety.")
    action = r.get(s, "failsafe_action", "safety.", "str", "zero")
    if action not in FAILSAFE_ACTIONS:
        raise r.err("safety.failsafe_action", f"one of {list(FAILSAFE_ACTIONS)}", action)
    safety = SafetyConfig(r.get(s, "max_command", "safety.", "float", 1.0, lo=0, hi=1, lo_open=True),
                          r.get(s, "slew_rate", "safety.", "float", lo=0, lo_open=True),
                          r.get(s, "esc_timeout", "safety.", "float", lo=0, lo_open=True),
                          action, r.get(s, "gcs_timeout", "safety.", "float", None, lo=0, lo_open=True),
                          r.get(s, "stall_timeout", "safety.", "float", None, lo=0, lo_open=True),
                          r.get(s, "stall_command", "safety.", "float", 0.15, lo=0, hi=1, lo_open=True))
    if safety.esc_timeout < rates.period:
        raise r.err("safety.esc_timeout", f"at least one loop period ({rates.period:g} s)", safety.esc_timeout)
    if safety.gcs_timeout is not None and safety.gcs_timeout < rates.period:
        raise r.err("safety.gcs_timeout", f"at least one loop period ({rates.period:g} s)", safety.gcs_timeout)

    # [[outputs]]
    outs_raw = data.get("outputs")
    if not (isinstance(outs_raw, list) and outs_raw):
        raise r.err("outputs", "a non-empty array of tables ([[outputs]])",
                    outs_raw if "outputs" in data else "nothing (missing)")
    max_index = MAX_VESC_ID if proto == "vesc" else MAX_ESC - 1
    outs, seen_esc, seen_fmu = [], {}, {}
    for i, o in enumerate(outs_raw):
        pre = f"outputs[{i}]."
        if not isinstance(o, dict):
            raise r.err(f"outputs[{i}]", "a table", o)
        r.unknown(o, ("fmu", "esc_index", "reverse", "scale"), pre)
        name = r.get(o, "fmu", pre, "str")
        if not _FMU_OUT_RE.match(name):
            raise r.err(pre + "fmu", "an ESC output of the FMU, 'esc[k]' with k >= 1", name)
        idx = r.get(o, "esc_index", pre, "int", lo=0, hi=max_index)
        if idx in seen_esc:
            raise r.err(pre + "esc_index", f"an index not used already (outputs[{seen_esc[idx]}])", idx)
        if name in seen_fmu:
            raise r.err(pre + "fmu", f"an output not mapped already (outputs[{seen_fmu[name]}])", name)
        seen_esc[idx], seen_fmu[name] = i, i
        outs.append(OutputMap(name, idx, r.get(o, "reverse", pre, "bool", False),
                              r.get(o, "scale", pre, "float", 1.0, lo=0, hi=1, lo_open=True)))

    # [[inputs]]
    ins_raw = data.get("inputs")
    if not (isinstance(ins_raw, list) and ins_raw):
        raise r.err("inputs", "a non-empty array of tables ([[inputs]])",
                    ins_raw if "inputs" in data else "nothing (missing)")
    ins, seen_in = [], {}
    plain = ", ".join(f"{k}.{f}" for k, v in SENSOR_FIELDS.items() for f in v if (k, f) not in SENSOR_ARRAYS)
    arrays = ", ".join(f"{k}.{f}[i] (i = 0..{n - 1})" for (k, f), n in SENSOR_ARRAYS.items())
    expected = f"MESSAGE.field: one of {plain}, or {arrays}"
    for i, o in enumerate(ins_raw):
        pre = f"inputs[{i}]."
        if not isinstance(o, dict):
            raise r.err(f"inputs[{i}]", "a table", o)
        r.unknown(o, ("fmu", "source", "timeout", "scale", "offset", "range", "freeze_timeout"), pre)
        name = r.get(o, "fmu", pre, "str")
        if not _FMU_IN_RE.match(name):
            raise r.err(pre + "fmu", "an FMU input name such as 'eta[4]'", name)
        if name in seen_in:
            raise r.err(pre + "fmu", f"an input not fed already (inputs[{seen_in[name]}])", name)
        if name in consts:
            raise r.err(pre + "fmu", "an input not also set constant in [fmu.inputs]", name)
        seen_in[name] = i
        src = r.get(o, "source", pre, "str")
        mt = _SOURCE_RE.match(src)
        if not mt or mt.group(1) not in SENSOR_FIELDS or mt.group(2) not in SENSOR_FIELDS[mt.group(1)]:
            raise r.err(pre + "source", expected, src)
        msg, fld, index = mt.group(1), mt.group(2), mt.group(3)
        size = SENSOR_ARRAYS.get((msg, fld))
        if (size is not None) != (index is not None) or (index is not None and int(index) >= size):
            raise r.err(pre + "source", expected, src)
        timeout = r.get(o, "timeout", pre, "float", lo=0, lo_open=True)
        if timeout < rates.period:
            raise r.err(pre + "timeout", f"at least one loop period ({rates.period:g} s)", timeout)
        lo, hi = DEFAULT_RANGES.get(name, (-math.inf, math.inf))
        if "range" in o:
            rg = o["range"]
            if (not isinstance(rg, list) or len(rg) != 2
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in rg)
                    or not rg[0] < rg[1]):
                raise r.err(pre + "range", "[lo, hi] with two numbers lo < hi", rg)
            lo, hi = max(float(rg[0]), lo), min(float(rg[1]), hi)
            if not lo < hi:
                raise r.err(pre + "range", f"a range that overlaps what the FMU accepts {DEFAULT_RANGES[name]}", rg)
        ins.append(InputMap(name, msg, fld, None if index is None else int(index),
                            r.get(o, "scale", pre, "float", 1.0), r.get(o, "offset", pre, "float", 0.0),
                            timeout, lo, hi, r.get(o, "freeze_timeout", pre, "float", None, lo=0, lo_open=True)))

    # [joint_command]
    jc = None
    if "joint_command" in data:
        j = r.table(data, "joint_command")
        r.unknown(j, ("outputs", "target_system", "target_component", "rate_hz"), "joint_command.")
        jo = j.get("outputs")
        if not (isinstance(jo, list) and 1 <= len(jo) <= 8 and all(isinstance(x, str) and _FMU_IN_RE.match(x)
                                                                  for x in jo)) or len(set(jo)) != len(jo):
            raise r.err("joint_command.outputs", "a list of 1..8 distinct FMU output names such as 'tau_q[1]'",
                        jo if "outputs" in j else "nothing (missing)")
        jc = JointCommandConfig(tuple(jo), r.get(j, "target_system", "joint_command.", "int", lo=1, hi=255),
                                r.get(j, "target_component", "joint_command.", "int", 0, lo=0, hi=255),
                                r.get(j, "rate_hz", "joint_command.", "float", None, lo=0, lo_open=True))

    # [attitude_target]
    at = None
    if "attitude_target" in data:
        a = r.table(data, "attitude_target")
        r.unknown(a, ("target_system", "target_component"), "attitude_target.")
        at = AttitudeTargetConfig(r.get(a, "target_system", "attitude_target.", "int", lo=1, hi=255),
                                  r.get(a, "target_component", "attitude_target.", "int", 0, lo=0, hi=255))

    # [planner]
    planner = None
    if "planner" in data:
        pl = r.table(data, "planner")
        r.unknown(pl, ("mode", "duration", "path", "parameters"), "planner.")
        mode = r.get(pl, "mode", "planner.", "str")
        if mode not in PLANNER_MODES:
            raise r.err("planner.mode", f"one of {list(PLANNER_MODES)}", mode)
        duration = r.get(pl, "duration", "planner.", "float", lo=0, lo_open=True)
        ppath = resolve(r.get(pl, "path", "planner.", "str")) if "path" in pl or mode == "end_effector" else None
        pparams = r.table(pl, "parameters", "planner.", required=False)
        if pparams and ppath is None:
            raise r.err("planner.parameters", "no parameters without planner.path (the built-in move has none)",
                        dict(pparams))
        _check_parameters(r, pparams, "planner.parameters.")
        for k in pparams:
            if PLANNER_OWNED.match(k):
                raise r.err(f"planner.parameters.{k}", "a parameter the gateway does not set itself for each "
                            "goal (mode, xi0, n_segments, segment[*], ee.goal, ee.goal_relative, ee.t0, ee.T)", k)
        _check_step(r, pparams, "planner.parameters.h", rates)
        for i, o in enumerate(ins):
            if o.fmu.split("[")[0] in SETPOINT_VECTORS:
                raise r.err(f"inputs[{i}].fmu", "no set point input (xi_d, xidot_d, xiddot_d) while [planner] "
                            "sets them", o.fmu)
        planner = PlannerConfig(mode, duration, ppath, dict(pparams))

    return GatewayConfig(source, fmu, can_cfg, mav, rates, safety, tuple(outs), tuple(ins), vesc, jc, at,
                         planner, recording=parse_recording(data, source, base_dir))



def _check_parameters(r: _Reader, params: dict, prefix: str) -> None:
    for k, v in params.items():
        if isinstance(v, bool) or (isinstance(v, int)) or (isinstance(v, float) and math.isfinite(v)):
            continue
        raise r.err(f"{prefix}{k}", "a finite number, an integer or true/false", v)


def _check_step(r: _Reader, params: dict, fld: str, rates: RatesConfig) -> None:
    """The loop period must be a multiple of an FMU's internal step h (when it is configured)."""
    h = params.get("h")
    if isinstance(h, (int, float)) and not isinstance(h, bool) and h > 0:
        k = rates.period / h
        if abs(k - round(k)) > 1e-9 * max(1.0, k) or round(k) < 1:
            raise r.err("rates.loop_hz", f"a rate whose period is a multiple of {fld} = {h:g} s", rates.loop_hz)


def _signing(r: _Reader, sg: dict, resolve) -> SigningConfig:
    pre = "mavlink.signing."
    r.unknown(sg, ("key", "key_file", "link_id", "unsigned_sensors"), pre)
    if ("key" in sg) == ("key_file" in sg):
        raise r.err(pre + "key", "exactly one of key (64 hex digits) and key_file",
                    "both" if "key" in sg else "neither")
    if "key" in sg:
        text = sg["key"]
        if not isinstance(text, str):
            raise r.err(pre + "key", "64 hex digits (a 32-byte key)", "a " + type(text).__name__)
        fld = pre + "key"
        key = _hex_key(text)
        if key is None:  # never echo a key into an error message
            raise r.err(fld, "64 hex digits (a 32-byte key)", f"{len(text)} characters that are not that")
    else:
        kp = resolve(r.get(sg, "key_file", pre, "str"))
        fld = pre + "key_file"
        try:
            raw = kp.read_bytes()
        except OSError as exc:
            raise r.err(fld, "a readable key file", f"{kp}: {exc.strerror}") from None
        if len(raw) == _SIGNING_KEY_LEN:
            key = raw
        else:
            try:
                key = _hex_key(raw.decode("ascii"))
            except UnicodeDecodeError:
                key = None
        if key is None:
            raise r.err(fld, "a file of 32 bytes, or of 64 hex digits", f"{kp}: {len(raw)} bytes")
    return SigningConfig(key, r.get(sg, "link_id", pre, "int", 0, lo=0, hi=255),
                         r.get(sg, "unsigned_sensors", pre, "bool", False))


def _hex_key(text: str) -> bytes | None:
    t = text.strip()
    if len(t) != 2 * _SIGNING_KEY_LEN:
        return None
    try:
        return bytes.fromhex(t)
    except ValueError:
        return None
