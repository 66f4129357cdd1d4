"""One co-simulation FMU instance through fmpy, addressed by variable name.

    s = Slave("build/fmus/fmi3/UVMSController.fmu")
    s.initialize({"controller_type": 4, "h": 0.001})
    s.set_vector("eta", eta); s.step(0.0, 0.01); s.vector("thrust")
    s.free()

Works for FMI 2.0 and 3.0 (the version is read from the modelDescription). Every message the FMU
logs is kept in `messages` as (status, category, message); a failing FMI call raises fmpy's
FMICallException. One unzipped copy per Slave unless `unzipdir` is shared.
"""

from __future__ import annotations

import ctypes as C
import re
import shutil
import tempfile
from ctypes import byref

import numpy as np
from fmpy import extract, read_model_description

from ..errors import UVMSError

STATUS = ("OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING")

# FMI 2: fmpy's native logger proxy (which expands printf-style messages) keeps a single global
# logger, so every instance gets the same logger and the messages are routed by the
# componentEnvironment, a per-Slave number.
_SLAVES: dict[int, "Slave"] = {}
_NEXT_ID = [1]
_FMI2_LOGGER = None


def _fmi2_logger():
    global _FMI2_LOGGER
    if _FMI2_LOGGER is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        def logger(env, instance_name, status, category, message):
            slave = _SLAVES.get(env or 0)
            if slave is not None:
                slave.messages.append((STATUS[status], category.decode(), message.decode()))

        _FMI2_LOGGER = fmi2CallbackLoggerTYPE(logger)
    return _FMI2_LOGGER


