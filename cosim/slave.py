"""One co-simulation FMU instance (FMI 2.0 or 3.0) driven through fmpy, with the FMI calls kept explicit.

The master talks to every FMU through this class only, so an FMU from pythonfmu, from C or from a Simulink
export is treated alike. The FMI call sequence is the one of the standard (and of fmpy.simulate):

    instantiate -> [set parameter start values] -> enter initialisation (FMI 2: setupExperiment first)
    -> [set inputs] -> exit initialisation -> { set inputs, doStep(t, h), get outputs }* -> terminate -> free

Ports go through two lanes of master arrays. The float lane (a float64 array) holds Real/Float64 ports, then
Float32 and Boolean ports (0/1); its Real/Float64 part goes through preallocated ctypes buffers that are views of
the master's arrays, so a communication step costs one fmiSet, one fmiDoStep and one fmiGet call per FMU without
list conversions (on this path the C functions fmpy loaded are called directly and their status checked here, as
fmpy does). The integer lane (an object array of Python ints) holds every integer type (FMI 2 Integer and
Enumeration, FMI 3 Int8..UInt64 and Enumeration) exactly, never through float64; a value that does not fit the
input's type (an Int64 output of 2^40 into an Int32 input) raises `InputOutOfRange` naming the input.

Any status worse than warning raises `FMICallException` (fmpy's, naming the FMI function); `do_step` turns a
*discard* into a `StepDiscarded` (the step may be redone after a rollback), unless the FMU asks to end the
simulation (FMI 2: fmi2GetBooleanStatus(fmi2Terminated) true after the discard; FMI 3: terminateSimulation),
which it reports in its `StepResult`; error and fatal propagate.
"""
from __future__ import annotations

import ctypes
import math
import shutil
from dataclasses import dataclass

import numpy as np
from fmpy import extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from .capabilities import integer_range, interface_problem, signals_termination

# Type categories: ports of the same category may be connected.
REAL_TYPES = {"Real", "Float64", "Float32"}
INTEGER_TYPES = {"Integer", "Enumeration", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
                 "UInt64"}
BOOLEAN_TYPES = {"Boolean"}
STRING_TYPES = {"String"}
WARNING, DISCARD, ERROR = 1, 2, 3
FMI2_LAST_SUCCESSFUL_TIME, FMI2_TERMINATED = 2, 3          # fmi2StatusKind
def type_category(type_name: str) -> str:
    """'real', 'integer', 'boolean', 'string' or 'other' (FMI 3 Binary, Clock: not exchanged by the master)."""
    for category, names in (("real", REAL_TYPES), ("integer", INTEGER_TYPES), ("boolean", BOOLEAN_TYPES),
                            ("string", STRING_TYPES)):
        if type_name in names:
            return category
    return "other"


class StepDiscarded(Exception):
    """doStep returned fmiDiscard: the FMU could not complete the step (it may succeed after a rollback)."""


class InputOutOfRange(ValueError):
    """An integer value that the input's type cannot hold."""

    def __init__(self, variable: str, type_name: str, value: int, bounds: tuple[int, int]):
        super().__init__(f"input {variable} ({type_name}, {bounds[0]}..{bounds[1]}) cannot hold {value}")
        self.variable = variable


@dataclass(frozen=True)
class StepResult:
    """What doStep said beyond its status. `terminate`: the FMU asks to end the simulation; `completed`: it
    reached t + h (False after a discard or an early end); `reached`: its last successful time [s] if it told."""
    terminate: bool = False
    completed: bool = True
    reached: float | None = None
    reason: str = ""


_OK = StepResult()


