"""Training data for the NARX model: simulated PZT excitation records, their file format and lagged regressors.

A record is one simulation of a plant block (default: the ROM, plant/rom_plant.py) at the controller sample time
dt, with
    S(t)  PZT voltages [V]: independent multi-level random signals per patch, levels uniform in
          [fraction * v_min, fraction * v_max], each held for a time uniform in [hold_min, hold_max] [s];
    d(t)  the paper's disturbances (section V.A), each optional: band-limited random vibration at both beam tips
          (std [N], bandwidth [Hz]; off by default: its response, 90 % of the root sensor's variance, is
          unpredictable from S and doubles the free-run error of the trained model, docs/narx.md), short impulses (5-20 N, random sign, Poisson arrivals at `impulse_rate` [1/s];
          off by default: a few impulses dominate a least-squares fit, docs/narx.md),
          optionally a tip sinusoid (0.5-2 Hz, 0.2-1 N; off by default, see docs/narx.md);
    tau_w the attitude PD of controllers/pd.py on the reaction wheels (PZT gains zero), the same loop the NARX
          controller runs, so that the data see the hub as the controller will;
    y(t)  the measured PZT sensor voltages [V] (with the sensor noise of the parameter set) and, for evaluation
          only, the tip deflections [m] and the *driven* outputs: the noise-free sensor voltages of a twin plant
          that gets the same S(t) but no disturbance. The disturbance part of y cannot be predicted from S, so
          free-run (simulation) accuracy is measured against the driven outputs (docs/narx.md).
S[k] is held over [t_k, t_k + dt) and y[k] is sampled at t_k, so y[k + 1] is the first output S[k] affects.

The record is split chronologically into train / validation / test (`split`), saved with its generator
settings as one .npz file (`save_dataset`, `load_dataset`).
"""
from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flexsat.controllers.pd import PDController, PDGains
from flexsat.core import ports
from flexsat.plant.disturbances import DisturbanceSet, Impulse, RandomVibration, Sinusoid
from flexsat.core.params import SatelliteParams
from flexsat.plant.rom_plant import DEFAULT_MAX_STEP, ROMPlant


@dataclass
class CollectSettings:
    """Generator settings of one record (saved with it)."""
    duration: float = 200.0            # [s]
    dt: float = 0.01                   # sample time [s] (the controller's)
    max_step: float = DEFAULT_MAX_STEP  # ROM integrator step bound [s] (docs/narx.md: accuracy check)
    seed: int = 0
    voltage_fraction: float = 1.0      # excitation levels within this fraction of the PZT voltage limits
    hold_min: float = 0.02             # [s]
    hold_max: float = 0.4              # [s]
    random_std: float = 0.0            # [N] tip random vibration (paper 0.1); off by default (docs/narx.md)
    random_bandwidth: float = 5.0      # [Hz] (paper 5)
    impulse_rate: float = 0.0          # [1/s] mean impulse arrivals (e.g. 0.02); 0 = off (docs/narx.md)
    impulse_min: float = 5.0           # [N] (paper 5-20)
    impulse_max: float = 20.0          # [N]
    sine_amplitude: float = 0.0        # [N] (paper 0.2-1); 0 = off
    sine_frequency: float = 1.0        # [Hz] (paper 0.5-2)
    sensor_noise: bool = True
    driven: bool = True                # simulate the disturbance-free twin (driven outputs; else NaN)

    def validate(self) -> None:
        for name in ("duration", "dt", "max_step", "hold_min", "hold_max", "random_bandwidth"):
            if not getattr(self, name) > 0:
                raise ValueError(f"collect settings: {name} must be > 0, got {getattr(self, name)}")
        if self.hold_max < self.hold_min:
            raise ValueError(f"collect settings: hold_max {self.hold_max} < hold_min {self.hold_min}")
        if not 0 <= self.voltage_fraction <= 1:
            raise ValueError(f"collect settings: voltage_fraction must be in [0, 1], got {self.voltage_fraction}")
        for name in ("random_std", "impulse_rate", "sine_amplitude"):
            if getattr(self, name) < 0:
                raise ValueError(f"collect settings: {name} must be >= 0, got {getattr(self, name)}")


