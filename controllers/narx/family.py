"""Adaptation along a learnt model family: the NARX weights theta(alpha) estimated online by prediction error.

Design time (`fit_family`): the nominal NARX theta_0 is fine-tuned (multi-step Levenberg-Marquardt, as in
training.py's stage 2, started from theta_0) on records of the two plants at the bounds of the design
uncertainty set (e.g. beam stiffness x0.75 and x1.25: theta_-, theta_+). Started from the same weights, the
three networks stay aligned in weight space, and the quadratic through them,

    theta(alpha) = theta_0 + alpha (theta_+ - theta_-) / 2 + alpha^2 (theta_+ + theta_- - 2 theta_0) / 2,

    theta(-1) = theta_-,  theta(0) = theta_0,  theta(1) = theta_+,   alpha in [-1, 1],

is a one-parameter family of NARX models along the uncertainty direction (the weights, not the outputs, are
interpolated: one network, one rollout per prediction, as frozen).

Online (`FamilyAdapter`): over a sliding window of the last `window` pairs (y(k), S(k)) (growing from the
first `min_samples` pairs until it is full) the prediction error of the window's `horizon`-step segments
(started from measured lags, driven by the applied inputs; default one step),

    J(alpha) = mean over segments and steps of || z_y - z_hat(alpha) ||^2   (normalised outputs),

is evaluated every `update_interval` samples on a grid of `grid` values of alpha in [-1, 1] (the quadratic is
not trusted outside the set it was fitted on) and refined by a parabola through the best grid point and its
neighbours: alpha*. alpha jumps to alpha* only if the model in use explains the window markedly worse,

    J(alpha) > (1 + `margin`) J(alpha*),

and stays otherwise. The margin is needed because closed-loop data are biased against the model in the loop:
the inverse chooses S to cancel that model's predicted response, so its errors show up in the data more than any
other model's. Measured with the design model in the loop (docs/narx.md): on the nominal plant
J(0) / J(alpha*) = 1.02-1.21 over a 30 s run, on the stiffness x0.8 plant 3-7 (down to 1.15 in windows
dominated by an impulse response, when alpha holds). One-step errors are the least biased by the unmeasured disturbance, which they integrate
over one sample only. A single parameter along directions that the design data determined cannot drag the
input-output sensitivity away as the closed-loop updates of all weights did: closed-loop data only have to rank
plausible plants. The discriminator (nnd.disagreement) gates the updates (`gated`).

Cost: per sample O(window) buffer work; every update_interval samples `grid` batched rollouts of
(window - horizon) / stride segments x horizon steps and one discriminator evaluation
(bench/narx_adaptation.py measures it against the 10 ms sample).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .data import Dataset
from .lm import FlatParameters, LMSettings, train_lm
from .model import DTYPE, NARXModel
from .nnd import disagreement
from .window import PairWindow


@dataclass
class FamilySettings:
    window: int = 500               # samples in the sliding window [5 s at 0.01 s]
    min_samples: int = 200          # first update once this many pairs are in (the window grows until full)
    horizon: int = 1                # segment length of J [samples] (1: one-step errors)
    stride: int = 1                 # segment spacing [samples]
    update_interval: int = 50       # samples between alpha updates
    grid: int = 21                  # alpha values evaluated in [-1, 1]
    margin: float = 1.0             # J(alpha) must exceed (1 + margin) J(alpha*) for alpha to move
    threshold: float = 0.5          # discriminator probability above which alpha is updated
    check_horizon: int = 30         # H_c [samples] of the discriminator's residual
    gated: bool = True              # update only while the discriminator flags a mismatch

    def validate(self) -> None:
        if (not self.horizon + self.stride < self.min_samples <= self.window or self.horizon < 1
                or self.update_interval < 1):
            raise ValueError(f"family adaptation settings: horizon + stride < min_samples <= window, horizon and "
                             f"update_interval >= 1: {self}")
        if self.grid < 3 or self.margin < 0:
            raise ValueError(f"family adaptation settings: grid >= 3 and margin >= 0: {self}")


class ModelFamily:
    """theta(alpha) through (theta_-, theta_0, theta_+) at alpha = -1, 0, 1 (module docstring)."""

    def __init__(self, theta_minus, theta_0, theta_plus):
        self.theta_0 = torch.as_tensor(theta_0, dtype=DTYPE).clone()
        minus, plus = (torch.as_tensor(t, dtype=DTYPE) for t in (theta_minus, theta_plus))
        if not minus.shape == plus.shape == self.theta_0.shape:
            raise ValueError("model family: the three weight vectors must have the same length")
        self.slope = (plus - minus) / 2
        self.curvature = (plus + minus - 2 * self.theta_0) / 2

    def theta(self, alpha: float) -> torch.Tensor:
        return self.theta_0 + alpha * self.slope + alpha * alpha * self.curvature

    def as_tensors(self) -> dict:
        return {"minus": self.theta(-1.0), "zero": self.theta_0.clone(), "plus": self.theta(1.0)}

    @classmethod
    def from_tensors(cls, blob: dict) -> "ModelFamily":
        return cls(blob["minus"], blob["zero"], blob["plus"])


def fine_tune(model: NARXModel, record: Dataset, horizon: int = 60, epochs: int = 20,
              stride: int = 10) -> torch.Tensor:
    """The weight vector of a copy of `model` fine-tuned on `record` (multi-step LM, `horizon`-step segments
    `stride` apart, at most `epochs` epochs, the last 20 % of the record held out for early stopping); `model`
    is not changed."""
    work = copy.deepcopy(model)
    rollout = work.rollout(horizon)
    n_fit = int(0.8 * len(record))
    x, t = work.segment_pairs(record.slice(0, n_fit), horizon, stride)
    xv, tv = work.segment_pairs(record.slice(n_fit, len(record)), horizon, stride)
    train_lm(rollout, x, t, xv, tv, LMSettings(epochs=epochs), jacobian=rollout.value_and_jacobian)
    return FlatParameters(work.net).get()


def fit_family(model: NARXModel, lower: Dataset, upper: Dataset, horizon: int = 60, epochs: int = 20,
               stride: int = 10) -> ModelFamily:
    """Fine-tune copies of `model` on records of the lower and upper plant of the uncertainty set (`fine_tune`)
    and return the family."""
    return ModelFamily(fine_tune(model, lower, horizon, epochs, stride), FlatParameters(model.net).get(),
                       fine_tune(model, upper, horizon, epochs, stride))


class FamilyAdapter:
    """alpha estimated online and theta(alpha) written into the controller's model (mutated in place); the
    controller's `adapter` interface (observe_pair, probe, reset, get_state, set_state, updates, model)."""

    _state_attributes = ("alpha", "evidence", "probability", "updates", "moves")

    def __init__(self, model: NARXModel, family: ModelFamily, discriminator=None, feature_mean=None,
                 feature_std=None, settings: FamilySettings | None = None):
        self.model, self.family, self.disc = model, family, discriminator
        self.f_mean, self.f_std = feature_mean, feature_std
        self.settings = settings or FamilySettings()
        self.settings.validate()
        if self.settings.gated and discriminator is None:
            raise ValueError("family adaptation: a gated adapter needs the discriminator")
        self._flat = FlatParameters(model.net)
        if self._flat.get().shape != family.theta_0.shape:
            raise ValueError("family adaptation: the family's weights do not fit the model's network")
        self._rollout = model.rollout(self.settings.horizon)
        self.window = PairWindow(self.settings.window, model.n_y, model.n_s)
        self.reset()

    def reset(self) -> None:
        self.window.reset()
        self.alpha = 0.0
        self.evidence = 1.0               # J(alpha) / J(alpha*) at the last update
        self.moves = 0                    # updates that moved alpha
        self.probability = 0.0
        self.updates = 0
        self._flat.set(self.family.theta(0.0))

    def probe(self) -> np.ndarray:
        return np.zeros(self.model.n_s)

    def get_state(self) -> dict:
        state = copy.deepcopy({k: getattr(self, k) for k in self._state_attributes})
        state["window"] = self.window.get_state()
        return state

    def set_state(self, state: dict) -> None:
        state = copy.deepcopy(state)
        self.window.set_state(state.pop("window"))
        for k, v in state.items():
            setattr(self, k, v)
        self._flat.set(self.family.theta(self.alpha))

    def prediction_error(self, alpha: float, segments) -> float:
        """J(alpha) on the window's segments (x, t) (module docstring)."""
        x, t = segments
        self._flat.set(self.family.theta(alpha))
        with torch.no_grad():
            return float(((self._rollout(x) - t) ** 2).mean())

    def observe_pair(self, y: np.ndarray, s_previous: np.ndarray) -> bool:
        """Record y(t) and S(t-1) (the input that acted over [t-1, t)); True if alpha moved."""
        st, w = self.settings, self.window
        w.push(y, s_previous)
        if w.count < st.min_samples or w.since_update < st.update_interval:
            return False
        w.since_update = 0
        if st.gated:
            n = self.model.config.max_lag + st.check_horizon
            self.probability = disagreement(self.model, self.disc, self.f_mean, self.f_std, *w.recent(n))
            if self.probability <= st.threshold:
                return False
        return self.update()

    @staticmethod
    def refined_minimum(alphas: np.ndarray, errors: np.ndarray) -> float:
        """The minimiser of the parabola through the best grid point and its neighbours (the grid point itself at
        an end of the grid or without positive curvature)."""
        i = int(np.argmin(errors))
        if 0 < i < len(alphas) - 1:
            lo, mid, hi = errors[i - 1:i + 2]
            curvature = lo - 2 * mid + hi
            if curvature > 0:
                h = alphas[1] - alphas[0]
                return float(alphas[i] + 0.5 * h * (lo - hi) / curvature)
        return float(alphas[i])

    def update(self) -> bool:
        """Evaluate J over the window and move alpha if the evidence exceeds the margin (module docstring;
        rows up to the newest complete pair)."""
        st = self.settings
        y, s = self.window.complete()
        window = Dataset(np.arange(len(y)) * 1.0, s, y, y, np.zeros((len(y), 0)), [], [])
        segments = self.model.segment_pairs(window, st.horizon, st.stride)
        alphas = np.linspace(-1.0, 1.0, st.grid)
        errors = np.array([self.prediction_error(a, segments) for a in alphas])
        best = self.refined_minimum(alphas, errors)
        self.evidence = self.prediction_error(self.alpha, segments) / max(self.prediction_error(best, segments), 1e-300)
        moved = self.evidence > 1 + st.margin
        if moved:
            self.alpha = best
            self.moves += 1
        self._flat.set(self.family.theta(self.alpha))
        self.updates += 1
        return moved


def load_family(path) -> ModelFamily | None:
    """The model family stored in an NND file (nnd.save_discriminator's `family`), None if it has none."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such discriminator file")
    blob = torch.load(path, weights_only=True)
    return ModelFamily.from_tensors(blob["family"]) if "family" in blob else None
