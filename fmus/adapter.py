"""One generic pythonfmu slave that exposes any `plant.block.Block` as an FMI 2.0 co-simulation FMU.

A concrete FMU is a subclass naming what it wraps (fmus/rom_plant_fmu.py, fmus/pd_fmu.py):

    class FlexsatRomPlant(adapter.BlockSlave):
        options = {"seed": Option(0, description="noise seed")}
        @staticmethod
        def make_block(params, options): return ROMPlant(params, seed=options["seed"])

Variables registered, in this order (value references 0, 1, ...):
    outputs      block.output_names, causality output, unit block.output_units, no direct feedthrough
    inputs       block.input_names, causality input, start 0
    parameters   every real of the parameter set (fmus/parameters.py), causality parameter, variability fixed,
                 start from the parameter set embedded in the FMU (resources/flexsat_params.toml)
    options      the block's own settings (seed, gains, ...), causality parameter, variability fixed

Stepping: doStep(t, h) calls `block.step(t, h, u)` with the inputs held over [t, t + h); the outputs after
doStep are the block's outputs at t + h (a controller's: the command it computed from the inputs at t, held over
the step). Outputs depend on no input at the same instant (ModelStructure dependencies=""), so a Gauss-Seidel
master that steps a controller before its plant reproduces `controllers.closed_loop.simulate` exactly.

FMU state: get/set FMU state saves and restores the block's whole internal state (`block.get_state()`, e.g. the
ROM state vector, the noise generator, filter memories), the inputs, the time and the parameter values, not only
the registered variables (pythonfmu's default); serialised states are pickled.
"""
from __future__ import annotations

import ctypes
import functools
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.variables import Boolean, Integer, Real

from flexsat.core import params as parameters
from flexsat.core.blas import pin_blas_threads
from flexsat.core.block import Block

from . import parameters as flat_parameters
from flexsat.core.units import unit_definitions

PARAMS_RESOURCE = "flexsat_params.toml"


@dataclass(frozen=True)
class Option:
    """A block setting exposed as an FMI parameter; its FMI type follows `start` (bool, int or float)."""
    start: bool | int | float
    unit: str | None = None
    description: str = ""


class UnitReal(Real):
    """pythonfmu's Real with a `unit` attribute on its <Real> element."""

    def __init__(self, name: str, unit: str | None = None, **kwargs):
        super().__init__(name, **kwargs)
        self.unit = unit

    def to_xml(self) -> Element:
        node = super().to_xml()
        if self.unit:
            node.find("Real").set("unit", self.unit)
        return node


def _hold_references(slave: Fmi2Slave) -> None:
    """Work around a reference-count bug of pythonfmu 0.7.0's C++ layer.

    When a Python call raises, pythonfmu (handle_py_exception -> cleanPyObject) releases its references to the
    slave class, the slave instance and its log queue, returns fmi2Fatal, and releases them again in
    fmi2FreeInstance. The second release frees objects that are still alive and the next garbage collection
    of the host process crashes (measured: segfault in gc). One extra reference per raised exception balances it.
    """
    for obj in (type(slave), slave, slave.log_queue):
        ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))


def _entry_point(method):
    """Wrap an FMI entry point so that an exception leaving it keeps pythonfmu's references balanced."""
    @functools.wraps(method)
    def guarded(self, *args):
        try:
            return method(self, *args)
        except BaseException:
            _hold_references(self)
            raise
    return guarded


