"""One co-simulation FMU instance (FMI 2.0 or 3.0) driven through fmpy, with the FMI calls kept explicit.

The master talks to every FMU through this class only, so an FMU from pythonfmu, from C or from a Simulink
export is treated alike. The FMI call sequence is the one of the standard (and of fmpy.simulate):

    instantiate -> [set parameter start values] -> enter initialisation (FMI 2: setupExperiment first)
    -> [set inputs] -> exit initialisation -> { set inputs, doStep(t, h), get outputs }* -> terminate -> free

Real (FMI 2 Real, FMI 3 Float64) inputs and outputs go through preallocated ctypes buffers that are views of
the master's signal arrays, so a communication step costs one fmiSet, one fmiDoStep and one fmiGet call per
FMU without list conversions; on this path the C functions fmpy loaded are called directly and their status
checked here, as fmpy does. Integer and Boolean ports take fmpy's typed calls (slower, rarely used).

Any status worse than warning raises `FMICallException` (fmpy's); `do_step` turns a *discard* into a
`StepDiscarded` (the step may be redone after a rollback) and lets error and fatal propagate.
"""
from __future__ import annotations

import ctypes
import shutil
from dataclasses import dataclass

import numpy as np
from fmpy import extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

# Type categories: ports of the same category may be connected.
REAL_TYPES = {"Real", "Float64", "Float32"}
INTEGER_TYPES = {"Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
                 "UInt64"}
BOOLEAN_TYPES = {"Boolean"}
STRING_TYPES = {"String"}
WARNING, DISCARD = 1, 2


def type_category(type_name: str) -> str:
    """'real', 'integer', 'boolean', 'string' or 'other' (FMI 3 Binary, Clock: not exchanged by the master)."""
    for category, names in (("real", REAL_TYPES), ("integer", INTEGER_TYPES), ("boolean", BOOLEAN_TYPES),
                            ("string", STRING_TYPES)):
        if type_name in names:
            return category
    return "other"


class StepDiscarded(Exception):
    """doStep returned fmiDiscard: the FMU could not complete the step (it may succeed after a rollback)."""


@dataclass(frozen=True)
class StepResult:
    terminate: bool = False          # FMI 3 terminateSimulation flag


_OK = StepResult()


def _typed_call(fmi3: bool, type_name: str, direction: str) -> str:
    """Name of fmpy's typed get/set method for a variable type, e.g. ('Integer', 'get') -> 'getInteger'."""
    if not fmi3:
        name = {"Enumeration": "Integer"}.get(type_name, type_name)
    else:
        name = type_name if type_name != "Enumeration" else "Int64"
    return direction + name


