"""The NARX-NND's family adaptation as the plant identifier of the adaptive NMPC (controllers/adaptive_nmpc.py):
the combined NMPC and deep learning of the paper's abstract, with the network naming the plant and the NMPC acting.

The family adaptation (family.py `FamilyAdapter`: the prediction error of the NARX along the design's model
family theta(alpha), gated by the discriminator, alpha moved only on clear evidence) runs on the PZT sensor
voltages y_s(t) and the PZT voltages S(t-1) that acted over the last sample, whatever controller applied them. The
family's members were fine-tuned on the plants of beam stiffness k_lower (alpha = -1), 1 (alpha = 0) and k_upper
(alpha = 1) (design.DesignSettings.mismatch_stiffness), so alpha reads as the stiffness

    k(alpha) = 1 + alpha (1 - k_lower)  (alpha < 0),    1 + alpha (k_upper - 1)  (alpha >= 0),

and the candidate in force is the one nearest to k(alpha). Measured against the likelihood identifier in
docs/narx.md ("An adaptation that earns its name").
"""
from __future__ import annotations

import numpy as np

from .design import DesignSettings
from .family import FamilyAdapter, load_family
from .model import NARXModel
from .nnd import load_discriminator


class NARXFamilyIdentifier:
    """The candidate nearest to the stiffness the family adaptation identifies (module docstring); the adaptive
    NMPC's identifier interface (choose, reset, get_state, set_state)."""

    def __init__(self, adapter: FamilyAdapter, factors: list[float], bounds: tuple[float, float] | None = None):
        self.adapter = adapter
        self.factors = np.asarray(factors, float)
        self.bounds = tuple(bounds or DesignSettings().mismatch_stiffness)

    @classmethod
    def factory(cls, model_file, nnd_file, bounds: tuple[float, float] | None = None):
        """`factors -> NARXFamilyIdentifier` on the design files of the NARX-NND (design.py: the trained model and
        the discriminator file holding the family), for AdaptiveNMPC(..., identifier=...)."""
        def make(factors: list[float]) -> NARXFamilyIdentifier:
            model = NARXModel.load(model_file)
            family = load_family(nnd_file)
            if family is None:
                raise ValueError(f"{nnd_file}: holds no model family (a design older than the family adaptation)")
            disc, mean, std, _ = load_discriminator(nnd_file)
            return cls(FamilyAdapter(model, family, disc, mean, std), factors, bounds)
        return make

    @property
    def stiffness(self) -> float:
        """k(alpha) of the module docstring."""
        lower, upper = self.bounds
        alpha = self.adapter.alpha
        return 1.0 + alpha * ((1.0 - lower) if alpha < 0 else (upper - 1.0))

    def choose(self, t: float, y, command: np.ndarray, active: int) -> int:
        """The candidate nearest to k(alpha) after the PZT sensors of y (the first n_y measurements) and the PZT
        voltages of `command` (its first n_s entries) enter the family adaptation's window."""
        model = self.adapter.model
        self.adapter.observe_pair(np.asarray(y, float)[:model.n_y], np.asarray(command)[:model.n_s])
        return int(np.argmin(np.abs(self.factors - self.stiffness)))

    def reset(self) -> None:
        self.adapter.reset()

    def get_state(self) -> dict:
        return self.adapter.get_state()

    def set_state(self, state: dict) -> None:
        self.adapter.set_state(state)
