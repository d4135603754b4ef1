"""Shared figure helpers: Hz axes, plant colours."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plant_colors", "new_figure", "hz", "db", "phase_deg"]

TWO_PI = 2.0 * np.pi


def plant_colors(n: int):
    """``n`` distinguishable colours (viridis), one per plant."""
    return plt.cm.viridis(np.linspace(0.0, 0.9, max(n, 1)))


def new_figure(nrows: int, ncols: int = 1, *, figsize=None, sharex=True):
    """A figure with a grid of axes, constrained layout."""
    fig, axes = plt.subplots(
        nrows, ncols, figsize=figsize, sharex=sharex, squeeze=False, layout="constrained"
    )
    return fig, axes


def hz(omega):
    """rad/s to Hz."""
    return np.asarray(omega) / TWO_PI


def db(values):
    """Magnitude in dB."""
    return 20.0 * np.log10(np.maximum(np.abs(values), np.finfo(float).tiny))


def phase_deg(values):
    """Unwrapped phase in degrees of curves ``values[..., L]``, all on one branch.

    The common starting phase (circular mean of the first values) is put in
    (-270, 90] deg, so a rigid-body response starts at -180 deg rather than
    jumping between +180 and -180 from plant to plant; each curve is then shifted
    by whole turns to start within 180 deg of it.
    """
    phase = np.unwrap(np.angle(values), axis=-1)
    first = phase[..., :1]
    ref = np.angle(np.sum(np.exp(1j * first)))
    if ref > np.pi / 2:
        ref -= 2.0 * np.pi
    phase = phase - 2.0 * np.pi * np.round((first - ref) / (2.0 * np.pi))
    return np.degrees(phase)
