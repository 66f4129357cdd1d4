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

#: Sensor fields that can feed an FMU input: message -> field names (JOINT_STATE takes an index).
SENSOR_FIELDS = {
    "ATTITUDE": ("roll", "pitch", "yaw", "rollspeed", "pitchspeed", "yawspeed"),
    "LOCAL_POSITION_NED": ("x", "y", "z", "vx", "vy", "vz"),
    "JOINT_STATE": ("position", "velocity", "effort"),
}
MAX_ESC = 20  # RawCommand: int14[<=20]
_SOURCE_RE = re.compile(r"^([A-Z_]+)\.([a-z]+)(?:\[([0-9]+)\])?$")
_FMU_OUT_RE = re.compile(r"^esc\[([1-9][0-9]*)\]$")
_FMU_IN_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*\[[1-9][0-9]*\]$")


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

    def bus_kwargs(self) -> dict:
        """Arguments of ``can.Bus(...)``."""
        return {"interface": self.interface, "channel": self.channel, "bitrate": self.bitrate}


@dataclass(frozen=True)
class MavlinkConfig:
    connections: tuple[str, ...]
    system_id: int
    component_id: int
    gcs_system_ids: frozenset[int]


@dataclass(frozen=True)
class RatesConfig:
    loop_hz: float
    node_status_hz: float
    status_hz: float  # UVMS_CONTROLLER_STATUS and HEARTBEAT on MAVLink

    @property
    def period(self) -> float:
        return 1.0 / self.loop_hz


@dataclass(frozen=True)
class SafetyConfig:
    max_command: float  # |normalised ESC command| limit, 0 < x <= 1
    slew_rate: float  # normalised units per second
    esc_timeout: float  # s without esc.Status -> thruster failed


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


