"""Fair baseline tuning: a documented PD gain sweep on the same scenario the NMPC is judged on.

The scenario is the paper's sudden impact (Section V.A): a rectangular force pulse of `amplitude` [N] (paper
5-20 N) lasting params.disturbances.impulse_duration (0.01 s) at the tip force station of beam 1, on the ROM plant
with sensor noise. The score is the headline RMS tip of core/metrics.py: the RMS over time of each beam's tip
deflection, worst beam.
"""
from __future__ import annotations

import itertools
from dataclasses import asdict, replace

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
