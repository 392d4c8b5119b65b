"""Figures of the validation report, rendered by matplotlib (Agg, no display) to PNG bytes.

Each function takes plain arrays (SI units) and returns PNG bytes; app/report.py embeds them in the HTML.
`mode_shapes` is the paper's Fig. 4; `panels` draws time histories (ROM vs truth, and the paper's Fig. 5-8:
modal coefficients and PZT modal forces of two controllers); `amplitude_sweep` the ROM's validity limit.
"""
from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from flexsat.plant.modes import SteppedBeamModes  # noqa: E402


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def mode_shapes(modes: SteppedBeamModes, count: int = 4) -> bytes:
    """Fig. 4: psi_s(y) of the clamped-free beam (plant/modes.py), scaled to unit tip deflection."""
    y = np.linspace(0.0, modes.length, 201)
    psi = modes.psi(y)[:, :count]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for s in range(psi.shape[1]):
        ax.plot(y, psi[:, s] / psi[-1, s], label=f"mode {s + 1}, {modes.frequencies_hz[s]:.3g} Hz")
    ax.axhline(0, color="0.7", lw=0.5)
    ax.set(xlabel="station y [m]", ylabel="psi / psi(L)", title="Clamped-free mode shapes")
    ax.legend(fontsize=8)
    return _png(fig)


def panels(time, rows: list[tuple[str, dict[str, np.ndarray]]], title: str) -> bytes:
    """One panel per (ylabel, {label: signal}) row, sharing the time axis [s]."""
    fig, axes = plt.subplots(len(rows), 1, figsize=(6.5, 1.9 * len(rows)), sharex=True, squeeze=False)
    for ax, (ylabel, curves) in zip(axes[:, 0], rows):
        for label, values in curves.items():
            ax.plot(time, values, lw=1.0, label=label)
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    return _png(fig)


def amplitude_sweep(amplitudes, errors: dict[str, np.ndarray], limit: float, xlabel: str, title: str) -> bytes:
    """Error measures against disturbance amplitude (log-log), with the tolerance as a line."""
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for label, values in errors.items():
        ax.loglog(amplitudes, values, "o-", label=label)
    ax.axhline(limit, color="k", ls="--", lw=0.8, label=f"tolerance {limit:g}")
    ax.set(xlabel=xlabel, ylabel="NRMSE ROM vs truth", title=title)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _png(fig)