@dataclass(frozen=True)
class InputMap:
    fmu: str  # e.g. "eta[4]"
    message: str  # ATTITUDE, LOCAL_POSITION_NED, JOINT_STATE
    field: str  # roll, x, position, ...
    index: int | None  # JOINT_STATE entries (0-based); None otherwise
    scale: float
    offset: float
    timeout: float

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
    r.unknown(data, ("fmu", "can", "mavlink", "rates", "safety", "outputs", "inputs"), "")

    # [fmu]
    f = r.table(data, "fmu")
    r.unknown(f, ("path", "parameters", "inputs"), "fmu.")
    p = Path(r.get(f, "path", "fmu.", "str"))
    if not p.is_absolute() and base_dir is not None:
        p = base_dir / p
    params = r.table(f, "parameters", "fmu.", required=False)
    for k, v in params.items():
        if isinstance(v, bool) or (isinstance(v, int)) or (isinstance(v, float) and math.isfinite(v)):
            continue
        raise r.err(f"fmu.parameters.{k}", "a finite number, an integer or true/false", v)
    consts = r.table(f, "inputs", "fmu.", required=False)
    for k, v in consts.items():
        if not _FMU_IN_RE.match(k):
            raise r.err(f"fmu.inputs.{k}", "an FMU input name such as 'xi_d[3]'", k)
        if not (isinstance(v, bool) or (isinstance(v, (int, float)) and math.isfinite(v))):
            raise r.err(f"fmu.inputs.{k}", "a finite number or true/false", v)
    fmu = FmuConfig(p, dict(params), dict(consts))

    # [can]
    c = r.table(data, "can")
    r.unknown(c, ("interface", "channel", "bitrate", "node_id"), "can.")
    can_cfg = CanConfig(r.get(c, "interface", "can.", "str"), str(r.get(c, "channel", "can.", "str")),
                        r.get(c, "bitrate", "can.", "int", 1_000_000, lo=10_000, hi=1_000_000),
                        r.get(c, "node_id", "can.", "int", lo=1, hi=127))

    # [mavlink]
    m = r.table(data, "mavlink")
    r.unknown(m, ("connections", "system_id", "component_id", "gcs_system_ids"), "mavlink.")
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
    mav = MavlinkConfig(tuple(conns), sysid, compid, frozenset(gcs))

    # [rates]
    rt = r.table(data, "rates")
    r.unknown(rt, ("loop_hz", "node_status_hz", "status_hz"), "rates.")
    loop_hz = r.get(rt, "loop_hz", "rates.", "float", lo=1, hi=1000)
    rates = RatesConfig(loop_hz,
                        r.get(rt, "node_status_hz", "rates.", "float", 1.0, lo=1, hi=min(loop_hz, 500)),
                        r.get(rt, "status_hz", "rates.", "float", 1.0, lo=0.1, hi=loop_hz))
    h = params.get("h")
    if isinstance(h, (int, float)) and not isinstance(h, bool) and h > 0:
        k = rates.period / h
        if abs(k - round(k)) > 1e-9 * max(1.0, k) or round(k) < 1:
            raise r.err("rates.loop_hz", f"a rate whose period is a multiple of fmu.parameters.h = {h:g} s",
                        loop_hz)

    # [safety]
    s = r.table(data, "safety")
    r.unknown(s, ("max_command", "slew_rate", "esc_timeout"), "safety.")
    safety = SafetyConfig(r.get(s, "max_command", "safety.", "float", 1.0, lo=0, hi=1, lo_open=True),
                          r.get(s, "slew_rate", "safety.", "float", lo=0, lo_open=True),
                          r.get(s, "esc_timeout", "safety.", "float", lo=0, lo_open=True))
    if safety.esc_timeout < rates.period:
        raise r.err("safety.esc_timeout", f"at least one loop period ({rates.period:g} s)", safety.esc_timeout)

    # [[outputs]]
    outs_raw = data.get("outputs")
    if not (isinstance(outs_raw, list) and outs_raw):
        raise r.err("outputs", "a non-empty array of tables ([[outputs]])",
                    outs_raw if "outputs" in data else "nothing (missing)")
    outs, seen_esc, seen_fmu = [], {}, {}
    for i, o in enumerate(outs_raw):
        pre = f"outputs[{i}]."
        if not isinstance(o, dict):
            raise r.err(f"outputs[{i}]", "a table", o)
        r.unknown(o, ("fmu", "esc_index", "reverse", "scale"), pre)
        name = r.get(o, "fmu", pre, "str")
        if not _FMU_OUT_RE.match(name):
            raise r.err(pre + "fmu", "an ESC output of the FMU, 'esc[k]' with k >= 1", name)
        idx = r.get(o, "esc_index", pre, "int", lo=0, hi=MAX_ESC - 1)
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
    for i, o in enumerate(ins_raw):
        pre = f"inputs[{i}]."
        if not isinstance(o, dict):
            raise r.err(f"inputs[{i}]", "a table", o)
        r.unknown(o, ("fmu", "source", "timeout", "scale", "offset"), pre)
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
        expected = ("MESSAGE.field: one of " + ", ".join(f"{k}.{f}" for k, v in SENSOR_FIELDS.items()
                                                          if k != "JOINT_STATE" for f in v)
                    + ", JOINT_STATE.position[i] / velocity[i] / effort[i] (i = 0..7)")
        if not mt or mt.group(1) not in SENSOR_FIELDS or mt.group(2) not in SENSOR_FIELDS[mt.group(1)]:
            raise r.err(pre + "source", expected, src)
        msg, fld, index = mt.group(1), mt.group(2), mt.group(3)
        if (msg == "JOINT_STATE") != (index is not None) or (index is not None and int(index) > 7):
            raise r.err(pre + "source", expected, src)
        timeout = r.get(o, "timeout", pre, "float", lo=0, lo_open=True)
        if timeout < rates.period:
            raise r.err(pre + "timeout", f"at least one loop period ({rates.period:g} s)", timeout)
        ins.append(InputMap(name, msg, fld, None if index is None else int(index),
                            r.get(o, "scale", pre, "float", 1.0), r.get(o, "offset", pre, "float", 0.0),
                            timeout))

    return GatewayConfig(source, fmu, can_cfg, mav, rates, safety, tuple(outs), tuple(ins))
