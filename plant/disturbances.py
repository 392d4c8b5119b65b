"""The paper's disturbance sources (section V.A), each driving one disturbance port (core/ports.py), and the
one registry of disturbance kinds.

    Impulse         rectangular force pulse: amplitude [N] (paper 5-20 N) for `duration` [s] from `start`
    RandomVibration Gaussian white noise band-limited to `bandwidth` [Hz] (paper 5 Hz) by a linear-phase FIR
                    low-pass (stopband from `bandwidth`, see `RandomVibration`), scaled to standard deviation
                    `std` (paper 0.1 N); seeded, reproducible, sampled and held at `sample_time`, generated in
                    blocks: its memory is bounded by a block, whatever the length of the run
    Sinusoid        amplitude sin(2 pi f (t - start)) for t >= start (paper 0.5-2 Hz, 0.2-1 N)

`DisturbanceSet(sources).vector(t, port_names)` gives the disturbance input vector at time t (a source is
evaluated at the start of the step it is held over: zero-order hold, as a co-simulation master applies it).

Adding a kind (declared once, here): a dataclass deriving from `Disturbance`, decorated with `@register`,
with

    kind = "name"                      the scenario name (`kind = "name"` in [[scenario.sources]])
    its fields after `port`            the schema of its scenario entry: types and Annotated ranges as in
                                       core/schema.py, defaults (from core.params.DisturbanceParams where the
                                       paper leaves a value open); checked on every construction
    run_defaults = {"field": "step"}   fields that default to a quantity of the run ("step": the
                                       communication step, "seed": the scenario seed + the source's index)
    paper_ranges = (("field", low, high, "unit"), ...)   values outside give a warning, not an error
    def value(self, t) -> float        the signal [N or N/m] at time t [s]

`KINDS` maps each scenario name to its class; cosim/scenarios.py reads nothing else.
"""
from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Annotated, ClassVar

import numpy as np

from flexsat.core.params import DisturbanceParams
from flexsat.core.schema import NON_NEGATIVE, POSITIVE, Checked, ConfigError, Range, problem

# A time tolerance [s] far below any communication step, so that samples t = start + k dt computed in floating
# point land on the intended side of an edge.
TIME_EPS = 1e-9


class DisturbanceError(ConfigError):
    """A disturbance source is malformed; the message names the field."""

    what = "disturbance"


KINDS: dict[str, type["Disturbance"]] = {}


def register(cls: type["Disturbance"]) -> type["Disturbance"]:
    """Class decorator: declare disturbance kind `cls.kind` (see the module doc)."""
    if cls.kind in KINDS:
        raise ValueError(f"disturbance kind {cls.kind!r} is declared twice ({KINDS[cls.kind].__name__}, "
                         f"{cls.__name__})")
    KINDS[cls.kind] = cls
    return cls


@dataclass
class Disturbance(Checked, abc.ABC):
    """One source on one port (the scenario key `to`); see the module doc for what a kind declares."""
    port: str = field(metadata={"key": "to"})

    kind: ClassVar[str]
    run_defaults: ClassVar[dict[str, str]] = {}
    paper_ranges: ClassVar[tuple[tuple[str, float, float, str], ...]] = ()
    error = DisturbanceError

    @abc.abstractmethod
    def value(self, t: float) -> float:
        """The signal at time t [s]."""


@register
@dataclass
class Impulse(Disturbance):
    kind = "impulse"
    paper_ranges = (("amplitude", 5.0, 20.0, "N"),)

    amplitude: float                                              # [N]
    start: float = 0.1                                            # [s]
    duration: Annotated[float, POSITIVE] = DisturbanceParams.impulse_duration   # [s]

    def value(self, t: float) -> float:
        on = self.start - TIME_EPS <= t < self.start + self.duration - TIME_EPS
        return self.amplitude if on else 0.0


@register
@dataclass
class Sinusoid(Disturbance):
    kind = "sine"
    paper_ranges = (("amplitude", 0.2, 1.0, "N"), ("frequency", 0.5, 2.0, "Hz"))

    amplitude: float = DisturbanceParams.sine_amplitude           # [N]
    frequency: Annotated[float, NON_NEGATIVE] = DisturbanceParams.sine_frequency   # [Hz]
    start: float = 0.0                                            # [s]

    def value(self, t: float) -> float:
        # math.sin: the C library's sine, which the C source FMU (fmus/c/disturbance_source.c) calls too
        return self.amplitude * math.sin(2 * np.pi * self.frequency * (t - self.start)) if t >= self.start else 0.0


