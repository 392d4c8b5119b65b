"""PD baseline (the paper's comparison): attitude PD on the reaction wheels, collocated PD on each PZT.

    tau_w = sat(-K_p,att theta_err - K_d,att omega),     theta_err = 2 sign(q0) q_vec   [N m]
    V_j   = sat(-k_p s_j - k_d ds_j/dt)                                              [V]

s_j is patch j's own sensor voltage. ds/dt comes from a backward difference through a first-order low-pass
filter with time constant `derivative_filter` (the sensor noise, std 0.05 V, would otherwise be amplified by
1/dt). Positive actuator voltage gives positive sensor voltage (plant/pzt.py), so k_d > 0 adds damping.

Default gains: from a sweep on the ROM (initial 1st-mode deflection, 8 s): with the 10 ms sample, the hold and
the backward difference lag the 29 Hz modes by more than 90 deg, so k_d >= 0.6 with a 20-30 ms filter drives
them unstable (a limit cycle at the 100 V bound); k_d = 0.5 with a 40 ms filter is the largest stable pair
with margin, and gives calm commands. Controller comparisons use instead the best of a documented sweep on their
impulse scenario, `controllers.tuning.SWEPT_BEST_PD` (k_d = 2: lower RMS, but the commands ride the noise at the
bound), so that PD is never detuned to lose.

The law itself is defined once, in controllers/pd_law.py (CasADi); this class evaluates it, and the C FMU
(fmus/c/pd_controller.c) runs its generated C.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexsat.core.params import SatelliteParams
from flexsat.core.casadi_c import callable_function

from .base import Controller
from .pd_law import GAIN_NAMES, pd_law


@dataclass
class PDGains:
    pzt_kp: float = 0.0            # [V/V]
    pzt_kd: float = 0.5            # [V/(V/s)]
    attitude_kp: float = 0.5       # [N m/rad]
    attitude_kd: float = 1.5       # [N m/(rad/s)]
    derivative_filter: float = 0.04  # [s]



class PDController(Controller):
    _state_attributes = ("_command", "_s_prev", "_s_rate", "_has_prev")

    def __init__(self, params: SatelliteParams, gains: PDGains | None = None, sample_time: float = 0.01):
        super().__init__(params, sample_time)
        self.gains = gains or PDGains()
        self._law = callable_function(pd_law(self.n_pzt), "the PD law")
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        self._command = np.zeros(self.n_pzt + 3)
        self._s_prev = np.zeros(self.n_pzt)
        self._s_rate = np.zeros(self.n_pzt)
        self._has_prev = 0.0

    def step(self, t: float, dt: float, y) -> np.ndarray:
        command, s_prev, s_rate = self._law(y, self._s_prev, self._s_rate, self._has_prev,
                                            [getattr(self.gains, n) for n in GAIN_NAMES],
                                            self.command_min, self.command_max, dt)
        self._command, self._s_prev, self._s_rate = (np.ravel(v) for v in (command, s_prev, s_rate))
        self._has_prev = 1.0
        return self._command
