"""Performance metrics of a recorded response (all SI; signals are 1-D arrays sampled at `time`)."""
from __future__ import annotations

import numpy as np


def rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def peak(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x))) if x.size else float("nan")


def settling_time(time, x, band: float, start: float = 0.0) -> float:
    """First time after `start` from which |x| stays within `band` to the end; inf if it never settles."""
    time, x = np.asarray(time), np.abs(np.asarray(x))
    outside = np.nonzero((x > band) & (time >= start))[0]
    if outside.size == 0:
        return float(start)
    last = outside[-1]
    return float(time[last + 1]) if last + 1 < len(time) else float("inf")


def reduction_percent(controlled: float, uncontrolled: float) -> float:
    """Vibration amplitude reduction against open loop: 100 (1 - controlled / uncontrolled) [%]."""
    return float(100.0 * (1.0 - controlled / uncontrolled)) if uncontrolled > 0 else float("nan")


def control_effort(time, commands) -> float:
    """RMS of the command signals over time, summed over channels (e.g. V for PZT voltages)."""
    c = np.atleast_2d(np.asarray(commands, dtype=float).T).T
    return float(np.sqrt(np.mean(np.sum(c**2, axis=1)))) if c.size else 0.0


def saturation_fraction(commands, lower, upper, tol: float = 1e-9) -> float:
    """Fraction of samples in which any channel sits at its bound."""
    c = np.atleast_2d(np.asarray(commands, dtype=float))
    if c.size == 0:
        return 0.0
    at = (c <= np.asarray(lower) + tol) | (c >= np.asarray(upper) - tol)
    return float(np.mean(np.any(at, axis=1)))


def nrmse(reference, estimate) -> float:
    """||estimate - reference|| / ||reference - mean(reference)||: 0 is perfect, 1 is no better than the mean."""
    reference, estimate = np.asarray(reference, float), np.asarray(estimate, float)
    scale = np.linalg.norm(reference - reference.mean())
    return float(np.linalg.norm(estimate - reference) / scale) if scale > 0 else float("nan")
