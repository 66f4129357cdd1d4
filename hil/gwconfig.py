"""The gateway configuration for a bench run: generated from the scenario and the bench config, so
that the gateway hosts the controller FMU with exactly the co-simulation's parameters.

    data = gateway_config(sc, "dob", bench_cfg, port=14550)
    write_toml(data, "run/gateway.toml")

* ``[fmu]``: the controller FMU with every parameter of ``uvms_fmu.cosim.scenario_parameters``
  (nominal model, gains, h); ``[fmu.inputs]`` holds the set point xi_d = [eta0; q0] when the
  scenario has no end-effector goal (station keeping);
* ``[planner]`` (scenarios with a ``[goal]``): the planner FMU in end-effector mode, duration =
  the goal's T, with the co-simulation's planner parameters except those the gateway sets for
  each goal; the bench's ground station sends the goal (SET_POSITION_TARGET_LOCAL_NED) at t0;
* ``[can]``: the bench's bus; ``[mavlink]``: ``udpin:127.0.0.1:PORT``, system 1 component 191,
  ground station 255; ``[[outputs]]`` esc[k] -> ESC index k - 1 with the bench's wiring
  reversal; ``[[inputs]]``: LOCAL_POSITION_NED x, y, z -> eta[1..3], ATTITUDE -> eta[4..6] and
  nu[4..6], ODOMETRY vx, vy, vz (body) -> nu[1..3], JOINT_STATE -> q, qdot;
  ``[joint_command]``: tau_q[1..m] to the bench's arm controller.

Scenarios with trajectory segments or events are refused (UVMSError): the gateway takes its set
points from constant inputs or from goals, not from a scenario's timeline.
"""

from __future__ import annotations

import math
from pathlib import Path

from uvms_fmu.errors import UVMSError

GATEWAY_SYSTEM_ID = 1
GATEWAY_COMPONENT_ID = 191
GATEWAY_NODE_ID = 10


def _input(fmu: str, source: str, timeout: float) -> dict:
    return {"fmu": fmu, "source": source, "timeout": timeout}


