"""The neural-network discriminator (NND) and the online adaptation of the NARX weights it drives.

The paper (section IV.B) names an NND that "continuously refines the NARX model's connection weights by
discriminating between input-output pairs obtained in real time" and gives no mechanism. Ours:

1. Consistency residual. Every `check_interval` samples, the NARX network is run in free-run mode over the
   last `check_horizon` H_c samples, started from the measured outputs before them and driven by the applied
   inputs; r = y_measured - y_free (H_c, n_y), normalised by the model's output scale.
2. Features f = [log10 mean_k r_ik^2 (n_y), log10 mean_k z_ik^2 (n_y)]: residual energy per channel and the
   energy of the normalised measured signal itself (so that a residual is judged against the excitation).
3. Discriminator D: f -> p = sigmoid(MLP(f)) (one hidden layer, tanh), the probability that the recent
   pairs disagree with the model. Trained offline (`train_discriminator`, Levenberg-Marquardt on the squared
   error of p, lm.py): label 0 on windows of a nominal record (not the NARX training split), label 1 on
   windows of records of perturbed plants (`mismatch_records`: the design-time uncertainty set, e.g. beam
   stiffness x0.85 / x1.15; tests check other perturbations than those it was trained on).
4. Update. When p > `threshold` and at least `update_interval` samples passed since the last update, one
   Levenberg-Marquardt epoch of the NARX weights on the sliding window of the last `window` samples, with the
   multi-step (rollout, `update_horizon`) loss used in training plus a ridge ||theta - theta_0||^2 to the
   offline weights (`ridge`: a Gaussian prior, so that a short window cannot drag the model far). The
   discriminator weights the step through the damping: mu_eff = mu / p (a confident discriminator takes
   larger steps); mu follows the LM rule between updates. Of the window's segments the newest quarter is
   held out: the step is kept only if it lowers the multi-step error there too.

Cost per sample: O(1) buffer work; every `check_interval` samples one free run of H_c steps and one
discriminator evaluation; at most every `update_interval` samples one LM epoch on
n_seg = (window - update_horizon) / update_stride segments: O(n_seg H n_y P^2 + P^3) (bench/narx_training.py
measures mean and worst-case step time).
"""
from __future__ import annotations

import copy
import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from .data import Dataset
from .lm import FlatParameters, LMSettings, train_lm
from .model import DTYPE, NARXModel
from .window import PairWindow


@dataclass
class NNDSettings:
    window: int = 1000              # samples kept for updates
    check_horizon: int = 30         # H_c [samples]
    check_interval: int = 10        # samples between discriminator evaluations
    update_interval: int = 50       # minimum samples between weight updates
    update_horizon: int = 20        # rollout horizon of the update loss [samples]
    update_stride: int = 10         # segment spacing in the window [samples]
    mu: float = 1e-2                # initial LM damping of the online updates
    threshold: float = 0.5          # p above which an update is triggered
    hidden: int = 8                 # discriminator neurons
    ridge: float = 300.0            # weight of ||theta - theta_0||^2 in the update loss
    dither: float = 0.0             # probing amplitude [V] added to the commands while p > threshold
    dither_hold: int = 10           # samples each random dither level is held
    seed: int = 0                   # dither generator

    def validate(self) -> None:
        if self.window <= self.update_horizon + 1 or self.check_horizon < 2:
            raise ValueError(f"NND settings: window must exceed update_horizon + 1 and check_horizon >= 2: {self}")