@dataclass
class Dataset:
    """One record. Arrays have one row per sample k (time t_k = k dt)."""
    time: np.ndarray                  # (n,) [s]
    inputs: np.ndarray                # (n, n_s) PZT voltages S held over [t_k, t_k + dt) [V]
    outputs: np.ndarray               # (n, n_y) measured sensor voltages at t_k [V]
    driven_outputs: np.ndarray        # (n, n_y) noise-free response of a disturbance-free twin to S [V]
    tip: np.ndarray                   # (n, n_beams) tip deflections [m] (evaluation only)
    input_names: list[str]
    output_names: list[str]
    settings: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)

    @property
    def dt(self) -> float:
        return float(self.time[1] - self.time[0])

    def __len__(self) -> int:
        return len(self.time)

    def slice(self, start: int, stop: int) -> "Dataset":
        return dataclasses.replace(self, time=self.time[start:stop], inputs=self.inputs[start:stop],
                                   outputs=self.outputs[start:stop], driven_outputs=self.driven_outputs[start:stop],
                                   tip=self.tip[start:stop])


def multilevel_signal(rng: np.random.Generator, n: int, dt: float, low: np.ndarray, high: np.ndarray,
                      hold_min: float, hold_max: float) -> np.ndarray:
    """(n, channels) piecewise-constant random levels, uniform in [low, high], hold times uniform [s]."""
    out = np.empty((n, len(low)))
    for c in range(len(low)):
        k = 0
        while k < n:
            hold = max(1, int(round(rng.uniform(hold_min, hold_max) / dt)))
            out[k:k + hold, c] = rng.uniform(low[c], high[c])
            k += hold
    return out


def disturbance_sources(params: SatelliteParams, s: CollectSettings, rng: np.random.Generator) -> list:
    """The paper's disturbances at the beam tips (force station nearest the tip of each beam)."""
    tips = [f"beam{i + 1}.force{int(np.argmax(b.force_stations)) + 1}" for i, b in enumerate(params.beams)]
    sources = []
    if s.random_std > 0:
        sources += [RandomVibration(port, std=s.random_std, bandwidth=s.random_bandwidth, duration=s.duration,
                                    sample_time=s.dt, seed=int(rng.integers(2**31))) for port in tips]
    if s.impulse_rate > 0:
        n_imp = rng.poisson(s.impulse_rate * s.duration)
        for start in np.sort(rng.uniform(0.0, s.duration, n_imp)):
            amp = rng.uniform(s.impulse_min, s.impulse_max) * rng.choice([-1.0, 1.0])
            sources.append(Impulse(tips[int(rng.integers(len(tips)))], amp, start=float(np.round(start / s.dt) * s.dt),
                                   duration=params.disturbances.impulse_duration))
    if s.sine_amplitude > 0:
        sources += [Sinusoid(port, s.sine_amplitude, s.sine_frequency) for port in tips]
    return sources