@dataclass
class Lane:
    """Ports bound to a slice of one of the master's arrays: `variables` occupy array[offset:offset + n]."""
    variables: list
    array: np.ndarray
    offset: int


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
            raise ValueError(f"FMU {name!r} ({path}) {interface_problem(model_description)}")
        self._owns_unzip_dir = unzip_dir is None
        self.unzip_dir = unzip_dir or extract(str(path))
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.fmu = cls(guid=model_description.guid, unzipDirectory=self.unzip_dir,
                       modelIdentifier=model_description.coSimulation.modelIdentifier, instanceName=name)
        self._in_vr = self._out_vr = None
        self._in_ptr = self._out_ptr = None
        self._n_in = self._n_out = 0
        self._other_in = self._other_out = self._int_in = self._int_out = []
        self._state = None
        self._signals_termination = signals_termination(model_description)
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
        if self.fmi3:       # fmi3DoStep's output arguments, allocated once
            self._terminate, self._last_time = ctypes.c_bool(False), ctypes.c_double(0.0)
            self._step_flags = (ctypes.byref(ctypes.c_bool(False)), ctypes.byref(self._terminate),
                                ctypes.byref(ctypes.c_bool(False)), ctypes.byref(self._last_time))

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
    def bind(self, float_in: Lane, int_in: Lane, float_out: Lane, int_out: Lane) -> None:
        """Bind this FMU's exchanged ports to slices of the master's arrays.

        Float lanes: Real/Float64 variables first (the fast path), then Float32 and Boolean. Integer lanes:
        integer variables of any FMI type, held as Python ints.
        """
        self._n_in, self._in_vr, self._in_ptr, self._other_in = self._bind_float(float_in)
        self._n_out, self._out_vr, self._out_ptr, self._other_out = self._bind_float(float_out)
        self._int_in, self._int_out = self._groups(int_in, 0), self._groups(int_out, 0)

    def _bind_float(self, lane: Lane):
        fast = [v for v in lane.variables if v.type in ("Real", "Float64")]
        if lane.variables[:len(fast)] != fast:
            raise ValueError(f"{self.name}: Real/Float64 ports must precede the other ports in the exchange order")
        vr = (ctypes.c_uint * len(fast))(*[v.valueReference for v in fast])
        ptr = lane.array[lane.offset:lane.offset + len(fast)].ctypes.data_as(ctypes.POINTER(ctypes.c_double))
        return len(fast), vr, ptr, self._groups(lane, len(fast))

    @staticmethod
    def _groups(lane: Lane, skip: int) -> list:
        """[(type, value references, indices into lane.array, variables)] for the variables after `skip`."""
        grouped: dict[str, list] = {}
        for k, v in enumerate(lane.variables[skip:], start=lane.offset + skip):
            grouped.setdefault(v.type, []).append((v, k))
        return [(t, [v.valueReference for v, _ in items], np.array([k for _, k in items], dtype=int),
                 [v for v, _ in items]) for t, items in grouped.items()]

    def check_set_status(self, status: int) -> None:
        """Raise FMICallException for a status of the float set call worse than warning."""
        if status > WARNING:
            raise FMICallException("fmi3SetFloat64" if self.fmi3 else "fmi2SetReal", status)

    def check_get_status(self, status: int) -> None:
        """Raise FMICallException for a status of the float get call worse than warning."""
        if status > WARNING:
            raise FMICallException("fmi3GetFloat64" if self.fmi3 else "fmi2GetReal", status)

    def set_inputs(self, float_array: np.ndarray, int_array: np.ndarray | None = None) -> None:
        """Push this FMU's slices of the master's input arrays into the FMU."""
        if self._n_in:
            status = self._c_set(self.fmu.component, self._in_vr, self._n_in, self._in_ptr, self._n_in) \
                if self.fmi3 else self._c_set(self.fmu.component, self._in_vr, self._n_in, self._in_ptr)
            if status > WARNING:
                self.check_set_status(status)
        for type_name, vrs, index, _ in self._other_in:
            values = float_array[index].tolist()
            values = [bool(v) for v in values] if type_name == "Boolean" else values
            getattr(self.fmu, _typed_call(self.fmi3, type_name, "set"))(vrs, values)
        for type_name, vrs, index, variables in self._int_in:
            values = int_array[index].tolist()
            low, high = integer_range(type_name, self.fmi3)
            for v, value in zip(variables, values):
                if not low <= value <= high:
                    raise InputOutOfRange(v.name, type_name, value, (low, high))
            getattr(self.fmu, _typed_call(self.fmi3, type_name, "set"))(vrs, values)

    def get_outputs(self, float_array: np.ndarray, int_array: np.ndarray | None = None) -> None:
        """Read this FMU's outputs into its slices of the master's output arrays."""
        if self._n_out:
            status = self._c_get(self.fmu.component, self._out_vr, self._n_out, self._out_ptr, self._n_out) \
                if self.fmi3 else self._c_get(self.fmu.component, self._out_vr, self._n_out, self._out_ptr)
            if status > WARNING:
                self.check_get_status(status)
        for type_name, vrs, index, _ in self._other_out:
            float_array[index] = getattr(self.fmu, _typed_call(self.fmi3, type_name, "get"))(vrs)
        for type_name, vrs, index, _ in self._int_out:
            values = getattr(self.fmu, _typed_call(self.fmi3, type_name, "get"))(vrs)
            for k, value in zip(index, values):
                int_array[k] = int(value)

    # --- stepping ----------------------------------------------------------------------------------------------
    def do_step(self, t: float, h: float) -> StepResult:
        """Advance from t to t + h. Raises StepDiscarded on a discard (unless the FMU ends the simulation: then a
        StepResult with terminate), FMICallException on error/fatal."""
        if self.fmi3:
            self._terminate.value = False
            status = self._c_step(self.fmu.component, t, h, True, *self._step_flags)
            terminate, reached = bool(self._terminate.value), float(self._last_time.value)
            if status == DISCARD and terminate:
                return StepResult(True, False, reached, "fmi3DoStep returned discard with terminateSimulation = "
                                                        "true")
            if status == DISCARD:
                raise StepDiscarded("fmi3DoStep returned status 2 (discard)")
            if status > WARNING:
                raise FMICallException("fmi3DoStep", status)
            if terminate:
                completed = abs(reached - (t + h)) <= 1e-9 * max(abs(t + h), h)
                return StepResult(True, completed, reached, "fmi3DoStep returned terminateSimulation = true")
            return _OK
        return self.fmi2_step_result(self._c_step(self.fmu.component, t, h, 1))

    def fmi2_step_result(self, status: int) -> StepResult:
        """What an fmi2DoStep status means (do_step; also for the compiled loop's, cosim/stepping.py)."""
        if status == DISCARD:
            if self._signals_termination and self._fmi2_terminated():
                return StepResult(True, False, self._fmi2_last_successful_time(),
                                  "fmi2DoStep returned discard and fmi2GetBooleanStatus(fmi2Terminated) is true")
            raise StepDiscarded(f"fmi2DoStep returned status {status} (discard)")
        if status > WARNING:
            raise FMICallException("fmi2DoStep", status)
        return _OK

    def _fmi2_terminated(self) -> bool:
        """fmi2GetBooleanStatus(fmi2Terminated), false if the FMU does not answer it."""
        return bool(self._fmi2_status("fmi2GetBooleanStatus", FMI2_TERMINATED, ctypes.c_int(0)))

    def _fmi2_last_successful_time(self) -> float | None:
        return self._fmi2_status("fmi2GetRealStatus", FMI2_LAST_SUCCESSFUL_TIME, ctypes.c_double(math.nan))

    def _fmi2_status(self, function: str, kind: int, value):
        """fmi2Get<Type>Status(kind) straight from the library (fmpy's wrapper raises on a discard, the usual
        answer to an unsupported inquiry); None if the FMU does not answer it."""
        call = self.fmu._functions.get(function)
        if call is None or call(self.fmu.component, kind, ctypes.byref(value)) > WARNING:
            return None
        return value.value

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
