"""NMPC that identifies its design model online: multiple-model adaptive estimation over a bank of candidate plants.

The candidates are the satellite with every beam's stiffness EI x c_i (`AdaptationSettings.candidates`, the
uncertainty set's grid; c = 1 the nominal design). Each candidate i has
- a Kalman filter on its own coupled ROM (controllers/estimator.py), fed the measurements y(k) and the command
  actually applied u(k), so that every filter sees the same plant under the same inputs;
- an NMPC designed on that ROM (controllers/nmpc.py: the same weights, horizons and policy).

Evidence (Magill 1965; Athans et al. 1977, multiple-model adaptive estimation): the innovation of filter i before
its update, e_i = y_m - C_i z_i - D_i u_held with covariance S_i = C_i P_i C_i^T + R, is Gaussian under candidate
i, so -log p(y(k) | candidate i, past) = 1/2 (e_i^T S_i^-1 e_i + log det S_i) + const. Each candidate's evidence is
that negative log-likelihood summed with exponential forgetting over `memory` seconds:

    L_i(k) = lambda L_i(k-1) + 1/2 (e_i^T S_i^-1 e_i + log det S_i),     lambda = exp(-dt / memory).

From `start_time` on (the filters have forgotten their initial covariance) the active candidate changes to the
one of least L when that one leads the active one by `switch_margin` (a log-likelihood ratio: the data are
exp(margin) times more likely under it).

Which NMPC acts for a candidate is decided at design time, on the candidate's own plant hypothesis and nothing
else (`accepted_candidates`): candidate c acts with its own NMPC only if that NMPC damps the ROM of c better than
the nominal NMPC does, in every one of `check_realizations` closed-loop runs of `check_duration` s under the
paper's disturbances (design seeds, not the tests'); otherwise the nominal NMPC acts while c is the most likely. A
model that is right is not always the model that damps best (a softer design model damps every plant of the
uncertainty set better, docs/narx.md), and the check keeps the adaptation from trading damping for accuracy. When
the acting NMPC changes, the new one goes on from the prior of its own model's filter and the last command
(NMPCController.continue_from). With `enabled = False` the nominal NMPC acts throughout, its commands equal to
those of NMPCController(params): the controller's frozen self.

The identification is pluggable (AdaptiveNMPC's `identifier`): this likelihood (LikelihoodIdentifier) by default;
controllers/narx/identifier.py names the candidate from the NARX-NND's model family instead.

Cost per sample: one NMPC step plus, per candidate, one filter update and prediction (compiled kernels where the
NMPC has them, controllers/nmpc_native.py) and the innovation's likelihood (bench/adaptive_nmpc.py).
What it gains and where (docs/narx.md, "Adaptation mechanisms"): the NMPC damps a plant within about 25 % of its
design stiffness nearly as well with the nominal model as with the right one; far outside (EI x 0.5) the nominal
NMPC loses most of its damping and the identified model restores it.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexsat.core import metrics
from flexsat.core.params import SatelliteParams

from .base import Controller
from .closed_loop import closed_loop_tips
from .nmpc import NMPCController, NMPCSettings


DESIGN_FILE = "adaptive_nmpc_design.json"     # the FMU's resource written by design_files


@dataclass
class AdaptationSettings:
    candidates: tuple[float, ...] = (0.5, 0.625, 0.75, 0.875, 1.0, 1.125, 1.25)   # beam stiffness factors
    nominal: float = 1.0           # the candidate that acts first (and throughout when not enabled)
    memory: float = 5.0            # [s] forgetting time of the evidence
    switch_margin: float = 20.0    # log-likelihood lead [-] the best candidate needs over the active one: 1.5 x
    #                                the largest lead a wrong candidate took on the nominal ROM (13.4, docs/narx.md)
    start_time: float = 2.0        # [s] no change of model before
    check_duration: float = 10.0   # [s] each design-time closed-loop run of accepted_candidates
    check_realizations: int = 3    # runs per candidate; the candidate's NMPC must win every one
    accepted: tuple[float, ...] | None = None   # candidates that act with their own NMPC; None: accepted_candidates
    enabled: bool = True

    def check(self) -> None:
        if not self.candidates or any(not c > 0 for c in self.candidates):
            raise ValueError(f"AdaptationSettings.candidates: need stiffness factors > 0, got {self.candidates}")
        if self.nominal not in self.candidates:
            raise ValueError(f"AdaptationSettings.nominal: {self.nominal} is not one of the candidates "
                             f"{self.candidates}")
        if self.check_realizations < 1 or not self.check_duration > 0:
            raise ValueError(f"AdaptationSettings: check_duration must be > 0 and check_realizations >= 1, got "
                             f"{self.check_duration}, {self.check_realizations}")
        if self.accepted is not None and not set(self.accepted) <= set(self.candidates):
            raise ValueError(f"AdaptationSettings.accepted: {self.accepted} are not all candidates "
                             f"{self.candidates}")
        if not self.memory > 0:
            raise ValueError(f"AdaptationSettings.memory: must be > 0 s, got {self.memory}")
        for name in ("switch_margin", "start_time"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"AdaptationSettings.{name}: must be >= 0, got {getattr(self, name)}")


def accepted_candidates(params: SatelliteParams, settings: NMPCSettings | None = None,
                        adaptation: AdaptationSettings | None = None, sample_time: float = 0.01,
                        seed: int = 0) -> tuple[float, ...]:
    """The candidates whose own NMPC damps their own plant hypothesis better than the nominal NMPC (module
    docstring): for candidate c, run j = 0 .. check_realizations - 1 of check_duration s on the ROM of
    params.with_beam_stiffness(c) under closed_loop.paper_disturbances (vibration seeds seed + 51 + 10 j,
    seed + 52 + 10 j, sensor noise seed + 53 + 10 j), RMS tip over the run, worst beam (core.metrics.tip_rms);
    accepted if below the nominal NMPC's in every run. The nominal candidate is always accepted."""
    a = adaptation or AdaptationSettings()
    settings = settings or NMPCSettings()

    def rms(design: float, plant: float, j: int) -> float:
        nmpc = NMPCController(params.with_beam_stiffness(design), settings, sample_time)
        base = seed + 10 * j
        tips = closed_loop_tips(params.with_beam_stiffness(plant), nmpc, a.check_duration, (base + 51, base + 52),
                                base + 53)
        return metrics.tip_rms(tips)

    runs = range(a.check_realizations)
    return tuple(c for c in a.candidates
                 if c == a.nominal or all(rms(c, c, j) < rms(a.nominal, c, j) for j in runs))


