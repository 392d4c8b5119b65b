"""Positive position feedback (PPF, Fanson and Caughey, J. Guidance 13(4), 1990) on each collocated PZT patch.

Each patch j feeds its own sensor voltage s_j [V] through one second-order low-pass filter per target mode i
and applies the sum, with a positive sign, as its voltage:

    d2xi_ij/dt2 + 2 zeta_f w_i dxi_ij/dt + w_i^2 xi_ij = w_i^2 s_j,       V_j = sat( sum_i g_ij xi_ij )   [V]

(positive actuator voltage gives positive sensor voltage, plant/pzt.py, so positive feedback of the filtered
position is PPF's sign). Near w_i the filter lags by 90 deg: it feeds back the modal rate and damps mode i; far
above it rolls off at -40 dB/decade, so the higher modes, the sample-and-hold lag and the sensor noise are left
alone; far below it adds a static positive gain, which softens the structure.

Tuning rule (`ppf_design`, every number from the design model, none hard-coded):
- target frequencies w_i: the design model's lowest `n_target` (2) free-floating natural frequencies (with two
  beams on the hub: the symmetric and the antisymmetric first bending modes, the modes that carry the tip
  deflection), read from the ROM's eigen-analysis (CoupledROM.natural_frequencies);
- filter damping zeta_f (0.5 by default; Fanson and Caughey's filters are broadband, zeta_f 0.1-0.5);
- gains from the PPF stability condition. With the static collocated gain G_jj(0) of patch j (the design model's
  static sensor response per volt, kept modes S K^-1 B plus the residual flexibility D_r), the closed loop of a
  collocated pair is stable if and only if its static loop gain stays below one (Fanson and Caughey):

      G_jj(0) sum_i g_ij < 1,        so we take    g_ij = kappa / (n_target G_jj(0))

  with the margin kappa (0.5 by default: half the static loop gain that would destabilise the pair). The patches
  of one beam do not couple statically (the ROM's static sensor matrix is diagonal), so the condition holds for
  the MIMO loop too.

Discretisation: each filter is the bilinear (Tustin) transform with prewarping at its own w_i,
s = c (1 - z^-1) / (1 + z^-1), c = w_i / tan(w_i dt / 2), so the discrete filter has exactly the continuous
filter's gain and phase (-90 deg, gain 1 / (2 zeta_f)) at w_i (tests/test_baselines.py checks it on the running
controller against the ROM's frequencies):

    H_i(z) = w_i^2 (1 + z^-1)^2 / (a0 + a1 z^-1 + a2 z^-2),
    a0 = c^2 + 2 zeta_f w_i c + w_i^2,  a1 = 2 (w_i^2 - c^2),  a2 = c^2 - 2 zeta_f w_i c + w_i^2

in direct form II transposed. The filters are a discrete design at the sample time: a fixed-step block.
Wheel torques: the attitude PD of controllers/pd.py (PZT gains zero), as for the NARX controller.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from flexsat.core.params import SatelliteParams
from flexsat.plant.rom import CoupledROM

from .base import Controller
from .pd import PDController, PDGains
from .tuning import SWEPT_BEST_PD


@dataclass
class PPFSettings:
    n_target: int = 2               # target modes: the design model's lowest free-floating modes
    filter_damping: float = 0.5     # zeta_f
    gain_margin: float = 0.5        # kappa: the static loop gain of each collocated pair (< 1 for stability)
    attitude: PDGains = field(default_factory=lambda: PDGains(0.0, 0.0, SWEPT_BEST_PD.attitude_kp,
                                                              SWEPT_BEST_PD.attitude_kd))


@dataclass(frozen=True)
class PPFDesign:
    """The tuned filters: target frequencies w_i [rad/s] (n_target,), damping zeta_f, gains g_ij [V/V]
    (n_target, n_pzt) and each patch's static collocated gain G_jj(0) [V/V] (n_pzt,)."""
    omega: np.ndarray
    damping: float
    gains: np.ndarray
    static_gain: np.ndarray

    @property
    def frequencies_hz(self) -> np.ndarray:
        return self.omega / (2 * np.pi)


