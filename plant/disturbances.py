"""The paper's disturbance sources (section V.A), each driving one disturbance port (plant/ports.py).

    Impulse         rectangular force pulse: amplitude [N] (paper 5-20 N) for `duration` [s] from `start`
    RandomVibration Gaussian white noise band-limited to `bandwidth` [Hz] (paper 5 Hz) by removing every
                    Fourier component above it (flat spectrum inside the band, none outside), scaled to standard
                    deviation `std` (paper 0.1); seeded, reproducible, sampled and held at `sample_time`
    Sinusoid        amplitude sin(2 pi f (t - start)) for t >= start (paper 0.5-2 Hz, 0.2-1 N)

`DisturbanceSet(sources).vector(t, port_names)` gives the disturbance input vector at time t (a source is
evaluated at the start of the step it is held over: zero-order hold, as a co-simulation master applies it).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Impulse:
    port: str
    amplitude: float
    start: float = 0.1
    duration: float = 0.01

    def value(self, t: float) -> float:
        # Half a step of tolerance so that t = start + k dt samples land on the intended side.
        return self.amplitude if self.start - 1e-9 <= t < self.start + self.duration - 1e-9 else 0.0


@dataclass
class Sinusoid:
    port: str
    amplitude: float
    frequency: float
    start: float = 0.0

    def value(self, t: float) -> float:
        return self.amplitude * np.sin(2 * np.pi * self.frequency * (t - self.start)) if t >= self.start else 0.0


@dataclass
class RandomVibration:
    port: str
    std: float = 0.1
    bandwidth: float = 5.0
    duration: float = 10.0
    sample_time: float = 0.01
    seed: int = 0
    start: float = 0.0
    _samples: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        fs = 1.0 / self.sample_time
        if not 0 < self.bandwidth < fs / 2:
            raise ValueError(f"RandomVibration on {self.port}: bandwidth {self.bandwidth} Hz must be below the "
                             f"Nyquist frequency {fs / 2} Hz of its sample time")
        n = int(np.ceil(self.duration / self.sample_time)) + 1
        spectrum = np.fft.rfft(np.random.default_rng(self.seed).standard_normal(n))
        spectrum[np.fft.rfftfreq(n, self.sample_time) > self.bandwidth] = 0.0
        spectrum[0] = 0.0                               # zero mean
        band_limited = np.fft.irfft(spectrum, n)
        self._samples = self.std * band_limited / band_limited.std()

    def value(self, t: float) -> float:
        if t < self.start:
            return 0.0
        k = int(np.floor((t - self.start) / self.sample_time + 1e-9))
        return float(self._samples[min(k, len(self._samples) - 1)])


class DisturbanceSet:
    """Sum of sources per port."""

    def __init__(self, sources=()):
        self.sources = list(sources)

    def vector(self, t: float, port_names: list[str]) -> np.ndarray:
        index = {n: k for k, n in enumerate(port_names)}
        d = np.zeros(len(port_names))
        for s in self.sources:
            if s.port not in index:
                raise KeyError(f"disturbance port {s.port!r} is not a plant input; known: {port_names}")
            d[index[s.port]] += s.value(t)
        return d
