"""The NARX network (paper Eq. 33) in torch, its normalisation, predictions and model file.

    y(t+1) = h( y(t), ..., y(t-dy+1), S(t), ..., S(t-ds+1) )

y: the PZT sensor voltages [V] (all sensors), S: the PZT voltages [V]. dy = `output_lags`, ds = `input_lags`
(the paper's "feedback delays 1-2, input delays 1-2" are dy = ds = 2 here: MATLAB narxnet(1:2, 1:2) predicts
y(t) from y(t-1), y(t-2), u(t-1), u(t-2)). The default is dy = 2, ds = 3: the PZT sensors carry a static
feedthrough of the held voltages (plant/rom.py, sensor_feedthrough D), y(k) = C x(k) + D S(k-1), so the modal
state behind y(k), y(k-1) is determined only together with S(k-1) and S(k-2), and
y(k+1) = C (A x(k) + B S(k)) + D S(k) needs S(k), S(k-1), S(k-2) (docs/narx.md, measured). h is one hidden layer (paper: 10 neurons, ReLU) and a linear output,
working on normalised signals: z_y = (y - mean_y) / std_y, z_S = (S - mean_S) / std_S (statistics of the
training split, stored with the model).

Predictions:
    one-step (series-parallel): the lags are measured outputs;
    free run (parallel, closed-loop simulation): the lags are the model's own past predictions.
"""
from __future__ import annotations

import dataclasses
import json
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.func import jacrev, vmap

from flexsat.core import metrics

from .data import Dataset, lagged
from .lm import FlatParameters

DTYPE = torch.float64


@dataclass
class NARXConfig:
    output_lags: int = 2
    input_lags: int = 3               # the paper's 2 plus one for the sensors' feedthrough (module docstring)
    hidden: int = 10
    activation: str = "relu"          # "relu" (paper) or "tanh" (MATLAB's default)
    seed: int = 0                     # weight initialisation
    output_names: list[str] = field(default_factory=list)
    input_names: list[str] = field(default_factory=list)

    def validate(self) -> None:
        for name in ("output_lags", "input_lags", "hidden"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"NARX config: {name} must be >= 1, got {getattr(self, name)}")
        if self.activation not in ("relu", "tanh"):
            raise ValueError(f"NARX config: activation must be 'relu' or 'tanh', got {self.activation!r}")

    @property
    def max_lag(self) -> int:
        return max(self.output_lags, self.input_lags)


@dataclass
class Normalizer:
    y_mean: np.ndarray
    y_std: np.ndarray
    s_mean: np.ndarray
    s_std: np.ndarray

    @classmethod
    def fit(cls, data: Dataset) -> "Normalizer":
        def std(a):
            s = a.std(axis=0)
            return np.where(s > 0, s, 1.0)
        return cls(data.outputs.mean(0), std(data.outputs), data.inputs.mean(0), std(data.inputs))

    def y(self, y):
        return (np.asarray(y) - self.y_mean) / self.y_std

    def s(self, s):
        return (np.asarray(s) - self.s_mean) / self.s_std

    def y_inverse(self, z):
        return np.asarray(z) * self.y_std + self.y_mean


class NARXNet(torch.nn.Module):
    """phi (normalised regressors) -> z_y(t+1): Linear -> activation -> Linear."""

    def __init__(self, n_in: int, hidden: int, n_out: int, activation: str = "relu"):
        super().__init__()
        self.hidden = torch.nn.Linear(n_in, hidden, dtype=DTYPE)
        self.out = torch.nn.Linear(hidden, n_out, dtype=DTYPE)
        self.act = torch.relu if activation == "relu" else torch.tanh

    def forward(self, phi: torch.Tensor) -> torch.Tensor:
        return self.out(self.act(self.hidden(phi)))