def residual_features(model: NARXModel, y: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Features of the last len(y) - m samples (m = max lag): free-run residual and signal energy, log10."""
    m = model.config.max_lag
    free = model.free_run(y[:m], s)
    zr = (y[m:] - free) / model.norm.y_std
    zy = model.norm.y(y[m:])
    return np.concatenate([np.log10(np.mean(zr**2, axis=0) + 1e-12), np.log10(np.mean(zy**2, axis=0) + 1e-12)])


def disagreement(model: NARXModel, discriminator, feature_mean, feature_std, y: np.ndarray, s: np.ndarray) -> float:
    """The discriminator's probability p that the pairs (y, s) (the last m + H_c samples) disagree with `model`."""
    f = residual_features(model, y, s)
    with torch.no_grad():
        return float(discriminator(torch.as_tensor((f - feature_mean) / feature_std, dtype=DTYPE)))


class Discriminator(torch.nn.Module):
    def __init__(self, n_features: int, hidden: int):
        super().__init__()
        self.hidden = torch.nn.Linear(n_features, hidden, dtype=DTYPE)
        self.out = torch.nn.Linear(hidden, 1, dtype=DTYPE)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.out(torch.tanh(self.hidden(f))))


def _windows(model: NARXModel, data: Dataset, horizon: int, stride: int) -> np.ndarray:
    m = model.config.max_lag
    rows = [residual_features(model, data.outputs[a:a + m + horizon], data.inputs[a:a + m + horizon])
            for a in range(0, len(data) - m - horizon, stride)]
    return np.array(rows)