@register
@dataclass
class RandomVibration(Disturbance):
    """Band-limited Gaussian white noise, generated block by block.

    White noise w[n] ~ N(0, 1) (block b drawn from the generator seeded with (seed, b), so any block can be
    made on its own) is filtered by a linear-phase FIR low-pass h (Kaiser window, 80 dB stopband attenuation,
    passband to 0.95 `bandwidth`, stopband from `bandwidth`, at most MAX_TAPS taps) and scaled to
    x[n] = std (h * w)[n] / sqrt(sum h^2), whose expected variance is std^2 exactly. The sample x[n] holds
    over [start + n sample_time, start + (n + 1) sample_time), for `duration` [s] (None: for ever); only the
    block in use and the one before it are kept.
    """
    kind = "random"
    run_defaults = {"sample_time": "step", "seed": "seed"}
    paper_ranges = (("std", 0.1, 0.1, "N"), ("bandwidth", 5.0, 5.0, "Hz"))

    std: Annotated[float, NON_NEGATIVE] = DisturbanceParams.random_std            # [N]
    bandwidth: Annotated[float, POSITIVE] = DisturbanceParams.random_bandwidth    # [Hz]
    duration: Annotated[float, POSITIVE] | None = None                            # [s]
    sample_time: Annotated[float, POSITIVE] = 0.01                                # [s]
    seed: Annotated[int, Range(0)] = 0
    start: float = 0.0                                                            # [s]

    MAX_TAPS: ClassVar[int] = 2**15 + 1
    MIN_BLOCK: ClassVar[int] = 2**16

    def rules(self):
        nyquist = 0.5 / self.sample_time
        if self.bandwidth >= nyquist:
            yield problem("bandwidth", f"a bandwidth below the Nyquist frequency {nyquist:g} Hz of the sample "
                          f"time {self.sample_time:g} s", self.bandwidth)

    def __post_init__(self):
        super().__post_init__()
        self._taps = _lowpass(self.bandwidth, self.sample_time, self.MAX_TAPS)
        self.taps_norm = math.sqrt(float(self._taps @ self._taps))    # sqrt(sum h^2)
        self._gain = self.std / self.taps_norm
        self.block_size = max(self.MIN_BLOCK, 4 * len(self._taps))
        self._blocks: dict[int, np.ndarray] = {}

    def value(self, t: float) -> float:
        if t < self.start - TIME_EPS or (self.duration is not None and t >= self.start + self.duration - TIME_EPS):
            return 0.0
        n = max(0, int(math.floor((t - self.start) / self.sample_time + TIME_EPS)))
        b, i = divmod(n, self.block_size)
        return float(self._block(b)[i])

    def samples(self, count: int) -> np.ndarray:
        """The first `count` held samples x[0], x[1], ... (x[n] holds from start + n sample_time) [N]."""
        blocks = -(-count // self.block_size)
        return np.concatenate([self._block(b) for b in range(blocks)])[:count] if count > 0 else np.zeros(0)

    def unit_samples(self, count: int) -> np.ndarray:
        """The first `count` samples of the filtered noise before its gain, u[n] = (h * w)[n] [-]: the samples are
        x[n] = (std / taps_norm) u[n], one rounded division and one rounded product, so that a C evaluation that
        tabulates u and takes `std` as a parameter gives x[n] bit for bit (fmus/c/disturbance_source.c)."""
        blocks = -(-count // self.block_size)
        return np.concatenate([self._filtered(b) for b in range(blocks)])[:count] if count > 0 else np.zeros(0)

    def _block(self, b: int) -> np.ndarray:
        if b not in self._blocks:
            self._blocks = {k: v for k, v in self._blocks.items() if k == b - 1}   # keep the block before
            self._blocks[b] = self._gain * self._filtered(b)
        return self._blocks[b]

    def _filtered(self, b: int) -> np.ndarray:
        """Block b of (h * w), from the white noise of blocks b - 1 and b."""
        from scipy.signal import oaconvolve
        w = np.concatenate([self._white(b - 1)[-(len(self._taps) - 1):] if len(self._taps) > 1 else [],
                            self._white(b)])
        return oaconvolve(w, self._taps, mode="valid")

    def _white(self, b: int) -> np.ndarray:
        if b < 0:                                     # before the first sample: the same white noise process
            return np.random.default_rng([self.seed, 2**32 - 1]).standard_normal(self.block_size)
        return np.random.default_rng([self.seed, b]).standard_normal(self.block_size)


def _lowpass(bandwidth: float, sample_time: float, max_taps: int) -> np.ndarray:
    """Kaiser-window FIR low-pass: passband to 0.95 bandwidth, stopband from bandwidth, 80 dB, odd length."""
    from scipy.signal import firwin, kaiserord
    nyquist = 0.5 / sample_time
    width = 0.05 * bandwidth / nyquist
    taps, beta = kaiserord(80.0, width)
    taps = min(taps | 1, max_taps)
    return firwin(taps, 0.975 * bandwidth, window=("kaiser", beta), fs=1.0 / sample_time)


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