class Rollout(torch.nn.Module):
    """The network run in parallel (free-run) mode over `horizon` steps, as one module for multi-step training.

    Input row (B, dy n_y + (H + ds - 1) n_s): the normalised outputs [z_y(k), ..., z_y(k-dy+1)] and inputs
    [z_S(k-ds+1), ..., z_S(k+H-1)] (chronological); output row (B, H n_y): [z_y(k+1), ..., z_y(k+H)], each
    step fed back as the newest output lag. Its parameters are the wrapped network's.
    """

    def __init__(self, net: NARXNet, output_lags: int, input_lags: int, n_y: int, n_s: int, horizon: int):
        super().__init__()
        self.net, self.dy, self.ds, self.n_y, self.n_s, self.horizon = net, output_lags, input_lags, n_y, n_s, horizon

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b = x.shape[0]
        y = list(x[:, : self.dy * self.n_y].reshape(b, self.dy, self.n_y).unbind(1))   # newest first
        s = x[:, self.dy * self.n_y:].reshape(b, self.horizon + self.ds - 1, self.n_s)
        out = []
        for h in range(self.horizon):
            u = [s[:, h + self.ds - 1 - j] for j in range(self.ds)]                       # newest first
            z = self.net(torch.cat(y + u, dim=1))
            out.append(z)
            y = [z] + y[:-1]
        return torch.cat(out, dim=1)

    def value_and_jacobian(self, theta: torch.Tensor, x: torch.Tensor):
        """(outputs (B, H n_y), J (B, H n_y, P)) by forward sensitivity propagation (dynamic backpropagation):

            dz(k+1)/dtheta = df/dtheta + sum_j df/dz(k-j) dz(k-j)/dtheta,

        with the local derivatives df/dtheta, df/dphi of the network from torch.func (vmap of jacrev) and
        dz/dtheta = 0 for the measured initial lags. theta: the wrapped network's flat parameters.
        Exact (checked against torch.func on the whole rollout in tests) and ~10x faster than it here.
        """
        flat = FlatParameters(self.net)

        def single(th, phi):
            return flat.output(th, phi.unsqueeze(0)).squeeze(0)

        local = vmap(jacrev(single, argnums=(0, 1)), in_dims=(None, 0))
        b, P, ny = x.shape[0], theta.numel(), self.n_y
        y = list(x[:, : self.dy * ny].reshape(b, self.dy, ny).unbind(1))
        s = x[:, self.dy * ny:].reshape(b, self.horizon + self.ds - 1, self.n_s)
        sens = [torch.zeros(b, ny, P, dtype=x.dtype)] * self.dy
        outs, jacs = [], []
        for h in range(self.horizon):
            phi = torch.cat(y + [s[:, h + self.ds - 1 - j] for j in range(self.ds)], dim=1)
            d_theta, d_phi = local(theta, phi)
            with torch.no_grad():
                z = flat.output(theta, phi)
                dz = d_theta + sum(torch.bmm(d_phi[:, :, j * ny:(j + 1) * ny], sens[j]) for j in range(self.dy))
            outs.append(z)
            jacs.append(dz)
            y, sens = [z] + y[:-1], [dz] + sens[:-1]
        return torch.cat(outs, dim=1), torch.cat(jacs, dim=1)