def static_collocated_gain(rom: CoupledROM) -> np.ndarray:
    """G_jj(0) [V/V] of each patch: the static sensor response to its own voltage, kept modes S K^-1 B plus the
    residual flexibility D_r of the truncated ones (together the exact static response of plant/pzt.py)."""
    static = rom.sensor_matrix @ (rom.pzt_modal_force / rom.modal_omega[:, None] ** 2) + rom.sensor_feedthrough
    return np.diag(static).copy()


def ppf_design(rom: CoupledROM, settings: PPFSettings | None = None) -> PPFDesign:
    """The tuning rule of the module docstring applied to design model `rom`."""
    s = settings or PPFSettings()
    if not (s.n_target >= 1 and s.filter_damping > 0 and 0 < s.gain_margin < 1):
        raise ValueError(f"PPFSettings: need n_target >= 1, filter_damping > 0 and 0 < gain_margin < 1, got "
                         f"{s.n_target}, {s.filter_damping}, {s.gain_margin}")
    freqs = rom.natural_frequencies()
    if len(freqs) < s.n_target:
        raise ValueError(f"PPFSettings.n_target = {s.n_target}: the design model has {len(freqs)} elastic modes")
    g0 = static_collocated_gain(rom)
    if np.any(g0 <= 0):
        raise ValueError(f"PPF needs a positive static collocated gain on every patch, got {g0} V/V")
    gains = np.tile(s.gain_margin / (s.n_target * g0), (s.n_target, 1))
    return PPFDesign(2 * np.pi * np.asarray(freqs[:s.n_target]), s.filter_damping, gains, g0)


class PPFController(Controller):
    """PPF on every patch (module docstring), designed on `design_model` (default: the coupled ROM of params)."""

    fixed_step = True

    def __init__(self, params: SatelliteParams, settings: PPFSettings | None = None, sample_time: float = 0.01,
                 design_model: CoupledROM | None = None):
        super().__init__(params, sample_time)
        self.settings = s = settings or PPFSettings()
        self.design = d = ppf_design(design_model or CoupledROM(params), s)
        w, zeta = d.omega[:, None], d.damping
        c = w / np.tan(w * sample_time / 2)
        a0 = c**2 + 2 * zeta * w * c + w**2
        self._b = w**2 * np.array([1.0, 2.0, 1.0])[:, None, None] / a0          # (3, n_target, 1)
        self._a = np.array([2 * (w**2 - c**2), c**2 - 2 * zeta * w * c + w**2]) / a0   # a1, a2 (2, n_target, 1)
        self.attitude = PDController(params, s.attitude, sample_time)
        self.reset()

    def reset(self, seed: int | None = None) -> None:
        shape = self.design.gains.shape
        self._command = np.zeros(self.n_pzt + 3)
        self._w1, self._w2 = np.zeros(shape), np.zeros(shape)     # direct form II transposed delays
        self.attitude.reset(seed)

    def get_state(self) -> dict:
        return {"_command": self._command.copy(), "_w1": self._w1.copy(), "_w2": self._w2.copy(),
                "attitude": self.attitude.get_state()}

    def set_state(self, state: dict) -> None:
        self._command, self._w1, self._w2 = (np.array(state[k]) for k in ("_command", "_w1", "_w2"))
        self.attitude.set_state(state["attitude"])

    def filter_outputs(self, s) -> np.ndarray:
        """Advance every filter by one sample with sensor voltages s (n_pzt,); returns xi (n_target, n_pzt)."""
        b, a = self._b, self._a
        xi = b[0] * s + self._w1
        self._w1 = b[1] * s - a[0] * xi + self._w2
        self._w2 = b[2] * s - a[1] * xi
        return xi

    def step(self, t: float, dt: float, y) -> np.ndarray:
        if abs(dt - self.sample_time) > 1e-9 * self.sample_time:
            raise ValueError(f"PPFController.step: dt = {dt!r} s, but its filters are discretised at the sample "
                             f"time {self.sample_time} s (a fixed-step block)")
        s, _, _ = self.split_measurements(y)
        voltages = np.sum(self.design.gains * self.filter_outputs(s), axis=0)
        torque = self.attitude.step(t, dt, y)[self.n_pzt:]
        self._command = self.saturate(np.concatenate([voltages, torque]))
        return self._command
