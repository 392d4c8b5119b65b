"""Performance metrics of a recorded response (all SI; signals are 1-D arrays sampled at `time`).

The one definition of each metric: tuning (controllers/tuning.py), the tests, the run summaries
(cosim/runner.py) and the validation report (app/validation.py) call these functions.

The headline "RMS tip" that ranks controllers is `tip_rms`: the RMS over time of each beam's tip deflection,
and of those the worst beam,

    RMS_tip = max_i sqrt( (1/N) sum_k w_i(t_k)^2 )      [m]

(per beam, so that a beam the disturbance hit is not averaged away by a quiet one; the worst beam, so that a
controller cannot win by damping one beam and leaving another). `tip_rms_per_beam` gives the per-beam values
reported next to it; the peak tip (`tip_peak`) is the worst beam's too.
"""
from __future__ import annotations

import numpy as np


def rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x**2))) if x.size else float("nan")


def peak(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.max(np.abs(x))) if x.size else float("nan")


def tip_rms_per_beam(tips) -> np.ndarray:
    """RMS over time [m] of each column of `tips` (samples x beams, one tip deflection per beam)."""
    tips = np.asarray(tips, dtype=float)
    tips = tips.reshape(len(tips), -1)
    return np.sqrt(np.mean(tips**2, axis=0)) if tips.size else np.full(tips.shape[1], np.nan)


def tip_rms(tips) -> float:
    """The headline RMS tip deflection [m]: the worst beam's RMS over time (module doc)."""
    return float(np.max(tip_rms_per_beam(tips)))


def tip_peak(tips) -> float:
    """The worst beam's peak tip deflection max_i max_k |w_i(t_k)| [m]."""
    return peak(np.ravel(tips))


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


def saturation_time(time, commands, lower, upper, tol: float = 1e-9) -> float:
    """Time [s] during which any channel sits at its bound; sample k counts for the step [t_k, t_k+1)."""
    time = np.asarray(time, dtype=float)
    c = np.asarray(commands, dtype=float).reshape(len(time), -1)
    if len(time) < 2 or c.shape[1] == 0:
        return 0.0
    at = np.any((c <= np.asarray(lower) + tol) | (c >= np.asarray(upper) - tol), axis=1)
    return float(np.sum(np.diff(time)[at[:-1]]))


def attitude_angle(quaternions) -> np.ndarray:
    """Rotation angle [rad] of each attitude quaternion (rows q0..q3, scalar first) from the identity (target):
    theta = 2 atan2(|q_vec|, |q0|), in [0, pi]; exact for large errors, unlike the small-angle 2 |q_vec|."""
    q = np.atleast_2d(np.asarray(quaternions, dtype=float))
    return 2.0 * np.arctan2(np.linalg.norm(q[:, 1:], axis=1), np.abs(q[:, 0]))


def tip_metrics(time, x, band: float, reference=None) -> dict:
    """RMS and peak of a tip deflection [m], settling time into +-band [m] (from t = 0), and, given the
    open-loop response `reference`, the amplitude reductions 100 (1 - RMS/RMS_ref) and 100 (1 - peak/peak_ref)."""
    entry = {"rms_m": rms(x), "peak_m": peak(x), "settling_band_m": float(band),
             "settling_time_s": settling_time(time, x, band)}
    if reference is not None:
        entry["reduction_rms_percent"] = reduction_percent(entry["rms_m"], rms(reference))
        entry["reduction_peak_percent"] = reduction_percent(entry["peak_m"], peak(reference))
    return entry
