"""The case table: which numbers each case of a sweep runs with (docs/sweeps.md, "Cases and seeds").

Draws with a distribution fill a table of `samples` rows (with no such draw, the rows differ only in their
seed: noise replicates); value lists form a grid (the product of the lists);
every grid point runs with the same rows (common random numbers: a difference between grid points comes from
the grid, not from the draw), on every system file. Row k is drawn by the inverse distribution function from
u_k in (0, 1)^d:

    monte-carlo       u_k independent uniform, from numpy's PCG64 seeded with the sweep seed
    latin-hypercube   u_k from scipy.stats.qmc.LatinHypercube (one point in each of `samples` strata per axis)

    uniform [a, b]            x = a + u (b - a)
    log_uniform [a, b]        x = a (b / a)^u
    normal [m, s], [lo, hi]   x = m + s Phi^-1(Phi(alpha) + u (Phi(beta) - Phi(alpha))),
                              alpha = (lo - m) / s, beta = (hi - m) / s   (truncated normal)

Case seed: the scenario seed of sample k is the first 31 bits of numpy SeedSequence([seed, k]).generate_state(1),
the same on every grid point and system. Nothing depends on the workers, their number or their order.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy import stats
from scipy.stats import qmc

from .spec import Draw, SweepSpec


@dataclass(frozen=True)
class Case:
    id: int                     # 0 .. n-1, system-major, then grid point, then sample
    system: int                 # index into SweepSpec.systems
    sample: int                 # row of the drawn table
    grid_point: int
    values: dict                # Variation.column -> the drawn number (a factor for factor entries)
    seed: int                   # the case's scenario seed


def inverse_cdf(draw: Draw, u: np.ndarray) -> np.ndarray:
    """The draw's quantile function at u in (0, 1) (see the module doc)."""
    a, b = draw.args
    if draw.kind == "uniform":
        return a + u * (b - a)
    if draw.kind == "log_uniform":
        return a * (b / a) ** u
    if draw.kind == "normal":
        lo, hi = (draw.truncate[0] - a) / b, (draw.truncate[1] - a) / b
        return stats.truncnorm.ppf(u, lo, hi, loc=a, scale=b)
    raise ValueError(f"{draw.kind}: not a continuous draw")


def unit_table(n: int, d: int, seed: int, method: str) -> np.ndarray:
    """n points in (0, 1)^d (see the module doc)."""
    if d == 0:
        return np.zeros((n, 0))
    if method == "latin-hypercube":
        return qmc.LatinHypercube(d=d, seed=np.random.default_rng(seed)).random(n)
    return np.random.default_rng(seed).random((n, d))


def case_seed(seed: int, sample: int) -> int:
    return int(np.random.SeedSequence([seed, sample]).generate_state(1)[0] >> 1)


def case_table(spec: SweepSpec) -> list[Case]:
    """Every case of the sweep, in id order."""
    continuous = [v for v in spec.variations if not v.draw.is_grid]
    grid = [v for v in spec.variations if v.draw.is_grid]
    n_samples = spec.samples
    u = unit_table(n_samples, len(continuous), spec.seed, spec.method)
    drawn = [inverse_cdf(v.draw, u[:, j]) for j, v in enumerate(continuous)]
    points = list(itertools.product(*[v.draw.args for v in grid]))
    cases = []
    for s in range(len(spec.systems)):
        for g, point in enumerate(points):
            for k in range(n_samples):
                values = {v.column: float(drawn[j][k]) for j, v in enumerate(continuous)}
                values.update({v.column: x for v, x in zip(grid, point)})
                ordered = {v.column: values[v.column] for v in spec.variations}
                cases.append(Case(len(cases), s, k, g, ordered, case_seed(spec.seed, k)))
    return cases
