"""Online adaptation of the NARX output layer by recursive least squares, gated by the discriminator.

The network is z_y(t) = W_o a(t) + b_o with a(t) = act(W_h phi(t-1) + b_h) (model.py), phi(t-1) the normalised
regressors of target y(t) (y(t-1), ..., y(t-dy), S(t-1), ..., S(t-ds)). With the hidden layer frozen, the
one-step prediction is linear in Theta = [W_o b_o]^T ((hidden + 1) x n_y), so each new pair (y(t), S(t-1))
gives one sample of an exact linear least-squares problem,

    regressor r(t) = [a(t), 1],   target z_y(t),

solved recursively (rls.RecursiveLeastSquares, forgetting lambda, prior at the offline weights). The adapted
Theta is written into the network's output layer after every update, so the inverse (inverse.py) predicts with
it from the next sample on; the forward pass and its structure are unchanged (only W_o, b_o move).

Gate: every `check_interval` samples the discriminator (nnd.disagreement) judges the last m + H_c pairs; RLS
updates run only while p > `threshold` (`gated` false: always). Cost per sample: one hidden-layer evaluation
and one RLS step on 11 x 11 (measured in bench/narx_adaptation.py), plus the discriminator's free run every
`check_interval` samples.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch

from .model import NARXModel
from .nnd import disagreement
from .rls import RecursiveLeastSquares
from .window import PairWindow


@dataclass
class OutputRLSSettings:
    forgetting: float = 0.999       # lambda (memory ~ 1 / (1 - lambda) samples)
    delta: float = 1.0              # prior weight on the offline output layer (P_0 = I / delta)
    max_trace: float = 10.0         # bound on trace(P) (wind-up guard)
    gated: bool = True              # update only while the discriminator flags a mismatch
    threshold: float = 0.5          # p above which the gate is open
    check_horizon: int = 30         # H_c [samples] of the discriminator's residual
    check_interval: int = 10        # samples between discriminator evaluations

    def validate(self) -> None:
        if not 0 < self.forgetting <= 1 or not self.delta > 0 or self.check_horizon < 2 or self.check_interval < 1:
            raise ValueError(f"output-layer RLS settings: forgetting in (0, 1], delta > 0, check_horizon >= 2, "
                             f"check_interval >= 1: {self}")


class OutputLayerRLS:
    """The adapter of one NARX model's output layer (mutated in place); the controller's `adapter` interface
    (observe_pair, probe, reset, get_state, set_state, updates, model)."""

    _state_attributes = ("probability", "updates")

    def __init__(self, model: NARXModel, discriminator=None, feature_mean=None, feature_std=None,
                 settings: OutputRLSSettings | None = None):
        self.model, self.disc = model, discriminator
        self.f_mean, self.f_std = feature_mean, feature_std
        self.settings = settings or OutputRLSSettings()
        self.settings.validate()
        if self.settings.gated and discriminator is None:
            raise ValueError("output-layer RLS: a gated adapter needs the discriminator")
        self._theta0 = self._theta()
        m = model.config.max_lag
        self.window = PairWindow(m + self.settings.check_horizon + 1, model.n_y, model.n_s)
        self.reset()

    def _theta(self) -> np.ndarray:
        out = self.model.net.out
        return np.vstack([out.weight.detach().numpy().T, out.bias.detach().numpy()[None]])

    def _write(self, theta: np.ndarray) -> None:
        out = self.model.net.out
        with torch.no_grad():
            out.weight.copy_(torch.as_tensor(theta[:-1].T))
            out.bias.copy_(torch.as_tensor(theta[-1]))

    def reset(self) -> None:
        st = self.settings
        self.window.reset()
        self.probability = 0.0
        self.updates = 0
        self.rls = RecursiveLeastSquares(self._theta0, st.delta, st.forgetting, st.max_trace)
        self._write(self._theta0)

    def probe(self) -> np.ndarray:
        return np.zeros(self.model.n_s)

    def get_state(self) -> dict:
        state = copy.deepcopy({k: getattr(self, k) for k in self._state_attributes})
        state["rls"] = self.rls.get_state()
        state["window"] = self.window.get_state()
        return state

    def set_state(self, state: dict) -> None:
        state = copy.deepcopy(state)
        self.rls.set_state(state.pop("rls"))
        self.window.set_state(state.pop("window"))
        for k, v in state.items():
            setattr(self, k, v)
        self._write(self.rls.theta)

    def features(self, phi: np.ndarray) -> np.ndarray:
        """r = [act(W_h phi + b_h), 1] for normalised regressors phi (n_in,)."""
        net = self.model.net
        with torch.no_grad():
            a = net.act(net.hidden(torch.as_tensor(phi, dtype=self.model.net.out.weight.dtype)))
        return np.append(a.numpy(), 1.0)

    def observe_pair(self, y: np.ndarray, s_previous: np.ndarray) -> bool:
        """Record y(t) and S(t-1) (the input that acted over [t-1, t)); True if the output layer was updated."""
        st, c, norm, w = self.settings, self.model.config, self.model.norm, self.window
        w.push(y, s_previous)
        m = c.max_lag
        if w.count <= m:
            return False
        if st.gated and w.count >= m + st.check_horizon and w.count % st.check_interval == 0:
            self.probability = disagreement(self.model, self.disc, self.f_mean, self.f_std,
                                            *w.recent(m + st.check_horizon))
        if st.gated and self.probability <= st.threshold:
            return False
        zy, zs = norm.y(w.y), norm.s(w.s)
        phi = np.concatenate([zy[-2 - j] for j in range(c.output_lags)] + [zs[-2 - j] for j in range(c.input_lags)])
        self.rls.update(self.features(phi), zy[-1])
        self._write(self.rls.theta)
        self.updates += 1
        return True
