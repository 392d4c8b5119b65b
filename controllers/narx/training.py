"""The NARX training pipeline: series-parallel Levenberg-Marquardt (the paper's), then multi-step refinement.

Stage 1 (paper, MATLAB narxnet + trainlm): open-loop (series-parallel) training, one-step loss
    E_1 = sum_k ||z_y(k+1) - h(phi_k)||^2,  phi_k from measured outputs.
Stage 2 (ours, `multistep_horizon` > 0): the same network trained in parallel (free-run) mode on segments of
`multistep_horizon` H samples started from measured lags,
    E_H = sum_segments sum_{h=1..H} ||z_y(k+h) - z_hat(k+h)||^2,  z_hat fed back as the output lags,
also by Levenberg-Marquardt (Jacobian by forward sensitivity propagation, model.Rollout). For this lightly
damped plant (zeta = 0.5 %, 60 samples per period of the first mode) the one-step fit predicts y(t+1) ~ y(t)
and its AR part is too inaccurate to simulate: free-run NRMSE > 1 or divergence (docs/narx.md, measured).
Both stages stop early on their own validation loss (6 failures).
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import torch

from .data import Dataset
from .lm import LMSettings, train_lm
from .model import NARXConfig, NARXModel, build


@dataclass
class TrainSettings:
    one_step_epochs: int = 200
    multistep_horizon: int = 30            # H [samples]; 0 = paper's series-parallel training only
    multistep_stride: int = 10             # segment spacing [samples]
    multistep_epochs: int = 100
    lm: LMSettings = None

    def __post_init__(self):
        self.lm = self.lm or LMSettings()


def train(train_data: Dataset, val_data: Dataset, config: NARXConfig, settings: TrainSettings | None = None,
          progress=None) -> NARXModel:
    """A trained model; its history holds both stages' LM histories and the settings."""
    s = settings or TrainSettings()
    torch.set_num_threads(1)
    model = build(train_data, config)
    x, t = model.training_pairs(train_data)
    xv, tv = model.training_pairs(val_data)
    lm1 = LMSettings(**{**asdict(s.lm), "epochs": s.one_step_epochs})
    start = time.perf_counter()
    report = (lambda stage: (lambda k, n, mse: progress(stage, k, n, mse))) if progress else (lambda stage: None)
    h1 = train_lm(model.net, x, t, xv, tv, lm1, progress=report("one-step"))
    history = {"one_step": h1.as_dict(), "settings": {**asdict(s), "lm": asdict(s.lm)}}
    if s.multistep_horizon > 0:
        r = model.rollout(s.multistep_horizon)
        x, t = model.segment_pairs(train_data, s.multistep_horizon, s.multistep_stride)
        xv, tv = model.segment_pairs(val_data, s.multistep_horizon, s.multistep_stride)
        lm2 = LMSettings(**{**asdict(s.lm), "epochs": s.multistep_epochs})
        h2 = train_lm(r, x, t, xv, tv, lm2, progress=report("multi-step"), jacobian=r.value_and_jacobian)
        history["multi_step"] = h2.as_dict()
    history["seconds"] = time.perf_counter() - start
    model.history = history
    return model