class BlockSlave(Fmi2Slave):
    """Generic slave; subclasses set `make_block`, `options`, `description` and optionally `output_variability`."""

    options: dict[str, Option] = {}
    output_variability = Fmi2Variability.continuous
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=1.0, step_size=0.01)
    author = "flexsat"
    license = "MIT"

    @staticmethod
    def make_block(params: parameters.SatelliteParams, options: dict[str, Any]) -> Block:
        raise NotImplementedError("a BlockSlave subclass must define make_block(params, options)")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        pin_blas_threads()                   # one BLAS thread, as the benchmarks measure (core/blas.py)
        if self.resources is None:
            raise RuntimeError(f"{type(self).__name__}: no resources folder, cannot read {PARAMS_RESOURCE}")
        self._base_params = parameters.load(Path(self.resources) / PARAMS_RESOURCE)
        self._flat = flat_parameters.flatten(self._base_params)
        self._param_values = {f.name: f.start for f in self._flat}
        self._option_values = {name: opt.start for name, opt in self.options.items()}
        self._initialized = False
        self._time = 0.0
        self.block = self.make_block(self._base_params, dict(self._option_values))
        self._u = np.zeros(len(self.block.input_names))
        self._y = np.array(self.block.outputs(), dtype=float)
        self._register_ports()
        self._register_parameters()

    # --- registration ------------------------------------------------------------------------------------
    def _register_ports(self) -> None:
        b = self.block
        for k, (name, unit) in enumerate(zip(b.output_names, b.output_units)):
            self.register_variable(UnitReal(
                name, unit=unit, causality=Fmi2Causality.output, variability=self.output_variability,
                getter=lambda k=k: self._y[k]), nested=False)
        for k, (name, unit) in enumerate(zip(b.input_names, b.input_units)):
            self.register_variable(UnitReal(
                name, unit=unit, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                start=0.0, getter=lambda k=k: self._u[k], setter=lambda v, k=k: self._set_input(k, v)),
                nested=False)

    def _register_parameters(self) -> None:
        for f in self._flat:
            self.register_variable(UnitReal(
                f.name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=f"parameter file key {flat_parameters.toml_key(f.path)}", start=f.start,
                getter=lambda n=f.name: self._param_values[n],
                setter=lambda v, n=f.name: self._set_fixed(self._param_values, n, float(v))), nested=False)
        kinds = {bool: Boolean, int: Integer, float: UnitReal}
        for name, opt in self.options.items():
            kind = kinds[type(opt.start)]
            extra = {"unit": opt.unit} if kind is UnitReal else {}
            self.register_variable(kind(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                description=opt.description or None, start=opt.start, **extra,
                getter=lambda n=name: self._option_values[n],
                setter=lambda v, n=name, t=type(opt.start): self._set_fixed(self._option_values, n, t(v))),
                nested=False)

    def _set_input(self, k: int, value: float) -> None:
        self._u[k] = value

    def _set_fixed(self, store: dict, name: str, value) -> None:
        if self._initialized:
            raise RuntimeError(f"{name} is a fixed parameter: set it before exitInitializationMode")
        store[name] = value

    # --- model description ------------------------------------------------------------------------------
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:
        """pythonfmu's description plus UnitDefinitions, output dependencies and InitialUnknowns; a fixed-step
        block (Block.fixed_step) declares canHandleVariableCommunicationStepSize = false.

        pythonfmu 0.7.0 lists outputs in ModelStructure/Outputs without dependencies (= depends on every input)
        and omits InitialUnknowns, which FMI 2.0 requires for outputs with initial="calculated".
        """
        root = super().to_xml(model_options)
        if self.block.fixed_step:              # core/block.py: the block takes only steps of its sample time
            root.find("CoSimulation").set("canHandleVariableCommunicationStepSize", "false")
        units = list(self.block.output_units) + list(self.block.input_units)
        units += [o.unit for o in self.options.values() if o.unit]
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, unit_definitions(units))
        structure = root.find("ModelStructure")
        outputs = structure.find("Outputs")
        if outputs is not None:
            for unknown in outputs:
                unknown.set("dependencies", "")
            initial = SubElement(structure, "InitialUnknowns")
            for unknown in outputs:
                SubElement(initial, "Unknown", index=unknown.get("index"))
        return root

    # --- FMI calls --------------------------------------------------------------------------------------
    @_entry_point
    def setup_experiment(self, start_time: float, stop_time=None, tolerance=None):
        self._time = float(start_time)

    @_entry_point
    def exit_initialization_mode(self):
        """Rebuild the block if a parameter or option changed; reset it (seeded); outputs valid from here."""
        changed = {f.name: self._param_values[f.name] for f in self._flat
                   if self._param_values[f.name] != f.start}
        if changed or self._option_values != {n: o.start for n, o in self.options.items()}:
            params = flat_parameters.apply(self._base_params, changed)
            self.block = self.make_block(params, dict(self._option_values))
        self._y = np.array(self.block.outputs(), dtype=float)
        self._initialized = True

    @_entry_point
    def do_step(self, current_time: float, step_size: float) -> bool:
        try:
            self._y = np.array(self.block.step(current_time, step_size, self._u.copy()), dtype=float)
        except (FloatingPointError, ValueError, np.linalg.LinAlgError) as exc:
            self.log(f"doStep({current_time}, {step_size}) failed: {exc}")
            return False
        self._time = current_time + step_size
        return True

    set_real = _entry_point(Fmi2Slave.set_real)
    set_integer = _entry_point(Fmi2Slave.set_integer)
    set_boolean = _entry_point(Fmi2Slave.set_boolean)
    set_string = _entry_point(Fmi2Slave.set_string)
    get_real = _entry_point(Fmi2Slave.get_real)
    get_integer = _entry_point(Fmi2Slave.get_integer)
    get_boolean = _entry_point(Fmi2Slave.get_boolean)
    get_string = _entry_point(Fmi2Slave.get_string)
    enter_initialization_mode = _entry_point(Fmi2Slave.enter_initialization_mode)
    terminate = _entry_point(Fmi2Slave.terminate)

    # --- whole-state get/set -------------------------------------------------------------------------
    @_entry_point
    def _get_fmu_state(self) -> dict:
        return {"block": self.block.get_state(), "inputs": self._u.copy(), "outputs": self._y.copy(),
                "time": self._time, "initialized": self._initialized}

    @_entry_point
    def _set_fmu_state(self, state: dict) -> None:
        self.block.set_state(state["block"])
        self._u = state["inputs"].copy()
        self._y = state["outputs"].copy()
        self._time = state["time"]
        self._initialized = state["initialized"]

    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        return pickle.dumps(state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> dict:
        return pickle.loads(data)
