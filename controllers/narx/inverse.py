"""Inverse-dynamics control with the NARX model: the PZT voltages that drive the predicted output to zero.

At sample t, with the output lags y(t), ..., y(t-dy+1) and the past inputs S(t-1), ..., S(t-ds+1), the command
S(t) is held for `horizon` H samples and chosen as

    S(t) = argmin_{v_min <= S <= v_max}  sum_{h=1..H} || y_hat(t+h | S) - y_d ||^2  +  lambda || S / S_max ||^2
                                         + lambda_d || (S - S(t-1)) / S_max ||^2

with y_hat the NARX network run in parallel (free-run) mode from the current lags (model.py, Rollout),
y_d = 0 (zero vibration, all PZT sensors) [V], S_max = max |voltage limit|, lambda [V^2] the effort weight and
lambda_d [V^2] the move weight (it keeps S(t) from switching rail to rail each sample, which the model, trained
on levels held >= `hold_min`, has never seen and mispredicts).
H = 1 is the literal one-step inverse of Eq. 33 (y(t+1) = y_d solved for S(t)); it is useless here because
the one-step effect of 100 V is below 0.3 V on any sensor, not much above the 0.05 V noise (docs/narx.md),
so the default holds S over a fraction of the first mode's period.

y_hat is piecewise linear in S (ReLU network): the problem is solved by Gauss-Newton from S(t-1), each
iteration a bounded linear least-squares problem in the n_s voltages (scipy lsq_linear, exact box
constraint) followed by backtracking (a step is kept only if the true objective decreases). The saturation
limits are therefore respected exactly. y_hat and dy_hat/dS come from one rollout with forward sensitivities
(`response`): with phi(k) the regressors and a(k) = W1 phi(k) + b1,

    dz(k+1)/dS = W2 diag(act'(a(k))) W1 dphi(k)/dS,   dphi/dS = [dz(k)/dS, ..., dz(k-dy+1)/dS, d z_S/dS ...],

d z_S/dS = diag(1 / std_S) for the held input, 0 for the past inputs, dz/dS = 0 for the measured lags;
act' = 1 (a > 0) else 0 for ReLU (torch's convention at 0), 1 - tanh^2 for tanh; dy_hat/dS = diag(std_y) dz/dS.
Exact (the derivative of the active linear piece); forward differences (delta = 1e-3 V, used before) agree to
1e-8 but turn rounding in the last bit of y_hat into differences of 1e-9 to 1e-6 V in S, so that no other
implementation (the C FMU, fmus/c/narx_controller.c) could reproduce the command to better than that.

`command` runs this algorithm in compiled C (narx_network.c through native.py, the C FMU's own code), about
20 times faster than the numpy rollouts and SciPy's BVLS below, which remain the reference and the path without
a compiler (`compiled=False`, or gcc missing: then a warning says so); tests/test_narx.py holds the two to 1e-9 V.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.optimize import lsq_linear

from .model import DTYPE, NARXModel
from .native import CompiledInverse


@dataclass
class InverseSettings:
    horizon: int = 15              # H [samples]
    effort_weight: float = 1.0     # lambda [V^2]
    move_weight: float = 0.0       # lambda_d [V^2]
    iterations: int = 3            # Gauss-Newton iterations

    def validate(self) -> None:
        if self.horizon < 1 or self.iterations < 1 or self.effort_weight < 0 or self.move_weight < 0:
            raise ValueError(f"inverse settings: horizon, iterations >= 1 and effort_weight >= 0, got {self}")


class NARXInverse:
    """S(t) from the lag buffers by inverting the (current, possibly adapted) NARX model; `compiled` False runs
    the numpy / SciPy reference instead of the compiled C (module docstring)."""

    def __init__(self, model: NARXModel, v_min, v_max, settings: InverseSettings | None = None,
                 compiled: bool = True):
        self.model = model
        self.settings = settings or InverseSettings()
        self.settings.validate()
        self.v_min, self.v_max = np.asarray(v_min, float), np.asarray(v_max, float)
        self.s_max = np.maximum(np.abs(self.v_min), np.abs(self.v_max))
        self._rollout = model.rollout(self.settings.horizon)
        n = model.norm
        self._y_std = torch.as_tensor(np.tile(n.y_std, self.settings.horizon), dtype=DTYPE)
        self._y_mean = torch.as_tensor(np.tile(n.y_mean, self.settings.horizon), dtype=DTYPE)
        self._s_mean = torch.as_tensor(n.s_mean, dtype=DTYPE)
        self._s_std = torch.as_tensor(n.s_std, dtype=DTYPE)
        self._compiled = CompiledInverse.load(model, self.v_min, self.v_max) if compiled else None

    @property
    def compiled(self) -> bool:
        """Whether `command` runs the compiled C (False: numpy and SciPy)."""
        return self._compiled is not None

    def predict(self, y_lags, s_past, command) -> np.ndarray:
        """Predicted outputs (H, n_y) [V] for `command` held over the horizon."""
        with torch.no_grad():
            command = torch.as_tensor(command, dtype=DTYPE).reshape(1, -1)
            return self._predicted(self._fixed_part(y_lags, s_past), command).reshape(self.settings.horizon, -1).numpy()

    def _fixed_part(self, y_lags, s_past):
        m = self.model
        zy = m.norm.y(np.asarray(y_lags, float)).ravel()
        past = np.asarray(s_past, float).reshape(-1, m.n_s)[::-1]          # chronological
        zs = m.norm.s(past).ravel() if past.size else np.zeros(0)
        return torch.as_tensor(zy, dtype=DTYPE), torch.as_tensor(zs, dtype=DTYPE)

    def _predicted(self, fixed, command: torch.Tensor) -> torch.Tensor:
        """Predicted outputs (B, H n_y) [V] for commands (B, n_s) [V] held over the horizon."""
        zy, zs_past = fixed
        b = command.shape[0]
        zs_now = ((command - self._s_mean) / self._s_std).repeat(1, self.settings.horizon)
        x = torch.cat([zy.expand(b, -1), zs_past.expand(b, -1), zs_now], dim=1)
        return self._rollout(x) * self._y_std + self._y_mean

    def linearisation(self, y_lags, s_past, command) -> tuple[np.ndarray, np.ndarray]:
        """(y_hat(S) (H n_y) [V], dy_hat/dS (H n_y, n_s) [V/V]) at S = command (module docstring)."""
        zy, zs_past = (v.numpy() for v in self._fixed_part(y_lags, s_past))
        return self.response(zy, zs_past, np.asarray(command, float))

    def response(self, zy: np.ndarray, zs_past: np.ndarray, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rollout of the held `command` [V] with forward sensitivities from the normalised lags zy (dy n_y,
        newest first) and zs_past ((ds - 1) n_s, chronological); numpy on the network's current weights."""
        m, c = self.model, self.model.config
        weights = {k: v.detach().numpy() for k, v in m.net.state_dict().items()}
        w1, b1, w2, b2 = (weights[k] for k in ("hidden.weight", "hidden.bias", "out.weight", "out.bias"))
        ny, ns, dy, ds, horizon = m.n_y, m.n_s, c.output_lags, c.input_lags, self.settings.horizon
        relu = c.activation == "relu"
        zs_now = (command - m.norm.s_mean) / m.norm.s_std
        past = zs_past.reshape(-1, ns)
        lags, sens = list(zy.reshape(dy, ny)), [np.zeros((ny, ns))] * dy
        out, jac = np.empty((horizon, ny)), np.empty((horizon, ny, ns))
        for h in range(horizon):
            held = [j for j in range(ds) if h - j >= 0]                # regressor slots holding S(t)
            u = [zs_now if h - j >= 0 else past[h + ds - 1 - j] for j in range(ds)]
            a = w1 @ np.concatenate(lags + u) + b1
            act = np.maximum(a, 0.0) if relu else np.tanh(a)
            slope = (a > 0.0).astype(float) if relu else 1.0 - act ** 2
            d_a = w1[:, :dy * ny] @ np.vstack(sens)
            d_a += sum(w1[:, dy * ny + j * ns:dy * ny + (j + 1) * ns] for j in held) / m.norm.s_std
            z = w2 @ act + b2
            dz = w2 @ (slope[:, None] * d_a)
            lags, sens = [z] + lags[:-1], [dz] + sens[:-1]
            out[h], jac[h] = z * m.norm.y_std + m.norm.y_mean, dz * m.norm.y_std[:, None]
        return out.ravel(), jac.reshape(horizon * ny, ns)

    backtracks = 4                 # halvings towards the current iterate before a Gauss-Newton step is given up

    def command(self, y_lags, s_past, previous=None) -> np.ndarray:
        """S(t) [V]. y_lags (dy, n_y) newest first; s_past (ds - 1, n_s) = [S(t-1), S(t-2), ...]; previous =
        S(t-1) (the move penalty's reference and the Gauss-Newton start; default zero)."""
        s = self.settings
        prev = np.zeros(self.model.n_s) if previous is None else np.asarray(previous, float)
        if self._compiled is not None:
            return self._compiled.command(y_lags, s_past, prev, s.horizon, s.iterations, self.backtracks,
                                          s.effort_weight, s.move_weight)
        S = np.clip(prev, self.v_min, self.v_max)
        reg = np.sqrt(s.effort_weight) / self.s_max
        move = np.sqrt(s.move_weight) / self.s_max
        def objective(c, y_hat):
            return float(np.sum(y_hat**2) + np.sum((reg * c) ** 2) + np.sum((move * (c - prev)) ** 2))

        y0, G = self.linearisation(y_lags, s_past, S)
        cost = objective(S, y0)
        for _ in range(s.iterations):
            A = np.vstack([G, np.diag(reg), np.diag(move)])
            b = np.concatenate([G @ S - y0, np.zeros(len(S)), move * prev])
            candidate = lsq_linear(A, b, bounds=(self.v_min, self.v_max), method="bvls").x
            for _ in range(self.backtracks):                # backtracking: keep only descent steps
                y_c, G_c = self.linearisation(y_lags, s_past, candidate)
                c_cost = objective(candidate, y_c)
                if c_cost < cost:
                    break
                candidate = 0.5 * (candidate + S)
            else:
                break
            S, y0, G, cost = candidate, y_c, G_c, c_cost
        return S
