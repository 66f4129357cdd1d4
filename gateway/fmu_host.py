"""The controller FMU inside the gateway: one :class:`uvms_fmu.fmu.slave.Slave`, addressed by name.

``FmuHost(config).load()`` instantiates the FMU, checks that every name the configuration uses
exists with the right causality (a ConfigError naming the configuration field otherwise),
initialises it with ``[fmu.parameters]`` and sets the constant ``[fmu.inputs]``. ``step(inputs,
dt)`` sets the inputs, does one doStep and returns the mapped outputs. An FMU that refuses a call
(fmpy's FMICallException: NaN input, core failure, ...) raises :class:`FmuError` with the FMU's own
messages; after that the FMU is in its Error state and only :meth:`free` is useful.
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
        self.thrusters: list[str] = []  # thruster_enabled[k] names of the FMU
        self._enabled: dict[str, bool] = {}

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
        self.thrusters = slave.names("thruster_enabled")
        self._enabled = {n: True for n in self.thrusters}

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
        for k, on in enabled.items():
            name = f"thruster_enabled[{k}]"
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
        """Set inputs, doStep(time, dt), return the configured outputs by name."""
        s = self.slave
        if s is None:
            raise FmuError("FMU not loaded")
        try:
            if inputs:
                s.set(dict(inputs))
            s.step(self.time, dt)
            values = s.get(self.output_names)
        except Exception as exc:
            raise FmuError(self._describe(s, f"doStep at t = {self.time:g} s failed", exc)) from exc
        self.time = s.time
        return dict(zip(self.output_names, values))

    def get(self, names: Iterable[str]) -> list:
        return self.slave.get(list(names))