def design_files(params: SatelliteParams, out_dir: str | Path, seed: int = 0) -> dict[str, Path]:
    """The design step of the adaptive_nmpc_controller FMU (fmus/registry.py): the default bank's
    accepted_candidates, written to `out_dir`/DESIGN_FILE as JSON {"candidates", "accepted", "check_duration",
    "check_realizations", "seed"}; {resource file name: path}."""
    a = AdaptationSettings()
    accepted = accepted_candidates(params, adaptation=a, seed=seed)
    path = Path(out_dir) / DESIGN_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"candidates": list(a.candidates), "accepted": list(accepted),
                                "check_duration": a.check_duration, "check_realizations": a.check_realizations,
                                "seed": seed}, indent=1))
    return {DESIGN_FILE: path}


def load_design(path: str | Path, adaptation: AdaptationSettings | None = None) -> AdaptationSettings:
    """`adaptation` (default: AdaptationSettings()) with the candidates and the accepted ones of a design file
    (design_files); raises ValueError naming the file for a malformed one."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
        candidates = tuple(float(c) for c in data["candidates"])
        accepted = tuple(float(c) for c in data["accepted"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not an adaptive NMPC design file ({type(exc).__name__}: {exc})") from exc
    settings = dataclasses.replace(adaptation or AdaptationSettings(), candidates=candidates, accepted=accepted)
    try:
        settings.check()
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc
    return settings


class _Candidate:
    """One candidate plant: its NMPC and the filter that tracks the plant under the applied commands."""

    def __init__(self, factor: float, params: SatelliteParams, settings: NMPCSettings, sample_time: float):
        self.factor = factor
        self.nmpc = NMPCController(params.with_beam_stiffness(factor), settings, sample_time)
        self.filter = self.nmpc.new_filter()
        self.reset()

    def reset(self) -> None:
        self.nmpc.reset()
        self.filter.reset()
        self.linearization = None
        self._held = {}               # step length -> the linearisation held over it (derived, not state)

    def negative_log_likelihood(self, y_m: np.ndarray) -> float:
        """1/2 (e^T S^-1 e + log det S) of the filter's prior innovation for the mapped measurement y_m."""
        f = self.filter
        e = y_m - f.C @ f.z - f.D @ f.u_held
        S = f.C @ f.P @ f.C.T + f.R
        L = np.linalg.cholesky(S)
        w = np.linalg.solve(L, e)
        return 0.5 * float(w @ w) + float(np.sum(np.log(np.diag(L))))

    def track(self, y, command: np.ndarray, dt: float) -> None:
        """The filter's update with y and prediction over dt with the applied command (the NMPC's policy of
        re-linearisation: when the posterior moves more than relinearize_tol from the last point)."""
        f, tolerance = self.filter, self.nmpc.settings.relinearize_tol
        z = f.update(y)
        if (self.linearization is None or tolerance <= 0
                or np.max(np.abs(z - self.linearization.point)) > tolerance):
            self.linearization = f.linearize()
            self._held = {}
        dm = self.linearization
        if abs(dt - dm.dt) > 1e-12 * dm.dt:
            if dt not in self._held:
                self._held[dt] = self.nmpc.model.resample(dm, dt)
            dm = self._held[dt]
        f.predict(command, dm)


