"""Levenberg-Marquardt training of a torch module on a least-squares loss (MATLAB trainlm's damping rule).

For parameters theta (all module parameters flattened), targets T and per-sample weights w_i (default 1),

    E(theta) = sum_i w_i ||f(theta, x_i) - t_i||^2,      J = d f / d theta   (rows: samples x outputs)

one epoch solves (J^T W J + mu I) dtheta = -J^T W e and accepts theta + dtheta if E decreases, then
mu <- mu * mu_dec (0.1); otherwise mu <- mu * mu_inc (10) and the step is solved again (up to mu_max).
J comes from torch.func: vmap over samples of jacrev of the per-sample output with respect to theta, built in
chunks so that only J^T W J (P x P) and J^T W e (P) are held. Training stops on `epochs`, a gradient norm below
`min_grad`, mu above `mu_max`, or `max_fail` consecutive epochs in which the validation MSE does not improve
(MATLAB's early stopping, 6); the parameters with the best validation MSE are returned into the module.
Cost per epoch: O(N n_y P^2 + P^3) for N samples, n_y outputs and P parameters.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import torch
from torch.func import functional_call, jacrev, vmap


@dataclass
class LMSettings:
    mu: float = 1e-3
    mu_dec: float = 0.1
    mu_inc: float = 10.0
    mu_max: float = 1e10
    epochs: int = 1000
    max_fail: int = 6
    min_grad: float = 1e-7
    goal: float = 0.0             # stop when the training MSE falls to this
    chunk: int = 2048             # samples per Jacobian block


@dataclass
class LMHistory:
    train_mse: list[float] = field(default_factory=list)
    val_mse: list[float] = field(default_factory=list)
    mu: list[float] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)
    best_epoch: int = 0
    stop_reason: str = ""
    final_mu: float = 0.0

    def as_dict(self) -> dict:
        return {"train_mse": self.train_mse, "val_mse": self.val_mse, "mu": self.mu, "seconds": self.seconds,
                "best_epoch": self.best_epoch, "stop_reason": self.stop_reason, "final_mu": self.final_mu}


class FlatParameters:
    """theta <-> the module's named parameters (views into one flat vector)."""

    def __init__(self, module: torch.nn.Module):
        self.module = module
        self.names = [n for n, _ in module.named_parameters()]
        self.shapes = [p.shape for _, p in module.named_parameters()]
        self.sizes = [p.numel() for _, p in module.named_parameters()]

    def get(self) -> torch.Tensor:
        return torch.cat([p.detach().reshape(-1) for p in self.module.parameters()])

    def set(self, theta: torch.Tensor) -> None:
        with torch.no_grad():
            for p, chunk in zip(self.module.parameters(), torch.split(theta, self.sizes)):
                p.copy_(chunk.reshape(p.shape))

    def as_dict(self, theta: torch.Tensor) -> dict:
        return {n: c.reshape(s) for n, c, s in zip(self.names, torch.split(theta, self.sizes), self.shapes)}

    def output(self, theta: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        return functional_call(self.module, self.as_dict(theta), (x,))


def _weighted_sse(flat: FlatParameters, theta, x, t, w) -> float:
    with torch.no_grad():
        e = flat.output(theta, x) - t
        return float(((e**2).sum(dim=1) * w).sum()) if w is not None else float((e**2).sum())


def per_sample_jacobian(flat: FlatParameters):
    """(theta, x) -> (f(theta, x) (B, n_y), J (B, n_y, P)) by torch.func: vmap over samples of jacrev."""
    def single(th, xi):
        return flat.output(th, xi.unsqueeze(0)).squeeze(0)

    jac = vmap(jacrev(single), in_dims=(None, 0))

    def value_and_jacobian(theta, x):
        with torch.no_grad():
            out = flat.output(theta, x)
        return out, jac(theta, x)

    return value_and_jacobian


def normal_equations(flat: FlatParameters, theta, x, t, w=None, chunk: int = 2048, jacobian=None):
    """(J^T W J, J^T W e, sum w e^2) with e = f(theta, x) - t, accumulated over sample chunks.

    jacobian(theta, x) -> (f, J) defaults to `per_sample_jacobian(flat)`.
    """
    P = theta.numel()
    JtJ = torch.zeros(P, P, dtype=theta.dtype)
    Jte = torch.zeros(P, dtype=theta.dtype)
    sse = 0.0
    jac = jacobian or per_sample_jacobian(flat)
    for a in range(0, len(x), chunk):
        xb, tb = x[a:a + chunk], t[a:a + chunk]
        out, J = jac(theta, xb)                              # (B, n_y), (B, n_y, P)
        with torch.no_grad():
            e = out - tb                                     # (B, n_y)
            if w is not None:
                wb = w[a:a + chunk].reshape(-1, 1)
                Jw, ew = J * wb.unsqueeze(-1), e * wb
            else:
                Jw, ew = J, e
            Jf, Jwf = J.reshape(-1, P), Jw.reshape(-1, P)
            JtJ += Jwf.T @ Jf
            Jte += Jwf.T @ e.reshape(-1)
            sse += float((ew * e).sum())
    return JtJ, Jte, sse


def train_lm(module: torch.nn.Module, x, t, x_val=None, t_val=None, settings: LMSettings | None = None,
             weights=None, progress=None, jacobian=None, anchor=None, ridge: float = 0.0) -> LMHistory:
    """Train `module` in place by Levenberg-Marquardt; returns the history (MSE per epoch, mu, wall time).

    x (N, n_in), t (N, n_y) tensors of the module's dtype; x_val, t_val enable early stopping; weights (N,)
    optional per-sample weights; progress(epoch, epochs, train_mse) is called once per epoch; jacobian(theta,
    x) -> (f, J) replaces the generic torch.func Jacobian (e.g. `Rollout.value_and_jacobian`); anchor (P,)
    and ridge add ridge ||theta - anchor||^2 to E (a Gaussian prior around `anchor`, used by online updates).
    """
    s = settings or LMSettings()
    flat = FlatParameters(module)
    theta = flat.get()
    n_terms = t.numel()
    w = None if weights is None else torch.as_tensor(weights, dtype=theta.dtype)
    norm = float(w.sum()) * t.shape[1] if w is not None else n_terms
    hist = LMHistory()

    def val_mse(th):
        return _weighted_sse(flat, th, x_val, t_val, None) / t_val.numel()

    best_theta, best_val = theta.clone(), (val_mse(theta) if x_val is not None else math.inf)
    fails, mu, start = 0, s.mu, time.perf_counter()
    eye = torch.eye(theta.numel(), dtype=theta.dtype)
    if anchor is None:
        anchor, ridge = theta.clone(), 0.0

    def objective(th):
        return _weighted_sse(flat, th, x, t, w) + ridge * float(((th - anchor) ** 2).sum())
    hist.stop_reason = "epochs"
    for epoch in range(s.epochs):
        JtJ, Jte, sse = normal_equations(flat, theta, x, t, w, s.chunk, jacobian)
        if ridge:
            JtJ, Jte = JtJ + ridge * eye, Jte + ridge * (theta - anchor)
            sse += ridge * float(((theta - anchor) ** 2).sum())
        if float(Jte.norm()) * 2 / norm < s.min_grad:
            hist.stop_reason = "min_grad"
            break
        if sse / norm <= s.goal:
            hist.stop_reason = "goal"
            break
        accepted = False
        while mu <= s.mu_max:
            try:
                step = torch.linalg.solve(JtJ + mu * eye, -Jte)
            except RuntimeError:
                mu *= s.mu_inc
                continue
            trial = theta + step
            new_sse = objective(trial)
            if math.isfinite(new_sse) and new_sse < sse:
                theta, sse, accepted = trial, new_sse, True
                mu *= s.mu_dec
                break
            mu *= s.mu_inc
        hist.train_mse.append(sse / norm)
        hist.mu.append(mu)
        hist.seconds.append(time.perf_counter() - start)
        if progress is not None:
            progress(epoch + 1, s.epochs, sse / norm)
        if not accepted:
            hist.stop_reason = "mu_max"
            break
        if x_val is not None:
            v = val_mse(theta)
            hist.val_mse.append(v)
            if v < best_val:
                best_val, best_theta, fails, hist.best_epoch = v, theta.clone(), 0, epoch + 1
            else:
                fails += 1
                if fails >= s.max_fail:
                    hist.stop_reason = "validation"
                    break
        else:
            best_theta, hist.best_epoch = theta, epoch + 1
    flat.set(best_theta if x_val is not None else theta)
    hist.final_mu = mu
    return hist