class NARXModel:
    """A NARX network with its configuration, normalisation and training history."""

    def __init__(self, config: NARXConfig, normalizer: Normalizer, net: NARXNet | None = None,
                 history: dict | None = None):
        config.validate()
        self.config, self.norm = config, normalizer
        self.n_y, self.n_s = len(normalizer.y_mean), len(normalizer.s_mean)
        if net is None:
            torch.manual_seed(config.seed)
            net = NARXNet(self.n_in, config.hidden, self.n_y, config.activation)
        self.net = net
        self.history = history or {}

    @property
    def n_in(self) -> int:
        return self.config.output_lags * self.n_y + self.config.input_lags * self.n_s

    # --- regressors ------------------------------------------------------------------------------------------
    def training_pairs(self, data: Dataset) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalised series-parallel regressors and targets of a record."""
        c = self.config
        phi, target = lagged(self.norm.y(data.outputs), self.norm.s(data.inputs), c.output_lags, c.input_lags)
        return torch.as_tensor(phi, dtype=DTYPE), torch.as_tensor(target, dtype=DTYPE)

    def rollout(self, horizon: int) -> Rollout:
        return Rollout(self.net, self.config.output_lags, self.config.input_lags, self.n_y, self.n_s, horizon)

    def segment_pairs(self, data: Dataset, horizon: int, stride: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
        """Multi-step training pairs for `rollout(horizon)`: every `stride`-th start k of the record."""
        c, m = self.config, self.config.max_lag
        zy, zs = self.norm.y(data.outputs), self.norm.s(data.inputs)
        starts = np.arange(m - 1, len(zy) - horizon, stride)
        if starts.size == 0:
            raise ValueError(f"record of {len(zy)} samples is too short for horizon {horizon}")
        y_part = np.stack([zy[starts - j] for j in range(c.output_lags)], axis=1).reshape(len(starts), -1)
        s_part = np.stack([zs[starts + j] for j in range(1 - c.input_lags, horizon)], axis=1).reshape(len(starts), -1)
        target = np.stack([zy[starts + j] for j in range(1, horizon + 1)], axis=1).reshape(len(starts), -1)
        return (torch.as_tensor(np.hstack([y_part, s_part]), dtype=DTYPE), torch.as_tensor(target, dtype=DTYPE))

    # --- predictions -----------------------------------------------------------------------------------------
    def one_step(self, data: Dataset) -> np.ndarray:
        """Series-parallel predictions of y[m:] (m = max lag) [V]."""
        phi, _ = self.training_pairs(data)
        with torch.no_grad():
            return self.norm.y_inverse(self.net(phi).numpy())

    def free_run(self, y_initial, inputs) -> np.ndarray:
        """Parallel simulation: y[m:] from the first m outputs y_initial (m, n_y) and all inputs S (n, n_s).

        Works on normalised signals in torch without re-creating tensors per step.
        """
        c, m = self.config, self.config.max_lag
        zs = torch.as_tensor(self.norm.s(inputs), dtype=DTYPE)
        zy = list(torch.as_tensor(self.norm.y(y_initial), dtype=DTYPE))
        with torch.no_grad():
            for k in range(m - 1, len(zs) - 1):
                phi = torch.cat([zy[k - j] for j in range(c.output_lags)] + [zs[k - j] for j in range(c.input_lags)])
                zy.append(self.net(phi.unsqueeze(0))[0])
        return self.norm.y_inverse(torch.stack(zy[m:]).numpy())

    def evaluate(self, data: Dataset) -> dict:
        """One-step and free-run MSE [V^2] and NRMSE (per channel and mean) on a record.

        one_step_*: against the measured outputs. free_run_*: the model driven by S alone, started from the
        driven outputs, against the driven outputs (the part of y that S explains, data.py), and free_run_
        measured_nrmse against the measured outputs (includes the unpredictable disturbance response).
        """
        m = self.config.max_lag
        pred = self.one_step(data)
        meas = data.outputs[m:]
        free = self.free_run(data.driven_outputs[:m], data.inputs)
        driven = data.driven_outputs[m:]
        zpred, zmeas = self.norm.y(pred), self.norm.y(meas)
        ch = range(self.n_y)
        return {
            "one_step_mse": float(np.mean((pred - meas) ** 2)),
            "one_step_mse_normalised": float(np.mean((zpred - zmeas) ** 2)),
            "one_step_nrmse": [metrics.nrmse(meas[:, i], pred[:, i]) for i in ch],
            "free_run_mse": float(np.mean((free - driven) ** 2)),
            "free_run_nrmse": [metrics.nrmse(driven[:, i], free[:, i]) for i in ch],
            "free_run_nrmse_mean": float(np.mean([metrics.nrmse(driven[:, i], free[:, i]) for i in ch])),
            "free_run_measured_nrmse": [metrics.nrmse(meas[:, i], free[:, i]) for i in ch],
            "output_names": list(self.config.output_names),
        }

    # --- file ------------------------------------------------------------------------------------------------
    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        torch.save({"format": "flexsat-narx-1", "config": json.dumps(dataclasses.asdict(self.config)),
                    "normalizer": {k: torch.as_tensor(v) for k, v in dataclasses.asdict(self.norm).items()},
                    "state_dict": self.net.state_dict(), "history": json.dumps(self.history)}, path)
        return path

    @classmethod
    def load(cls, path: str | Path) -> "NARXModel":
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"{path}: no such NARX model file")
        try:
            blob = torch.load(path, weights_only=True)
            if blob.get("format") != "flexsat-narx-1":
                raise ValueError("unknown format")
            config = NARXConfig(**json.loads(blob["config"]))
            norm = Normalizer(**{k: v.numpy() for k, v in blob["normalizer"].items()})
            model = cls(config, norm, history=json.loads(blob["history"]))
            model.net.load_state_dict(blob["state_dict"])
        except (KeyError, ValueError, RuntimeError, TypeError, AttributeError, pickle.UnpicklingError) as exc:
            raise ValueError(f"{path}: not a flexsat NARX model file ({exc})") from None
        return model


def build(train: Dataset, config: NARXConfig) -> NARXModel:
    """An untrained model whose normalisation comes from the training split."""
    config = dataclasses.replace(config, output_names=list(train.output_names), input_names=list(train.input_names))
    return NARXModel(config, Normalizer.fit(train))
