"""The NARX-NND controller as a Block (controllers/base.Controller): measurements in, commands out.

    PZT voltages   S(t) = NARX inverse (inverse.py) from the PZT sensor lags and the past commands,
                   with the model adapted online by the discriminator (nnd.py) when adaptation is on;
    wheel torques  the attitude PD of controllers/pd.py (PZT gains zero): PZT moments are internal to the
                   structure and cannot hold the attitude (docs/narx.md), the paper's NARX acts on the PZTs.

Until max_lag samples have been seen, the output lags are filled with the first measurement (the plant is
assumed at rest before t = 0) and the past commands with zeros. get_state/set_state carry the lag buffers,
the attitude PD's filter, the adaptation window, the LM damping and the (adapted) network weights.
"""
from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from flexsat.core import ports
from flexsat.core.params import SatelliteParams

from flexsat.controllers.base import Controller
from flexsat.controllers.pd import PDController, PDGains
from .inverse import InverseSettings, NARXInverse
from .model import NARXModel
from .nnd import NNDSettings, OnlineAdapter, train_discriminator


class NARXController(Controller):
    """Args:
        model: a trained NARXModel or the path of its file (model.save).
        adapter: None = adaptation off; else the OnlineAdapter bound to `model` (see `with_adaptation`).
    """

    _state_attributes = ("_command", "_y_lags", "_s_past", "_started")
    fixed_step = True       # the network is a discrete-time model at its sample time: no other step length

    def __init__(self, params: SatelliteParams, model: NARXModel | str | Path,
                 inverse: InverseSettings | None = None, adapter: OnlineAdapter | None = None,
                 attitude: PDGains | None = None, sample_time: float = 0.01):
        super().__init__(params, sample_time)
        self.model = model if isinstance(model, NARXModel) else NARXModel.load(model)
        sensors = [ports.sensor(i + 1, j + 1) for i, j, _ in params.patches()]
        if list(self.model.config.output_names) != sensors:
            raise ValueError(f"NARX model outputs {self.model.config.output_names} do not match this satellite's "
                             f"PZT sensors {sensors}")
        if adapter is not None and adapter.model is not self.model:
            raise ValueError("the adapter must adapt the controller's own model")
        v_min, v_max = params.voltage_bounds()
        self.inverse = NARXInverse(self.model, v_min, v_max, inverse)
        self.adapter = adapter
        gains = attitude or PDGains()
        self.attitude = PDController(params, PDGains(0.0, 0.0, gains.attitude_kp, gains.attitude_kd,
                                                     gains.derivative_filter), sample_time)
        self._initial_weights = copy.deepcopy(self.model.net.state_dict())
        self.reset()

    @classmethod
    def with_adaptation(cls, params, model: NARXModel, discriminator, feature_mean, feature_std,
                        nnd: NNDSettings | None = None, **kwargs) -> "NARXController":
        return cls(params, model, adapter=OnlineAdapter(model, discriminator, feature_mean, feature_std, nnd),
                   **kwargs)

    @classmethod
    def adaptive_from_data(cls, params, model: NARXModel, nominal, mismatch_records, nnd: NNDSettings | None = None,
                           **kwargs):
        """Train the discriminator (nnd.train_discriminator) and build the adaptive controller."""
        disc, mean, std, _ = train_discriminator(model, nominal, mismatch_records, nnd)
        return cls.with_adaptation(params, model, disc, mean, std, nnd, **kwargs)

    def reset(self, seed: int | None = None) -> None:
        c = self.model.config
        self.model.net.load_state_dict(self._initial_weights)
        self._command = np.zeros(self.n_pzt + 3)
        self._y_lags = np.zeros((c.output_lags, self.model.n_y))
        self._s_past = np.zeros((c.input_lags - 1, self.model.n_s))
        self._started = False
        self.attitude.reset(seed)
        if self.adapter is not None:
            self.adapter.reset()

    def get_state(self) -> dict:
        state = super().get_state()
        state["attitude"] = self.attitude.get_state()
        state["adapter"] = self.adapter.get_state() if self.adapter is not None else None
        state["weights"] = copy.deepcopy(self.model.net.state_dict())
        return state

    def set_state(self, state: dict) -> None:
        state = dict(state)
        self.attitude.set_state(state.pop("attitude"))
        adapter_state = state.pop("adapter")
        self.model.net.load_state_dict(state.pop("weights"))
        if self.adapter is not None and adapter_state is not None:
            self.adapter.set_state(adapter_state)
        super().set_state(state)

    def step(self, t: float, dt: float, y) -> np.ndarray:
        if abs(dt - self.sample_time) > 1e-9 * self.sample_time:
            raise ValueError(f"NARXController.step: dt = {dt!r} s, but the NARX model runs only at its sample time "
                             f"{self.sample_time} s (a fixed-step block)")
        s_meas, _, _ = self.split_measurements(y)
        if not self._started:
            self._y_lags[:] = s_meas
            self._started = True
        else:
            self._y_lags = np.vstack([s_meas, self._y_lags[:-1]])
        if self.adapter is not None:
            # The pair (y(t), S(t-1)): S(t-1) acted over [t-1, t) and produced y(t).
            self.adapter.observe_pair(s_meas, self._command[: self.n_pzt])
        voltages = self.inverse.command(self._y_lags, self._s_past, previous=self._command[: self.n_pzt])
        if self.adapter is not None:
            voltages = voltages + self.adapter.probe()
        torque = self.attitude.step(t, dt, y)[self.n_pzt:]
        self._command = self.saturate(np.concatenate([voltages, torque]))
        if len(self._s_past):
            self._s_past = np.vstack([self._command[: self.n_pzt], self._s_past[:-1]])
        return self._command
