"""The one interface shared by plants and controllers: a discrete-time block with named ports.

    block.input_names, block.output_names        port names (plant/ports.py), fixed order
    block.reset(seed)                            back to the initial condition; seeds every noise generator
    block.step(t, dt, u) -> y                    advance from t to t + dt with inputs u held; outputs at t + dt
    block.outputs()                              outputs at the current time (before the first step: at t0)
    block.get_state() / block.set_state(s)       the whole internal state (for FMU get/set state, rollback)

Inputs and outputs are float arrays in port order; `input_vector(values)` builds the inputs from a name -> value
mapping and `output_dict(y)` names the outputs. The ROM plant,
the truth plant and every controller implement it, so the master, the FMUs and the reports take any of them.
"""
from __future__ import annotations

import copy
from abc import ABC, abstractmethod

import numpy as np


class PortError(KeyError):
    """An unknown port name was used; the message names it and lists the known ones."""


class Block(ABC):
    input_names: list[str]
    output_names: list[str]
    input_units: list[str]
    output_units: list[str]

    @abstractmethod
    def reset(self, seed: int | None = None) -> None: ...

    @abstractmethod
    def step(self, t: float, dt: float, u: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def outputs(self) -> np.ndarray: ...

    def get_state(self) -> dict:
        """A deep copy of every attribute that changes while stepping (override for a leaner copy)."""
        return copy.deepcopy({k: getattr(self, k) for k in self._state_attributes})

    def set_state(self, state: dict) -> None:
        for k, v in copy.deepcopy(state).items():
            setattr(self, k, v)

    _state_attributes: tuple[str, ...] = ()

    def input_vector(self, values: dict[str, float], default: float = 0.0) -> np.ndarray:
        """Inputs in port order from a name -> value mapping; unknown names raise PortError."""
        unknown = set(values) - set(self.input_names)
        if unknown:
            raise PortError(f"unknown input port(s) {sorted(unknown)}; inputs are {self.input_names}")
        return np.array([values.get(n, default) for n in self.input_names], dtype=float)

    def output_dict(self, y: np.ndarray | None = None) -> dict[str, float]:
        y = self.outputs() if y is None else y
        return dict(zip(self.output_names, map(float, y)))