class Slave:
    def __init__(self, fmu: str, unzipdir: str | None = None, name: str = "instance",
                 logging_on: bool = False, token: str | None = None):
        """token: the instantiation token to pass (default the modelDescription's); a failed
        instantiation raises RuntimeError with the FMU's own messages."""
        self.md = read_model_description(fmu)
        self.version = int(self.md.fmiVersion.split(".")[0])
        self._own_dir = unzipdir is None
        self.unzipdir = unzipdir or extract(fmu, tempfile.mkdtemp(prefix="uvms_fmu_"))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        self.time = 0.0
        mid = self.md.coSimulation.modelIdentifier
        if self.version == 2:
            from fmpy.fmi1 import calloc, free
            from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                                   fmi2CallbackFunctions)

            self._id = _NEXT_ID[0]
            _NEXT_ID[0] += 1
            _SLAVES[self._id] = self
            cb = fmi2CallbackFunctions()
            cb.logger = _fmi2_logger()
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            cb.componentEnvironment = self._id
            try:  # fmpy's C proxy expands the printf-style message
                from fmpy.logging import addLoggerProxy

                addLoggerProxy(byref(cb))
            except Exception:  # pragma: no cover - proxy missing: raw messages
                pass
            self._callbacks = cb
            self.fmu = FMU2Slave(guid=token or self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=mid, instanceName=name)
            self._instantiate(lambda: self.fmu.instantiate(callbacks=cb, loggingOn=logging_on))
        else:
            from fmpy.fmi3 import FMU3Slave

            def log3(env, status, category, message):
                self.messages.append((STATUS[status], category.decode(), message.decode()))

            self.fmu = FMU3Slave(guid=token or self.md.guid, unzipDirectory=self.unzipdir,
                                 modelIdentifier=mid, instanceName=name)
            self._instantiate(lambda: self.fmu.instantiate(loggingOn=logging_on, logMessage=log3))

    def _instantiate(self, call) -> None:
        try:
            call()
        except Exception as exc:
            self.fmu.freeLibrary()
            _SLAVES.pop(getattr(self, "_id", 0), None)
            if self._own_dir:
                shutil.rmtree(self.unzipdir, ignore_errors=True)
            msgs = "; ".join(m for _, _, m in self.messages)
            raise RuntimeError(f"{self.md.modelName}: instantiation failed: {msgs}") from exc

    # ----------------------------------------------------------------------------- names
    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise KeyError(f"{self.md.modelName}: no variable {name!r}") from None

    def names(self, prefix: str) -> list[str]:
        """prefix[1], prefix[2], ... in value-reference order."""
        pat = re.compile(re.escape(prefix) + r"\[[0-9]+\]$")
        return [v.name for v in self.md.modelVariables if pat.match(v.name)]

    # ----------------------------------------------------------------------------- values
    def _kind(self, name: str) -> str:
        t = self.variables[name].type
        return {"Real": "Real", "Float64": "Real", "Integer": "Integer", "Int32": "Integer",
                "Boolean": "Boolean"}[t]

    def set(self, values: dict) -> None:
        groups: dict[str, tuple[list, list]] = {"Real": ([], []), "Integer": ([], []), "Boolean": ([], [])}
        for name, val in values.items():
            vrs, vals = groups[self._kind(name)]
            vrs.append(self.vr(name))
            vals.append(val)
        f = self.fmu
        for kind, (vrs, vals) in groups.items():
            if not vrs:
                continue
            if kind == "Real":
                (f.setReal if self.version == 2 else f.setFloat64)(vrs, [float(v) for v in vals])
            elif kind == "Integer":
                (f.setInteger if self.version == 2 else f.setInt32)(vrs, [int(v) for v in vals])
            else:
                f.setBoolean(vrs, [bool(v) for v in vals])

    def get(self, names: list[str]) -> list:
        """The values of names, in that order: one get call per variable type (not one per name)."""
        kinds = [self._kind(n) for n in names]
        vrs = [self.vr(n) for n in names]
        out: list = [None] * len(names)
        f = self.fmu
        for kind in dict.fromkeys(kinds):
            idx = [i for i, k in enumerate(kinds) if k == kind]
            vr = [vrs[i] for i in idx]
            if kind == "Real":
                vals = (f.getReal if self.version == 2 else f.getFloat64)(vr)
            elif kind == "Integer":
                vals = (f.getInteger if self.version == 2 else f.getInt32)(vr)
            else:
                vals = [bool(x) for x in f.getBoolean(vr)]
            for i, v in zip(idx, vals):
                out[i] = v
        return out

    def __getitem__(self, name: str):
        return self.get([name])[0]

    def set_vector(self, prefix: str, values) -> None:
        names = self.names(prefix)
        values = list(np.asarray(values).ravel()) if not isinstance(values, (list, tuple)) else list(values)
        if len(values) != len(names):
            raise ValueError(f"{prefix}: expected {len(names)} values, got {len(values)}")
        self.set(dict(zip(names, values)))

    def vector(self, prefix: str) -> np.ndarray:
        return np.array(self.get(self.names(prefix)), dtype=float)

    # ----------------------------------------------------------------------------- life cycle
    def initialize(self, parameters: dict | None = None, start: float = 0.0) -> None:
        f = self.fmu
        if self.version == 2:
            f.setupExperiment(startTime=start)
            f.enterInitializationMode()
        else:
            f.enterInitializationMode(startTime=start)
        if parameters:
            self.set(parameters)
        f.exitInitializationMode()
        self.time = start

    def step(self, t: float, dt: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
        self.time = t + dt

    # ----------------------------------------------------------------------------- FMU states
    def get_state(self):
        return self.fmu.getFMUState()

    def set_state(self, state) -> None:
        self.fmu.setFMUState(state)

    def free_state(self, state) -> None:
        self.fmu.freeFMUState(state)

    def serialize(self, state) -> bytes:
        return self.fmu.serializeFMUState(state)

    def deserialize(self, data: bytes):
        if self.version == 2:
            return self.fmu.deSerializeFMUstate(data)
        return self.fmu.deserializeFMUState(data)

    def set_debug_logging(self, on: bool, categories: list[str]) -> None:
        self.fmu.setDebugLogging(on, categories)

    def errors(self) -> list[str]:
        return [m for s, _, m in self.messages if s in ("ERROR", "FATAL")]

    def free(self) -> None:
        try:
            self.fmu.freeInstance()
        finally:
            _SLAVES.pop(getattr(self, "_id", 0), None)
            if self._own_dir:
                shutil.rmtree(self.unzipdir, ignore_errors=True)


class RawCalls:
    """Direct FMI calls on a Slave's instance for hot loops: real get / set from / to raw addresses
    and doStep, as C function pointers of the FMU's library. They bypass fmpy's per-call list
    conversion and status wrapping (fmpy's FMU2Slave.setReal + doStep + getReal costs 6-7 us);
    the caller checks the returned status (:meth:`check`)."""

    def __init__(self, slave: Slave):
        f = slave.fmu
        self.slave = slave
        self.v = slave.version
        self.c = f.component.value if hasattr(f.component, "value") else f.component
        addr = lambda name: C.cast(getattr(f.dll, name), C.c_void_p).value  # noqa: E731
        vp, sz, dbl = C.c_void_p, C.c_size_t, C.c_double
        names = ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep") if self.v == 2 else \
            ("fmi3GetFloat64", "fmi3SetFloat64", "fmi3DoStep")
        self.addr = dict(zip(("get", "set", "step"), map(addr, names)))  # for callers in C
        if self.v == 2:
            self._get = C.CFUNCTYPE(C.c_int, vp, vp, sz, vp)(addr("fmi2GetReal"))
            self._set = C.CFUNCTYPE(C.c_int, vp, vp, sz, vp)(addr("fmi2SetReal"))
            self._step = C.CFUNCTYPE(C.c_int, vp, dbl, dbl, C.c_int)(addr("fmi2DoStep"))
        else:
            self._get = C.CFUNCTYPE(C.c_int, vp, vp, sz, vp, sz)(addr("fmi3GetFloat64"))
            self._set = C.CFUNCTYPE(C.c_int, vp, vp, sz, vp, sz)(addr("fmi3SetFloat64"))
            self._step = C.CFUNCTYPE(C.c_int, vp, dbl, dbl, C.c_bool, vp, vp, vp, vp)(addr("fmi3DoStep"))
            self._flags = (C.c_bool * 3)()
            self._last = C.c_double()
            self._fp = [C.addressof(self._flags) + i * C.sizeof(C.c_bool) for i in range(3)]
            self._lp = C.addressof(self._last)

    def vrs(self, names: list[str]):
        """(the c_uint32 array of names' value references, its address, its length); keep the
        array alive while its address is in use."""
        a = (C.c_uint32 * len(names))(*[self.slave.vr(n) for n in names])
        return a, C.addressof(a), len(names)

    def check(self, rc: int, what: str) -> None:
        """Raise UVMSError with the FMU's error messages when rc is Error or Fatal (> Warning)."""
        if rc > 1:
            msgs = "; ".join(self.slave.errors()) or "no message"
            raise UVMSError(f"{self.slave.md.modelName}: {what} failed (status {rc}): {msgs}")


class RealStep:
    """set Reals -> doStep -> get Reals for fixed lists of names, in three direct FMI calls
    (RawCalls) on preallocated arrays: the gateway's per-cycle step.

        io = RealStep(slave, ["eta[1]", ...], ["esc[1]", ...])
        out = io.step([0.1, ...], t, dt)   # list of the outputs' values, in order

    Only Real (FMI 3: Float64) variables; a status above Warning raises UVMSError naming the call
    and the time, with the FMU's messages."""

    def __init__(self, slave: Slave, inputs: list[str], outputs: list[str]):
        for n in (*inputs, *outputs):
            if slave._kind(n) != "Real":
                raise UVMSError(f"{slave.md.modelName}: RealStep: {n} is {slave.variables[n].type}, "
                                f"expected a Real / Float64 variable")
        self.raw = raw = RawCalls(slave)
        self.inputs, self.outputs = list(inputs), list(outputs)
        self._in_vr, self._in_vra, self._n_in = raw.vrs(self.inputs)
        self._out_vr, self._out_vra, self._n_out = raw.vrs(self.outputs)
        self._in = (C.c_double * max(1, self._n_in))()
        self._out = (C.c_double * max(1, self._n_out))()
        self._in_a, self._out_a = C.addressof(self._in), C.addressof(self._out)

    def step(self, values, t: float, dt: float) -> list[float]:
        r = self.raw
        n_in, n_out = self._n_in, self._n_out
        if n_in:
            self._in[:n_in] = values
        if r.v == 2:
            rc1 = r._set(r.c, self._in_vra, n_in, self._in_a) if n_in else 0
            rc2 = r._step(r.c, t, dt, 1) if rc1 <= 1 else 0
            rc3 = r._get(r.c, self._out_vra, n_out, self._out_a) if rc1 <= 1 and rc2 <= 1 else 0
        else:
            rc1 = r._set(r.c, self._in_vra, n_in, self._in_a, n_in) if n_in else 0
            rc2 = r._step(r.c, t, dt, True, *r._fp, r._lp) if rc1 <= 1 else 0
            rc3 = r._get(r.c, self._out_vra, n_out, self._out_a, n_out) if rc1 <= 1 and rc2 <= 1 else 0
        if rc1 > 1:
            r.check(rc1, f"setting the inputs at t = {t:g} s")
        if rc2 > 1:
            r.check(rc2, f"doStep at t = {t:g} s")
        if rc3 > 1:
            r.check(rc3, f"getting the outputs at t = {t:g} s")
        return self._out[:n_out]
