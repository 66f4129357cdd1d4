"""The controller FMU inside the gateway: one :class:`uvms_fmu.fmu.slave.Slave`, addressed by name.

``FmuHost(config).load()`` instantiates the FMU, checks that every name the configuration uses
exists with the right causality (a ConfigError naming the configuration field otherwise),
initialises it with ``[fmu.parameters]`` and sets the constant ``[fmu.inputs]``. ``step(inputs,
dt)`` sets the inputs, does one doStep and returns the mapped outputs. An FMU that refuses a call
(fmpy's FMICallException: NaN input, core failure, ...) raises :class:`FmuError` with the FMU's own
messages; after that the FMU is in its Error state and only :meth:`free` is useful.

:class:`PlannerHost` hosts the planner FMU (``[planner].path``): reset and initialised again for
every goal, sampled and stepped with the controller (docs/gateway.md, "Goals").
"""

from __future__ import annotations

from typing import Iterable, Mapping

from uvms_fmu.errors import ConfigError

from .config import GatewayConfig


class FmuError(RuntimeError):
    """The FMU refused a call; the message carries what it logged."""


class FmuHost:
    def __init__(self, config: GatewayConfig):
        self.config = config
        self.slave = None
        self.time = 0.0
        self.output_names = [o.fmu for o in config.outputs]
        if config.joint_command is not None:
            self.output_names += [n for n in config.joint_command.outputs if n not in self.output_names]
        self.setpoint_names: dict[str, list[str]] = {}  # xi_d / xidot_d / xiddot_d -> FMU names
        self.thrusters: list[str] = []  # thruster_enabled[k] names of the FMU
        self._enabled: dict[str, bool] = {}
        self._thruster_names: dict[int, str] = {}
        self._steps: dict[tuple, object] = {}  # input names (in order) -> its RealStep

    # ----------------------------------------------------------------------------- life cycle
    def load(self) -> None:
        from uvms_fmu.fmu.slave import Slave

        cfg = self.config
        src = cfg.source
        if not cfg.fmu.path.is_file():
            raise ConfigError(src, "fmu.path", "an existing .fmu file", str(cfg.fmu.path))
        try:
            slave = Slave(str(cfg.fmu.path), name="gateway")
        except Exception as exc:
            raise ConfigError(src, "fmu.path", "a loadable co-simulation FMU", f"{cfg.fmu.path}: {exc}") from exc
        try:
            self._check_names(slave)
            try:
                slave.initialize(dict(cfg.fmu.parameters))
                if cfg.fmu.inputs:
                    slave.set(dict(cfg.fmu.inputs))
            except Exception as exc:
                raise FmuError(self._describe(slave, "initialisation failed", exc)) from exc
        except BaseException:
            slave.free()
            raise
        self.slave = slave
        self.time = 0.0
        self._steps = {}
        self.thrusters = slave.names("thruster_enabled")
        self._enabled = {n: True for n in self.thrusters}
        self._thruster_names = {k: f"thruster_enabled[{k}]" for k in range(1, len(self.thrusters) + 1)}
        self.setpoint_names = {p: slave.names(p) for p in ("xi_d", "xidot_d", "xiddot_d")}

    def setpoint(self) -> dict[str, list[float]]:
        """The FMU's current set point inputs: {"xi_d": [...], "xidot_d": [...], "xiddot_d": [...]}."""
        return {p: [float(x) for x in self.slave.get(names)] for p, names in self.setpoint_names.items()}

    def _check_names(self, slave) -> None:
        src, v = self.config.source, slave.variables
        model = slave.md.modelName

        def need(name: str, causality: str, fld: str) -> None:
            var = v.get(name)
            if var is None or var.causality != causality:
                raise ConfigError(src, fld, f"{'an' if causality[0] in 'aeiou' else 'a'} {causality} "
                                  f"of {model}", name if var is None else f"{name} ({var.causality})")

        for k in self.config.fmu.parameters:
            need(k, "parameter", f"fmu.parameters.{k}")
        for k in self.config.fmu.inputs:
            need(k, "input", f"fmu.inputs.{k}")
        for i, o in enumerate(self.config.outputs):
            need(o.fmu, "output", f"outputs[{i}].fmu")
            need(f"thruster_enabled[{o.thruster}]", "input", f"outputs[{i}].fmu")
        jc = self.config.joint_command
        for i, name in enumerate(jc.outputs if jc is not None else ()):
            need(name, "output", f"joint_command.outputs[{i}]")
        for i, o in enumerate(self.config.inputs):
            need(o.fmu, "input", f"inputs[{i}].fmu")
            if v[o.fmu].type not in ("Real", "Float64"):
                raise ConfigError(src, f"inputs[{i}].fmu", f"a Real input of {model}", f"{o.fmu} ({v[o.fmu].type})")

    @staticmethod
    def _describe(slave, what: str, exc: BaseException) -> str:
        msgs = "; ".join(slave.errors()[-5:]) or str(exc)
        return f"{slave.md.modelName}: {what}: {msgs}"

    def free(self) -> None:
        if self.slave is not None:
            s, self.slave = self.slave, None
            s.free()

    # ----------------------------------------------------------------------------- stepping
    def set_thrusters_enabled(self, enabled: Mapping[int, bool]) -> None:
        """thruster k (1-based) -> usable; only the changes are written to the FMU."""
        changes = {}
        names = self._thruster_names
        for k, on in enabled.items():
            name = names.get(k) or f"thruster_enabled[{k}]"
            if name in self._enabled and self._enabled[name] != bool(on):
                changes[name] = bool(on)
        if changes:
            try:
                self.slave.set(changes)
            except Exception as exc:
                raise FmuError(self._describe(self.slave, "setting thruster_enabled failed", exc)) from exc
            self._enabled.update(changes)

    def thruster_enabled(self, k: int) -> bool:
        return self._enabled.get(f"thruster_enabled[{k}]", False)

    def step(self, inputs: Mapping[str, float], dt: float) -> dict[str, float]:
        """Set inputs (Real), doStep(time, dt), return the configured outputs by name.

        Three direct FMI calls per step (uvms_fmu.fmu.slave.RealStep: one set, the doStep, one get
        on preallocated arrays), one RealStep per distinct list of input names."""
        s = self.slave
        if s is None:
            raise FmuError("FMU not loaded")
        key = tuple(inputs)
        io = self._steps.get(key)
        try:
            if io is None:
                from uvms_fmu.fmu.slave import RealStep

                io = self._steps[key] = RealStep(s, list(key), self.output_names)
            values = io.step(list(inputs.values()), self.time, dt)
        except Exception as exc:
            raise FmuError(self._describe(s, f"doStep at t = {self.time:g} s failed", exc)) from exc
        self.time = self.time + dt
        s.time = self.time
        return dict(zip(self.output_names, values))

    def get(self, names: Iterable[str]) -> list:
        return self.slave.get(list(names))