def collect(params: SatelliteParams, settings: CollectSettings | None = None, plant_factory=None,
            progress=None) -> Dataset:
    """Simulate one record.

    plant_factory(noise, seed) -> Block builds the plant and its disturbance-free twin (default: ROMPlant with
    `settings.max_step`); `progress(k, n)` is called every 100 samples (e.g. a progress bar).
    """
    s = settings or CollectSettings()
    s.validate()
    rng = np.random.default_rng(s.seed)
    n = int(round(s.duration / s.dt))
    factory = plant_factory or (lambda noise, seed: ROMPlant(params, max_step=s.max_step, noise=noise, seed=seed))
    plant, twin = factory(s.sensor_noise, s.seed + 1), factory(False, s.seed + 2)
    v_min, v_max = params.voltage_bounds()
    S = multilevel_signal(rng, n, s.dt, s.voltage_fraction * v_min, s.voltage_fraction * v_max,
                          s.hold_min, s.hold_max)
    disturbances = DisturbanceSet(disturbance_sources(params, s, rng))

    n_pzt = params.n_patches
    command_names = ports.names(ports.command_ports(params))
    y_names = [ports.sensor(i + 1, j + 1) for i, j, _ in params.patches()]
    meas = [plant.output_names.index(nm) for nm in ports.names(ports.measurement_ports(params))]
    y_index = [plant.output_names.index(nm) for nm in y_names]
    tip_index = [plant.output_names.index(f"beam{i + 1}.tip_deflection") for i in range(len(params.beams))]
    cmd_index = [plant.input_names.index(nm) for nm in command_names]
    dist_names = [nm for nm in plant.input_names if nm not in command_names]
    dist_index = [plant.input_names.index(nm) for nm in dist_names]

    attitude = [PDController(params, PDGains(pzt_kp=0.0, pzt_kd=0.0), sample_time=s.dt) for _ in range(2)]
    outputs, driven = np.empty((n, n_pzt)), np.empty((n, n_pzt))
    tips = np.empty((n, len(tip_index)))
    y, y_twin = plant.outputs().copy(), twin.outputs().copy()
    u, u_twin = np.zeros(len(plant.input_names)), np.zeros(len(plant.input_names))
    for k in range(n):
        t = k * s.dt
        outputs[k], tips[k], driven[k] = y[y_index], y[tip_index], y_twin[y_index]
        blocks = [(plant, attitude[0], y, u, True)] + ([(twin, attitude[1], y_twin, u_twin, False)] if s.driven else [])
        for block, att, out, inp, dist in blocks:
            command = att.step(t, s.dt, out[meas])
            command[:n_pzt] = S[k]
            inp[cmd_index] = command
            if dist:
                inp[dist_index] = disturbances.vector(t, dist_names)
        y = plant.step(t, s.dt, u).copy()
        y_twin = twin.step(t, s.dt, u_twin).copy() if s.driven else np.full_like(y, np.nan)
        if progress is not None and (k % 100 == 99 or k == n - 1):
            progress(k + 1, n)
    return Dataset(np.arange(n) * s.dt, S, outputs, driven, tips, command_names[:n_pzt], y_names,
                   dataclasses.asdict(s), params.to_dict())


def split(data: Dataset, fractions=(0.7, 0.15, 0.15)) -> tuple[Dataset, Dataset, Dataset]:
    """Chronological train / validation / test split (no shuffling: the test part is the record's end)."""
    if len(fractions) != 3 or min(fractions) <= 0 or abs(sum(fractions) - 1) > 1e-9:
        raise ValueError(f"split fractions must be three positive numbers summing to 1, got {fractions}")
    n = len(data)
    a = int(round(fractions[0] * n))
    b = int(round((fractions[0] + fractions[1]) * n))
    return data.slice(0, a), data.slice(a, b), data.slice(b, n)


def save_dataset(data: Dataset, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"input_names": data.input_names, "output_names": data.output_names, "settings": data.settings,
            "params": data.params}
    np.savez_compressed(path, time=data.time, inputs=data.inputs, outputs=data.outputs,
                        driven_outputs=data.driven_outputs, tip=data.tip, meta=json.dumps(meta))
    return path if path.suffix == ".npz" else path.with_suffix(path.suffix + ".npz")


def load_dataset(path: str | Path) -> Dataset:
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such dataset file")
    try:
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
            return Dataset(f["time"], f["inputs"], f["outputs"], f["driven_outputs"], f["tip"],
                           meta["input_names"], meta["output_names"], meta["settings"], meta["params"])
    except (KeyError, ValueError) as exc:
        raise ValueError(f"{path}: not a NARX dataset file ({exc})") from None


def lagged(y: np.ndarray, s: np.ndarray, output_lags: int, input_lags: int):
    """Series-parallel regressors of Eq. 33 for every usable sample.

    Row for target time k + 1 (k = m - 1, ..., n - 2 with m = max(lags)):
        phi_k = [y_k, y_{k-1}, ..., y_{k-dy+1}, S_k, S_{k-1}, ..., S_{k-ds+1}],   target y_{k+1}.
    Returns (phi (n - m, dy n_y + ds n_s), target (n - m, n_y)).
    """
    m = max(output_lags, input_lags)
    n = len(y)
    if n <= m:
        raise ValueError(f"record of {n} samples is too short for {m} lags")
    cols = [y[m - 1 - j: n - 1 - j] for j in range(output_lags)]
    cols += [s[m - 1 - j: n - 1 - j] for j in range(input_lags)]
    return np.hstack(cols), y[m:]
