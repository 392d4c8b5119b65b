"""FMU slave script of a toy controller that the registry test declares (tests/test_registry.py).

Direct rate feedback on each PZT from its own sensor, V_j = sat(-gain (s_j(t) - s_j(t - dt)) / dt), and no
wheel torque: small, self-contained (the block is defined here, so the FMU needs only the bundled flexsat and
this file), and it damps the beams.
"""
import numpy as np
from pythonfmu import Fmi2Variability

from flexsat.controllers.base import Controller
from flexsat.fmus import adapter


class RateFeedback(Controller):
    _state_attributes = ("_command", "_s_prev")

    def __init__(self, params, gain: float):
        super().__init__(params)
        self.gain = gain
        self.reset()

    def reset(self, seed=None) -> None:
        self._command = np.zeros(self.n_pzt + 3)
        self._s_prev = None

    def step(self, t, dt, y):
        s, _, _ = self.split_measurements(y)
        rate = np.zeros_like(s) if self._s_prev is None else (s - self._s_prev) / dt
        self._s_prev = s.copy()
        self._command = self.saturate(np.concatenate([-self.gain * rate, np.zeros(3)]))
        return self._command


class ToyRateFeedback(adapter.BlockSlave):
    description = "toy rate feedback on each PZT (tests/test_registry.py)"
    output_variability = Fmi2Variability.discrete
    options = {"gain": adapter.Option(0.2, "s", "rate gain [V/(V/s)]")}

    @staticmethod
    def make_block(params, options):
        return RateFeedback(params, options["gain"])