def gateway_config(sc, controller: str, bench, port: int, gains=None, fmu_dir: Path | None = None,
                   record_dir: Path | None = None, sensor_timeout: float = 0.3, esc_timeout: float = 0.2,
                   status_hz: float = 20.0, slew_rate: float = 50.0, freeze_timeout: float = 0.5,
                   stall_timeout: float = 0.3, stall_command: float = 0.15) -> dict:
    """The gateway TOML as a dict (see the module docstring)."""
    from uvms_fmu.cosim import fmu_paths, scenario_parameters
    from uvms_fmu.fmu.build import DEFAULT_OUT

    if sc.segments:
        raise UVMSError(f"scenario '{sc.name}': trajectory segments are not supported on the HIL bench "
                        f"(the gateway holds a constant set point or follows an end-effector goal)")
    if sc.events:
        raise UVMSError(f"scenario '{sc.name}': scenario events are not supported on the HIL bench; "
                        f"configure faults in the bench file ([[fault]], hil/faults.py)")
    paths = fmu_paths(2, fmu_dir if fmu_dir is not None else DEFAULT_OUT)
    values = scenario_parameters(sc, controller, gains)
    m = sc.arm.n_joints
    loop_hz = 1.0 / sc.dt
    params = {k: v for k, v in values["UVMSController"].items() if _finite(v)}
    data: dict = {"fmu": {"path": str(paths["UVMSController"]), "parameters": params}}
    if sc.goal is None:
        xi0 = list(sc.eta0) + list(sc.q0)
        data["fmu"]["inputs"] = {f"xi_d[{i + 1}]": float(v) for i, v in enumerate(xi0)}
    data["can"] = {"interface": bench.can.interface, "channel": bench.can.channel,
                   "bitrate": bench.can.bitrate, "node_id": GATEWAY_NODE_ID}
    data["mavlink"] = {"connections": [f"udpin:127.0.0.1:{port}"], "system_id": GATEWAY_SYSTEM_ID,
                       "component_id": GATEWAY_COMPONENT_ID, "gcs_system_ids": [bench.gcs.system_id]}
    data["rates"] = {"loop_hz": loop_hz, "node_status_hz": 1.0, "status_hz": status_hz}
    data["safety"] = {"max_command": 1.0, "slew_rate": slew_rate, "esc_timeout": esc_timeout,
                      "failsafe_action": "zero", "stall_timeout": stall_timeout, "stall_command": stall_command}
    data["outputs"] = [{"fmu": f"esc[{k + 1}]", "esc_index": k, "reverse": bool(rev), "scale": 1.0}
                       for k, rev in enumerate(bench.esc.reverse)]
    ins = [_input(f"eta[{i + 1}]", f"LOCAL_POSITION_NED.{a}", sensor_timeout) for i, a in enumerate("xyz")]
    ins += [_input(f"eta[{i + 4}]", f"ATTITUDE.{a}", sensor_timeout) for i, a in enumerate(("roll", "pitch", "yaw"))]
    ins += [_input(f"nu[{i + 1}]", f"ODOMETRY.v{a}", sensor_timeout) for i, a in enumerate("xyz")]
    ins += [_input(f"nu[{i + 4}]", f"ATTITUDE.{a}", sensor_timeout)
            for i, a in enumerate(("rollspeed", "pitchspeed", "yawspeed"))]
    ins += [_input(f"q[{j + 1}]", f"JOINT_STATE.position[{j}]", sensor_timeout) for j in range(m)]
    ins += [_input(f"qdot[{j + 1}]", f"JOINT_STATE.velocity[{j}]", sensor_timeout) for j in range(m)]
    for i in ins:  # the pose streams are checked for freezing (the bench moves, with or without noise)
        if i["fmu"].startswith("eta["):
            i["freeze_timeout"] = freeze_timeout
    data["inputs"] = ins
    data["joint_command"] = {"outputs": [f"tau_q[{j + 1}]" for j in range(m)],
                             "target_system": bench.arm.system_id, "target_component": bench.arm.component_id}
    if sc.goal is not None:
        from gateway.config import PLANNER_OWNED

        pp = {k: v for k, v in values["UVMSPlanner"].items() if not PLANNER_OWNED.match(k) and _finite(v)}
        data["planner"] = {"mode": "end_effector", "duration": float(sc.goal.T),
                           "path": str(paths["UVMSPlanner"]), "parameters": pp}
    if record_dir is not None:
        data["_record_dir"] = str(record_dir)  # consumed by the runner (see hil/runner.py)
    return data


def _finite(v) -> bool:
    return isinstance(v, bool) or isinstance(v, int) or (isinstance(v, float) and math.isfinite(v))


# --------------------------------------------------------------------------- TOML
def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"TOML value: expected a finite number, got {v!r}")
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise ValueError(f"TOML value: unsupported type {type(v).__name__}")


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else _value(k)


def to_toml(data: dict, header: str = "") -> str:
    """A small TOML writer for nested tables, arrays of tables and scalars / lists (no dates)."""
    lines = [f"# {ln}" for ln in header.splitlines()] + ([""] if header else [])

    def table(d: dict, prefix: str) -> None:
        scalars = {k: v for k, v in d.items() if not isinstance(v, dict)
                   and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
        for k, v in scalars.items():
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in d.items():
            name = f"{prefix}.{_key(k)}" if prefix else _key(k)
            if isinstance(v, dict):
                lines.extend(([""] if lines and lines[-1] else []) + [f"[{name}]"])
                table(v, name)
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for item in v:
                    lines.extend(([""] if lines and lines[-1] else []) + [f"[[{name}]]"])
                    table(item, name)

    table({k: v for k, v in data.items() if not k.startswith("_")}, "")
    return "\n".join(lines) + "\n"


def write_toml(data: dict, path, header: str = "") -> Path:
    path = Path(path)
    path.write_text(to_toml(data, header))
    return path
