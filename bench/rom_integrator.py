"""Benchmark: the ROM's ETDRK4 integrator against classical RK4 (baseline) at the same accuracy.

Both integrate the same undamped free response (3 and 12 modes per beam) for 1 s. RK4's step is the largest of
a halving sequence that reaches the accuracy ETDRK4 gets with one 10 ms step per communication step, measured
against a reference (RK4 at 1e-5 s). Prints wall time per simulated second and the ratio RK4 / ETDRK4.

    python bench/rom_integrator.py
"""
from __future__ import annotations

import time

import numpy as np

from flexsat.core.params import default_params
from flexsat.plant.rom import CoupledROM


def rk4(rom, x, h, n):
    u, d = np.zeros(rom.n_u), np.zeros(rom.n_d)
    f = rom.dynamics
    for _ in range(n):
        k1 = f(x, u, d)
        k2 = f(x + 0.5 * h * k1, u, d)
        k3 = f(x + 0.5 * h * k2, u, d)
        k4 = f(x + h * k3, u, d)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def main():
    np.seterr(all="ignore")  # RK4 diverges at the larger trial steps: that is what the halving finds
    print(f"{'modes/beam':>10} {'ETDRK4 [s/s]':>13} {'RK4 step [s]':>13} {'RK4 [s/s]':>10} {'ratio RK4/ETD':>14}")
    for n_modes in (3, 12):
        p = default_params(n_modes=n_modes)
        for b in p.beams:
            b.damping_ratio = 0.0
        rom = CoupledROM(p)
        x0 = rom.initial_state(modal=1e-3 * np.ones(rom.n_q), rate=[0.02, 0.0, 0.0])
        zero_u, zero_d = np.zeros(rom.n_u), np.zeros(rom.n_d)
        ref = rk4(rom, x0, 1e-5 if n_modes == 3 else 2e-5, 100000 if n_modes == 3 else 50000)
        rom.integrate(x0, zero_u, zero_d, 0.01)  # build the exponential operators outside the timing
        x_etd, t_etd = timed(lambda: rom.integrate(x0, zero_u, zero_d, 1.0, max_step=0.01))
        target = max(np.abs(x_etd - ref).max(), 1e-12)
        h = 0.01
        while True:
            n = int(round(1.0 / h))
            x_rk, t_rk = timed(lambda: rk4(rom, x0, h, n))
            if np.all(np.isfinite(x_rk)) and np.abs(x_rk - ref).max() <= target:
                break
            h /= 2
        print(f"{n_modes:>10} {t_etd:>13.4f} {h:>13.2e} {t_rk:>10.4f} {t_rk / t_etd:>14.1f}")


if __name__ == "__main__":
    main()