class LikelihoodIdentifier:
    """The default identification (module docstring): each candidate's evidence L_i, the negative log-likelihood
    of its filter's innovations with exponential forgetting over `memory`; the candidate of least L takes over
    when it leads the one in force by `switch_margin`."""

    def __init__(self, candidates: list[_Candidate], adaptation: AdaptationSettings, sample_time: float):
        self.candidates = candidates
        self.margin = adaptation.switch_margin
        self._forget = math.exp(-sample_time / adaptation.memory)
        self._measurement = candidates[0].nmpc.model.measurement      # y -> y_m, the same for every model
        self.reset()

    def reset(self) -> None:
        self.evidence = np.zeros(len(self.candidates))

    def choose(self, t: float, y, command: np.ndarray, active: int) -> int:
        """The candidate in force after the measurements y at t (the filters' priors; `command` unused)."""
        y_m = self._measurement(y)
        self.evidence = self._forget * self.evidence + [c.negative_log_likelihood(y_m) for c in self.candidates]
        best = int(np.argmin(self.evidence))
        return best if self.evidence[active] - self.evidence[best] > self.margin else active

    def get_state(self) -> dict:
        return {"evidence": self.evidence.copy()}

    def set_state(self, state: dict) -> None:
        self.evidence = np.array(state["evidence"])


class AdaptiveNMPC(Controller):
    """NMPC on the most likely of a bank of candidate design models (module docstring).

    Args:
        params: the nominal satellite (ports, limits, sensor noise; candidate c is params.with_beam_stiffness(c)).
        settings: the NMPC settings of every candidate.
        adaptation: the bank, the evidence's memory and the switching rule.
        identifier: a factory `identifier(factors) -> object` of what names the candidate in force, given the
            candidates' stiffness factors; the object has `choose(t, y, command, active) -> index` (measurements
            y at t, the command held over the sample that ends at t, the index in force), `reset()`,
            `get_state()` and `set_state(state)`. Default: LikelihoodIdentifier; controllers/narx/identifier.py
            is the NARX-NND's model family as the identifier.
    """

    def __init__(self, params: SatelliteParams, settings: NMPCSettings | None = None,
                 adaptation: AdaptationSettings | None = None, sample_time: float = 0.01, identifier=None):
        super().__init__(params, sample_time)
        self.adaptation = a = adaptation or AdaptationSettings()
        a.check()
        settings = settings or NMPCSettings()
        factors = a.candidates if a.enabled else (a.nominal,)
        self.candidates = [_Candidate(c, params, settings, sample_time) for c in factors]
        accepted = (a.accepted if a.accepted is not None or not a.enabled
                    else accepted_candidates(params, settings, a, sample_time))
        self.accepted = tuple(c for c in factors if c == a.nominal or c in accepted)
        nominal = factors.index(a.nominal)
        # index of the candidate whose NMPC acts while candidate i is the active one
        self._acting = [i if c in self.accepted else nominal for i, c in enumerate(factors)]
        if not a.enabled:
            self.identifier = None
        elif identifier is None:
            self.identifier = LikelihoodIdentifier(self.candidates, a, sample_time)
        else:
            self.identifier = identifier(list(factors))
        self.reset()

    @property
    def factors(self) -> list[float]:
        return [c.factor for c in self.candidates]

    @property
    def active_factor(self) -> float:
        """The stiffness factor of the most likely candidate (the plant hypothesis in force)."""
        return self.candidates[self._active].factor

    @property
    def acting_factor(self) -> float:
        """The stiffness factor of the design model of the NMPC now acting."""
        return self.candidates[self._acting[self._active]].factor

    @property
    def switches(self) -> list[tuple[float, float]]:
        """(time [s], stiffness factor) of every change of the most likely candidate, in order."""
        return list(self._switches)

    def reset(self, seed: int | None = None) -> None:
        for c in self.candidates:
            c.reset()
        if self.identifier is not None:
            self.identifier.reset()
        self._active = self.factors.index(self.adaptation.nominal)
        self._switches = []
        self._command = np.zeros(self.n_pzt + 3)

    def step(self, t: float, dt: float, y) -> np.ndarray:
        if self.identifier is not None:
            best = self.identifier.choose(t, y, self._command, self._active)
            if t >= self.adaptation.start_time and best != self._active:
                if self._acting[best] != self._acting[self._active]:
                    acting = self.candidates[self._acting[best]]
                    acting.nmpc.continue_from(acting.filter.get_state(), self._command)
                self._active = best
                self._switches.append((t, self.candidates[best].factor))
        self._command = self.candidates[self._acting[self._active]].nmpc.step(t, dt, y)
        if self.identifier is not None:
            for c in self.candidates:
                c.track(y, self._command, dt)
        return self._command

    def get_state(self) -> dict:
        return {"active": self._active, "switches": list(self._switches), "command": self._command.copy(),
                "identifier": None if self.identifier is None else self.identifier.get_state(),
                "candidates": [{"nmpc": c.nmpc.get_state(), "filter": c.filter.get_state(),
                                "linearization": c.linearization} for c in self.candidates]}

    def set_state(self, state: dict) -> None:
        self._active = int(state["active"])
        self._switches = list(state["switches"])
        self._command = np.array(state["command"])
        if self.identifier is not None:
            self.identifier.set_state(state["identifier"])
        for c, s in zip(self.candidates, state["candidates"]):
            c.nmpc.set_state(s["nmpc"])
            c.filter.set_state(s["filter"])
            c.linearization, c._held = s["linearization"], {}