def train_discriminator(model: NARXModel, nominal: Dataset | list[Dataset], mismatch_records: list[Dataset],
                        settings: NNDSettings | None = None, seed: int = 0):
    """(discriminator, feature mean, feature std, training accuracy) from records of the nominal plant
    (label 0; one or a list, e.g. open-loop excitation and closed-loop operation) and records of perturbed
    plants (label 1); the classes are weighted equally."""
    s = settings or NNDSettings()
    if not mismatch_records:
        raise ValueError("train_discriminator: at least one record of a perturbed plant is needed")
    stride = max(1, s.check_horizon // 2)
    nominal = [nominal] if isinstance(nominal, Dataset) else list(nominal)
    good = np.vstack([_windows(model, r, s.check_horizon, stride) for r in nominal])
    bad = np.vstack([_windows(model, r, s.check_horizon, stride) for r in mismatch_records])
    f = np.vstack([good, bad])
    labels = np.concatenate([np.zeros(len(good)), np.ones(len(bad))])
    weights = np.concatenate([np.full(len(good), len(bad) / len(good)), np.ones(len(bad))])
    mean, std = f.mean(0), f.std(0) + 1e-9
    torch.manual_seed(seed)
    net = Discriminator(f.shape[1], s.hidden)
    x = torch.as_tensor((f - mean) / std, dtype=DTYPE)
    t = torch.as_tensor(labels[:, None], dtype=DTYPE)
    train_lm(net, x, t, settings=LMSettings(epochs=100), weights=weights)
    with torch.no_grad():
        p = net(x)[:, 0].numpy()
    accuracy = float(np.mean((p > 0.5) == (labels > 0.5)))
    return net, mean, std, accuracy


def save_discriminator(path, discriminator: Discriminator, feature_mean, feature_std,
                       settings: NNDSettings, family: dict | None = None) -> Path:
    """The discriminator, its feature normalisation and the NND settings in one file (torch.save); `family`:
    the weight vectors of the adaptation's model family (family.ModelFamily.as_tensors; read by
    family.load_family)."""
    path = Path(path)
    blob = {"format": "flexsat-nnd-1", "state_dict": discriminator.state_dict(),
            "mean": torch.as_tensor(feature_mean), "std": torch.as_tensor(feature_std),
            "settings": json.dumps(dataclasses.asdict(settings))}
    if family is not None:
        blob["family"] = family
    torch.save(blob, path)
    return path


def load_discriminator(path):
    """(discriminator, feature mean, feature std, NNDSettings) from `save_discriminator`'s file."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such discriminator file")
    blob = torch.load(path, weights_only=True)
    if blob.get("format") != "flexsat-nnd-1":
        raise ValueError(f"{path}: not a flexsat NND file")
    settings = NNDSettings(**json.loads(blob["settings"]))
    mean, std = blob["mean"].numpy(), blob["std"].numpy()
    net = Discriminator(len(mean), settings.hidden)
    net.load_state_dict(blob["state_dict"])
    return net, mean, std, settings


class OnlineAdapter:
    """Sliding window, discriminator and the LM updates of one NARX model (mutated in place)."""

    _state_attributes = ("mu", "probability", "updates", "weights", "_rng", "_dither")

    def __init__(self, model: NARXModel, discriminator: Discriminator, feature_mean, feature_std,
                 settings: NNDSettings | None = None):
        self.model, self.disc = model, discriminator
        self.f_mean, self.f_std = np.asarray(feature_mean), np.asarray(feature_std)
        self.settings = settings or NNDSettings()
        self.settings.validate()
        self._rollout = model.rollout(self.settings.update_horizon)
        self._anchor = FlatParameters(model.net).get().clone()
        self.window = PairWindow(self.settings.window, model.n_y, model.n_s)
        self.reset()

    def reset(self) -> None:
        self.window.reset()
        self.mu = self.settings.mu
        self.probability = 0.0
        self.updates = 0
        self._rng = np.random.default_rng(self.settings.seed)
        self._dither = np.zeros(self.model.n_s)

    def probe(self) -> np.ndarray:
        """Dither [V] to add to the next command: uniform levels in +-dither, held `dither_hold` samples,
        only while the discriminator flags a mismatch (persistent excitation for closed-loop updates)."""
        st = self.settings
        if st.dither <= 0 or self.probability <= st.threshold:
            return np.zeros(self.model.n_s)
        if self.window.count % st.dither_hold == 0:
            self._dither = self._rng.uniform(-st.dither, st.dither, self.model.n_s)
        return self._dither

    @property
    def weights(self) -> dict:
        return {k: v.detach().clone() for k, v in self.model.net.state_dict().items()}

    def get_state(self) -> dict:
        state = copy.deepcopy({k: getattr(self, k) for k in self._state_attributes})
        state["window"] = self.window.get_state()
        return state

    def set_state(self, state: dict) -> None:
        state = copy.deepcopy(state)
        self.model.net.load_state_dict(state.pop("weights"))
        self.window.set_state(state.pop("window"))
        for k, v in state.items():
            setattr(self, k, v)

    def observe_pair(self, y: np.ndarray, s_previous: np.ndarray) -> bool:
        """Record y(t) and S(t-1), the input that acted over [t-1, t); True if the weights were updated.

        Window row k holds (y(k), S(k)); the newest row's S is still unknown (zero) and never used.
        """
        st, w = self.settings, self.window
        w.push(y, s_previous)
        m = self.model.config.max_lag
        if w.count < m + st.check_horizon or w.count % st.check_interval:
            return False
        self.probability = disagreement(self.model, self.disc, self.f_mean, self.f_std, *w.recent(m + st.check_horizon))
        if self.probability <= st.threshold or w.since_update < st.update_interval or not w.full:
            return False
        return self.update()

    def update(self) -> bool:
        """One LM epoch on the window (multi-step loss + ridge to theta_0, damping mu / p); True if kept."""
        st = self.settings
        w = self.window
        window = Dataset(np.arange(w.rows) * 1.0, w.s, w.y, w.y, np.zeros((w.rows, 0)), [], [])
        x, t = self.model.segment_pairs(window, st.update_horizon, st.update_stride)
        n_fit = max(1, int(0.75 * len(x)))
        held_x, held_t = x[n_fit:], t[n_fit:]
        before = self.weights
        with torch.no_grad():
            held_before = float(((self._rollout(held_x) - held_t) ** 2).mean())
        p = max(self.probability, 1e-3)
        hist = train_lm(self._rollout, x[:n_fit], t[:n_fit], settings=LMSettings(mu=self.mu / p, epochs=1),
                        jacobian=self._rollout.value_and_jacobian, anchor=self._anchor, ridge=st.ridge)
        self.mu = min(max(hist.final_mu * p, 1e-8), 1e6)
        w.since_update = 0
        with torch.no_grad():
            held_after = float(((self._rollout(held_x) - held_t) ** 2).mean())
        accepted = hist.stop_reason != "mu_max" and held_after < held_before
        if accepted:
            self.updates += 1
        else:
            self.model.net.load_state_dict(before)
        return accepted
