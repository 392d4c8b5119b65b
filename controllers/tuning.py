"""Fair baseline tuning: a documented PD gain sweep on the same scenario the NMPC is judged on.

The scenario is the paper's sudden impact (Section V.A): a rectangular force pulse of `amplitude` [N] (paper
5-20 N) lasting params.disturbances.impulse_duration (0.01 s) at the tip force station of beam 1, on the ROM plant
with sensor noise. The score is the headline RMS tip of core/metrics.py: the RMS over time of each beam's tip
deflection, worst beam.
"""
from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass, replace

import numpy as np

from flexsat.core import metrics
from flexsat.plant.disturbances import DisturbanceSet, Impulse
from flexsat.core.params import SatelliteParams
from flexsat.plant.rom_plant import ROMPlant

from .closed_loop import Trajectory, simulate
from .pd import PDController, PDGains

# The sweep grid (docs/nmpc.md lists the result): collocated PZT rate and position gains, attitude PD pairs.
PZT_KD = (0.1, 0.3, 0.6, 1.0, 2.0, 5.0)
PZT_KP = (0.0, 0.5)
ATTITUDE = ((0.5, 1.5), (2.0, 3.0), (0.2, 0.5), (5.0, 8.0))

# The best point of that sweep (20 N impulse, 3 s, ROM with sensor noise; docs/nmpc.md), the PD that every
# controller comparison uses. tests/test_nmpc.py re-runs the sweep and checks it is still the best.
SWEPT_BEST_PD = PDGains(pzt_kd=2.0, pzt_kp=0.0, attitude_kp=2.0, attitude_kd=3.0)
SWEPT_BEST_PD_OPTIONS = asdict(SWEPT_BEST_PD)     # the same gains as options of the pd_controller FMU


def impulse_disturbance(params: SatelliteParams, amplitude: float = 20.0, start: float = 0.1) -> DisturbanceSet:
    return DisturbanceSet([Impulse("beam1.force1", amplitude, start, params.disturbances.impulse_duration)])


def tip_rms(tr: Trajectory, params: SatelliteParams) -> float:
    """The headline RMS tip of a closed-loop run: the worst beam's RMS tip deflection [m] (core.metrics.tip_rms)."""
    return metrics.tip_rms(np.column_stack([tr.output(f"beam{i + 1}.tip_deflection")
                                            for i in range(len(params.beams))]))


def run_impulse(params: SatelliteParams, controller, duration: float, amplitude: float = 20.0,
                seed: int = 1) -> Trajectory:
    return simulate(ROMPlant(params, seed=seed), controller, duration, 0.01,
                    impulse_disturbance(params, amplitude))


def pd_gain_sweep(params: SatelliteParams, duration: float, amplitude: float = 20.0,
                  pzt_kd=PZT_KD, pzt_kp=PZT_KP, attitude=ATTITUDE) -> list[tuple[PDGains, float]]:
    """(gains, tip RMS [m]) for every grid point, best first."""
    results = []
    for kd, kp, (akp, akd) in itertools.product(pzt_kd, pzt_kp, attitude):
        gains = replace(PDGains(), pzt_kd=kd, pzt_kp=kp, attitude_kp=akp, attitude_kd=akd)
        tr = run_impulse(params, PDController(params, gains), duration, amplitude)
        results.append((gains, tip_rms(tr, params)))
    return sorted(results, key=lambda r: r[1])


# --- PD tuned on its effort: the Pareto front of RMS tip against RMS voltage (docs/baselines.md) -------------------
# The scenario of the controller comparisons (the validation's closed loop): a 10 N impulse, 4 s, on the ROM with
# sensor noise. The saturation limit: at most 10 % of the samples with a patch voltage at a bound.
PARETO_AMPLITUDE = 10.0      # [N]
PARETO_DURATION = 4.0        # [s]
PARETO_SATURATION_LIMIT = 0.10
PARETO_KD = (0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5, 0.7, 1.0, 1.5, 2.0)
PARETO_KP = (0.0, 0.5)
PARETO_FILTER = (0.02, 0.04, 0.08)


@dataclass(frozen=True)
class ParetoPoint:
    """One PD of the sweep: its gains, RMS tip [m] (worst beam), RMS voltage [V] over every patch and sample, and
    the fraction of samples with a patch voltage at a bound."""
    gains: PDGains
    rms_tip_m: float
    rms_voltage_v: float
    saturation_fraction: float


def pd_effort_sweep(params: SatelliteParams, duration: float = PARETO_DURATION, amplitude: float = PARETO_AMPLITUDE,
                    pzt_kd=PARETO_KD, pzt_kp=PARETO_KP, filters=PARETO_FILTER,
                    attitude=(SWEPT_BEST_PD.attitude_kp, SWEPT_BEST_PD.attitude_kd)) -> list[ParetoPoint]:
    """Every grid point (PZT gains and derivative filter; the attitude PD of the swept-best PD) scored on the
    impulse scenario."""
    lower, upper = params.voltage_bounds()
    points = []
    for kd, kp, tf in itertools.product(pzt_kd, pzt_kp, filters):
        gains = PDGains(pzt_kp=kp, pzt_kd=kd, attitude_kp=attitude[0], attitude_kd=attitude[1], derivative_filter=tf)
        tr = run_impulse(params, PDController(params, gains), duration, amplitude)
        voltages = tr.commands[:-1, :params.n_patches]
        points.append(ParetoPoint(gains, tip_rms(tr, params), metrics.rms(voltages),
                                  metrics.saturation_fraction(voltages, lower, upper)))
    return points


def pareto_front(points: list[ParetoPoint]) -> list[ParetoPoint]:
    """The points no other point beats in both RMS tip and RMS voltage (<= in both, < in one), by RMS voltage."""
    def dominated(p):
        return any(q.rms_tip_m <= p.rms_tip_m and q.rms_voltage_v <= p.rms_voltage_v
                   and (q.rms_tip_m < p.rms_tip_m or q.rms_voltage_v < p.rms_voltage_v) for q in points)
    return sorted((p for p in points if not dominated(p)), key=lambda p: p.rms_voltage_v)


def pareto_choice(points: list[ParetoPoint], saturation_limit: float = PARETO_SATURATION_LIMIT) -> ParetoPoint:
    """The lowest RMS tip on the Pareto front among the points within the saturation limit."""
    allowed = [p for p in pareto_front(points) if p.saturation_fraction <= saturation_limit]
    if not allowed:
        raise ValueError(f"no PD of the sweep stays within {100 * saturation_limit:g} % of samples at a bound")
    return min(allowed, key=lambda p: p.rms_tip_m)


# The choice of that sweep (tests/test_baselines.py re-runs it and checks it is still the choice): k_d = 0.7 with a
# 40 ms filter, 5.67 mm RMS tip at 25.8 V RMS and 8.3 % of samples at a bound (the swept-best PD: 5.26 mm, 90 V,
# 97.5 %).
PARETO_PD = PDGains(pzt_kp=0.0, pzt_kd=0.7, attitude_kp=SWEPT_BEST_PD.attitude_kp,
                    attitude_kd=SWEPT_BEST_PD.attitude_kd, derivative_filter=0.04)
PARETO_PD_OPTIONS = asdict(PARETO_PD)