class Slave:
    """One instance of an FMU.

    Args:
        name: instance name in the system (also the FMI instance name).
        path: the .fmu file.
        model_description: fmpy's parsed model description of `path`.
        unzip_dir: where the FMU is extracted (default: a temporary folder from fmpy.extract).
    """

    def __init__(self, name: str, path, model_description, unzip_dir=None):
        self.name = name
        self.md = model_description
        self.fmi3 = model_description.fmiVersion.startswith("3")
        if model_description.coSimulation is None:
            raise ValueError(f"FMU {name!r} ({path}) has no co-simulation interface")
        self._owns_unzip_dir = unzip_dir is None
        self.unzip_dir = unzip_dir or extract(str(path))
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.fmu = cls(guid=model_description.guid, unzipDirectory=self.unzip_dir,
                       modelIdentifier=model_description.coSimulation.modelIdentifier, instanceName=name)
        self._in_vr = self._out_vr = None
        self._in_ptr = self._out_ptr = None
        self._n_in = self._n_out = 0
        self._other_in: list[tuple[str, list[int], np.ndarray]] = []
        self._other_out: list[tuple[str, list[int], np.ndarray]] = []
        self._state = None
        self.instantiated = False

    # --- life cycle -------------------------------------------------------------------------------------------
    def instantiate(self) -> None:
        if self.fmi3:
            self.fmu.instantiate(visible=False, loggingOn=False, eventModeUsed=False, earlyReturnAllowed=False)
        else:
            self.fmu.instantiate(visible=False, loggingOn=False)
        self.instantiated = True
        names = ("fmi3SetFloat64", "fmi3GetFloat64", "fmi3DoStep") if self.fmi3 else (
            "fmi2SetReal", "fmi2GetReal", "fmi2DoStep")
        self._c_set, self._c_get, self._c_step = (self.fmu._functions[n] for n in names)

    def enter_initialization(self, start_time: float, stop_time: float) -> None:
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time)
        else:
            self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
            self.fmu.enterInitializationMode()

    def exit_initialization(self) -> None:
        self.fmu.exitInitializationMode()

    def close(self) -> None:
        """Terminate and free the instance; never raises (it runs on the failure path too)."""
        if not self.instantiated:
            return
        self.instantiated = False
        try:
            self.free_state()
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - an FMU that failed may refuse to terminate; free it anyway
            pass
        try:
            self.fmu.freeInstance()          # fmiFreeInstance, then unload the library
        except Exception:  # noqa: BLE001
            pass
        if self._owns_unzip_dir:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)

    # --- start values --------------------------------------------------------------------------------------
    def set_value(self, variable, value) -> None:
        """Set one variable of any type (parameters, start values) through fmpy's typed call."""
        getattr(self.fmu, _typed_call(self.fmi3, variable.type, "set"))([variable.valueReference], [value])

    # --- wiring the exchange buffers --------------------------------------------------------------------------
    def bind(self, inputs, input_array: np.ndarray, input_offset: int,
             outputs, output_array: np.ndarray, output_offset: int) -> None:
        """Bind this FMU's exchanged ports to slices of the master's signal arrays.

        inputs/outputs: model variables in the order they occupy input_array[input_offset:...] and
        output_array[output_offset:...]; real ones must come first (the fast path), then integer/boolean.
        """
        self._n_in, self._in_vr, self._in_ptr, self._other_in = self._bind(inputs, input_array, input_offset)
        self._n_out, self._out_vr, self._out_ptr, self._other_out = self._bind(outputs, output_array,
                                                                              output_offset)

    def _bind(self, variables, array: np.ndarray, offset: int):
        real = [v for v in variables if type_category(v.type) == "real" and v.type != "Float32"]
        others = variables[len(real):]
        if any(type_category(v.type) == "real" and v.type != "Float32" for v in others):
            raise ValueError(f"{self.name}: real ports must precede the other ports in the exchange order")
        vr = (ctypes.c_uint * len(real))(*[v.valueReference for v in real])
        ptr = array[offset:offset + len(real)].ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        grouped: dict[str, list] = {}
        for k, v in enumerate(others, start=offset + len(real)):
            grouped.setdefault(v.type, []).append((v.valueReference, k))
        other = [(t, [r for r, _ in items], np.array([k for _, k in items])) for t, items in grouped.items()]
        return len(real), vr, ptr, other

    def set_inputs(self, input_array: np.ndarray) -> None:
        """Push this FMU's slice of the master's input array into the FMU."""
        if self._n_in:
            status = self._c_set(self.fmu.component, self._in_vr, self._n_in, self._in_ptr, self._n_in) \
                if self.fmi3 else self._c_set(self.fmu.component, self._in_vr, self._n_in, self._in_ptr)
            if status > WARNING:
                raise FMICallException("fmi3SetFloat64" if self.fmi3 else "fmi2SetReal", status)
        for type_name, vrs, index in self._other_in:
            values = input_array[index]
            values = [bool(v) for v in values] if type_name == "Boolean" else [int(round(v)) for v in values]
            getattr(self.fmu, _typed_call(self.fmi3, type_name, "set"))(vrs, values)

    def get_outputs(self, output_array: np.ndarray) -> None:
        """Read this FMU's outputs into its slice of the master's output array."""
        if self._n_out:
            status = self._c_get(self.fmu.component, self._out_vr, self._n_out, self._out_ptr, self._n_out) \
                if self.fmi3 else self._c_get(self.fmu.component, self._out_vr, self._n_out, self._out_ptr)
            if status > WARNING:
                raise FMICallException("fmi3GetFloat64" if self.fmi3 else "fmi2GetReal", status)
        for type_name, vrs, index in self._other_out:
            output_array[index] = getattr(self.fmu, _typed_call(self.fmi3, type_name, "get"))(vrs)

    # --- stepping ----------------------------------------------------------------------------------------------
    def do_step(self, t: float, h: float) -> StepResult:
        """Advance from t to t + h. Raises StepDiscarded on fmiDiscard, FMICallException on error/fatal."""
        try:
            if self.fmi3:
                _, terminate, _, _ = self.fmu.doStep(t, h)
                return StepResult(terminate=bool(terminate))
        except FMICallException as exc:
            if exc.status == DISCARD:
                raise StepDiscarded(str(exc)) from exc
            raise
        status = self._c_step(self.fmu.component, t, h, 1)
        if status == DISCARD:
            raise StepDiscarded(f"fmi2DoStep returned status {status} (discard)")
        if status > WARNING:
            raise FMICallException("fmi2DoStep", status)
        return _OK

    # --- state for rollback ------------------------------------------------------------------------------------
    def save_state(self) -> None:
        """Get the FMU state (the FMU may update the previous state object in place, as FMI allows)."""
        if self._state is None:
            self._state = self.fmu.getFMUState()
        else:
            get = self.fmu.fmi3GetFMUState if self.fmi3 else self.fmu.fmi2GetFMUstate
            get(self.fmu.component, ctypes.byref(self._state))

    def restore_state(self) -> None:
        self.fmu.setFMUState(self._state)

    def free_state(self) -> None:
        if self._state is not None:
            state, self._state = self._state, None
            self.fmu.freeFMUState(state)
