"""The one interface shared by plants and controllers: a discrete-time block with named ports.

    block.input_names, block.output_names        port names (core/ports.py), fixed order
    block.reset(seed)                            back to the initial condition; seeds every noise generator
    block.step(t, dt, u) -> y                    advance from t to t + dt with inputs u held; outputs at t + dt
    block.outputs()                              outputs at the current time (before the first step: at t0)
    block.get_state() / block.set_state(s)       the whole internal state (for FMU get/set state, rollback)

Inputs and outputs are float arrays in port order; `input_vector` and `output_dict` translate from and to names.
The ROM plant, the truth plant and every controller implement it, so the master, the FMUs and the reports take
any of them.

State for rollback is declared, never assumed: every concrete block either lists the attributes that change
while stepping in `_state_attributes` (() for a block without state) or overrides `get_state` and `set_state`
together. Instantiating a block that does neither raises TypeError naming the class, so an FMU built on a block
can never claim get/set state while restoring nothing. After `set_state(s)` the block's outputs and every later
step are bit for bit those that followed `s = get_state()` (tests/test_rollback.py checks every block of the
project). The state's size must not grow with the run length: diagnostics that accumulate (timings) live
outside it.

Step length: a block honours the dt it is stepped with (a co-simulation master may halve a rejected step), unless
it declares `fixed_step = True`: it then takes only steps of its `sample_time` and refuses others by name, and its
FMU declares canHandleVariableCommunicationStepSize = false, so that the master never halves its steps.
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

    def __new__(cls, *args, **kwargs):
        gets, sets = cls.get_state is not Block.get_state, cls.set_state is not Block.set_state
        if gets != sets:
            raise TypeError(f"{cls.__name__}: overrides {'get_state' if gets else 'set_state'} without "
                            f"{'set_state' if gets else 'get_state'}; a block's state is saved and restored as a pair")
        if not gets and getattr(cls, "_state_attributes", None) is None:
            raise TypeError(f"{cls.__name__}: a Block must declare its state for rollback: set _state_attributes "
                            "(the attributes that change while stepping; () if there are none) or override "
                            "get_state and set_state")
        return super().__new__(cls)

    @abstractmethod
    def reset(self, seed: int | None = None) -> None: ...

    @abstractmethod
    def step(self, t: float, dt: float, u: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def outputs(self) -> np.ndarray: ...

    _state_attributes: tuple[str, ...] | None = None     # declared by every concrete block (see module docstring)
    fixed_step: bool = False                             # True: only steps of `sample_time` (module docstring)

    def get_state(self) -> dict:
        """A deep copy of the declared state attributes."""
        return copy.deepcopy({k: getattr(self, k) for k in self._state_attributes})

    def set_state(self, state: dict) -> None:
        """Restore a `get_state` result (copied again, so one saved state can be restored many times)."""
        for k, v in copy.deepcopy(state).items():
            setattr(self, k, v)

    def input_vector(self, values: dict[str, float], default: float = 0.0) -> np.ndarray:
        """Inputs in port order from a name -> value mapping; unknown names raise PortError."""
        unknown = set(values) - set(self.input_names)
        if unknown:
            raise PortError(f"unknown input port(s) {sorted(unknown)}; inputs are {self.input_names}")
        return np.array([values.get(n, default) for n in self.input_names], dtype=float)

    def output_dict(self, y: np.ndarray | None = None) -> dict[str, float]:
        y = self.outputs() if y is None else y
        return dict(zip(self.output_names, map(float, y)))