class PlannerHost:
    """The planner FMU (UVMSPlanner) inside the gateway: one instance, reset and initialised again
    for every goal, stepped with the controller.

    :meth:`start` resets the FMU (fmi2Reset / fmi3Reset) and initialises it with ``[planner.parameters]``
    plus what the goal sets: ``xi0`` and, in vehicle mode (``mode`` 0), one quintic segment per
    commanded axis (t0 = 0, T = planner.duration, the target); in end-effector mode (``mode`` 1),
    ``ee.goal`` (absolute NED, ``ee.goal_relative`` false), ``ee.t0`` = 0, ``ee.T`` = planner.duration.
    :meth:`sample` reads (xi_d, xidot_d, xiddot_d) at the planner's time, :meth:`advance` does one doStep.
    """

    def __init__(self, config: GatewayConfig):
        self.config = config
        self.slave = None
        self.names: dict[str, list[str]] = {}
        self.started = False

    def load(self, n_axes: int) -> None:
        from uvms_fmu.fmu.slave import Slave

        cfg, src = self.config, self.config.source
        pc = cfg.planner
        if not pc.path.is_file():
            raise ConfigError(src, "planner.path", "an existing .fmu file", str(pc.path))
        try:
            slave = Slave(str(pc.path), name="gateway_planner")
        except Exception as exc:
            raise ConfigError(src, "planner.path", "a loadable co-simulation FMU", f"{pc.path}: {exc}") from exc
        try:
            v = slave.variables
            model = slave.md.modelName
            for k in ("mode", "xi0[1]", "n_segments", "ee.goal[1]", "ee.T", "xi_d[1]"):
                if k not in v:
                    raise ConfigError(src, "planner.path", "the UVMSPlanner FMU (uvms build)", f"{model}: no {k}")
            for k in pc.parameters:
                if k not in v or v[k].causality != "parameter":
                    raise ConfigError(src, f"planner.parameters.{k}", f"a parameter of {model}", k)
            self.names = {p: slave.names(p) for p in ("xi_d", "xidot_d", "xiddot_d")}
            if len(self.names["xi_d"]) != n_axes:
                raise ConfigError(src, "planner.path", f"a planner with the controller's {n_axes} task axes",
                                  f"{model} with {len(self.names['xi_d'])}")
            h = pc.parameters.get("h", float(v["h"].start))
            k = cfg.rates.period / h
            if abs(k - round(k)) > 1e-9 * max(1.0, k) or round(k) < 1:
                raise ConfigError(src, "rates.loop_hz", f"a rate whose period is a multiple of the planner's "
                                  f"h = {h:g} s (set planner.parameters.h)", cfg.rates.loop_hz)
            self.segments_max = sum(1 for n in v if n.startswith("segment[") and n.endswith("].axis"))
        except BaseException:
            slave.free()
            raise
        self.slave = slave

    def parameters(self, xi0, targets=None, ee_goal=None) -> dict:
        """The parameters of one goal (see the class docstring): targets = {axis: value} (vehicle
        mode) or ee_goal = (x, y, z) (end-effector mode)."""
        pc = self.config.planner
        out = dict(pc.parameters)
        out.update({f"xi0[{i + 1}]": float(x) for i, x in enumerate(xi0)})
        if ee_goal is None:
            out.update({"mode": 0, "n_segments": len(targets)})
            for j, (axis, target) in enumerate(sorted(targets.items())):
                q = f"segment[{j + 1}]."
                out.update({q + "axis": int(axis), q + "kind": 1, q + "t0": 0.0, q + "T": float(pc.duration),
                            q + "target": float(target)})
        else:
            out.update({"mode": 1, "ee.goal_relative": False, "ee.t0": 0.0, "ee.T": float(pc.duration)})
            out.update({f"ee.goal[{i + 1}]": float(x) for i, x in enumerate(ee_goal)})
        return out

    def start(self, xi0, targets=None, ee_goal=None) -> None:
        s = self.slave
        try:
            if self.started:
                s.fmu.reset()
            self.started = True
            s.initialize(self.parameters(xi0, targets, ee_goal))
            self._k = 0
        except Exception as exc:
            raise FmuError(FmuHost._describe(s, "planner initialisation failed", exc)) from exc

    def sample(self) -> tuple[list[float], list[float], list[float]]:
        s = self.slave
        try:
            return tuple([float(x) for x in s.get(self.names[p])] for p in ("xi_d", "xidot_d", "xiddot_d"))
        except Exception as exc:
            raise FmuError(FmuHost._describe(s, "planner get failed", exc)) from exc

    def advance(self, dt: float) -> None:
        s = self.slave
        try:
            s.step(self._k * dt, dt)  # communication points k dt, as the co-simulation master's
            self._k += 1
        except Exception as exc:
            raise FmuError(FmuHost._describe(s, f"planner doStep at t = {s.time:g} s failed", exc)) from exc

    def free(self) -> None:
        if self.slave is not None:
            s, self.slave = self.slave, None
            s.free()
