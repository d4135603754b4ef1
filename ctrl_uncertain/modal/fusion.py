"""Data fusion of a mode seen on several channels (paper eqs. 7–10, Fig. 4).

A mode excited by both actuators has one ωn and one η but its own modal
constant per channel. Both follow from the sweep rate γ(ω²) = Δθ/Δ(ω²), which
is the same on every channel, so the channels' Δθ are combined before eqs. 3–4
by inverse-variance weighting (maximum likelihood for Gaussian errors):

* eq. 7: the tangential component e_t of the nominal-fit residual relative to
  the circle maps to an angle error e_θ ≈ e_t / R;
* eq. 8: ν_θ = ν / R², with ν the variance of e_t;
* eq. 9: Δθ is a difference of two angles, so its variance is 2 ν / R² (the
  paper prints √2; a variance of a difference of independent errors has 2).
  Either constant is common to every channel and cancels in eq. 10;
* eq. 10: Δθ̂ = Σ_i (Δθ_i / ν_θ,i) / Σ_i (1 / ν_θ,i).

Large circles (the PZT's) get large weights, as the paper's Fig. 4 shows. The
common ωn and η then come from γ̂ (eqs. 3–4); each channel keeps its own
radius, hence its own b0 = 2 R_i ωn² η (eq. 5).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .circle import CircleFit, _parabolic_peak, sweep_rate

__all__ = ["FusedMode", "tangential_variance", "fuse_circle_fits"]


def tangential_variance(data, nominal, center: complex) -> float:
    """Variance ν of the nominal-fit error along the circle's tangent (eqs. 7–8).

    Parameters
    ----------
    data : array_like of complex
        Measured FRF values at the measured frequencies inside the band.
    nominal : array_like of complex
        Nominal curve at the same frequencies.
    center : complex
        Centre of the circle fitted to the mode.

    Returns
    -------
    float
        ``mean(e_t²)`` with ``e_t = Re(e · conj(t̂))``, ``t̂ = j (G_nom − c)/|G_nom − c|``.

    Raises
    ------
    ValueError
        If the arrays differ in length or hold fewer than 2 points.
    """
    data = np.asarray(data, dtype=complex)
    nominal = np.asarray(nominal, dtype=complex)
    if data.shape != nominal.shape or data.size < 2:
        raise ValueError("data: need matching arrays of at least 2 points")
    radial = nominal - center
    tangent = 1j * radial / np.abs(radial)
    e_t = (np.asarray(data - nominal) * np.conj(tangent)).real
    return float(np.mean(e_t**2))


@dataclass(frozen=True)
class FusedMode:
    """Common ωn and η of a mode and each channel's modal constant (eqs. 7–10).

    Parameters
    ----------
    wn : float
        Common natural frequency, rad/s.
    eta : float
        Common loss factor η (ζ = η/2).
    b0 : ndarray, shape (n_channels,)
        Modal constant per channel, 2 R_i ωn² η with each circle's sign (eq. 5).
    weights : ndarray, shape (n_channels,)
        Normalised inverse angle variances used in eq. 10 (sum to 1).
    omega_mid : ndarray
        Frequencies of the fused sweep rate, rad/s.
    gamma : ndarray
        Fused sweep rate γ̂(ω²) (Fig. 4).
    """

    wn: float
    eta: float
    b0: np.ndarray
    weights: np.ndarray
    omega_mid: np.ndarray
    gamma: np.ndarray

    @property
    def zeta(self) -> float:
        """Damping ratio ζ = η/2."""
        return 0.5 * self.eta


def fuse_circle_fits(fits: Sequence[CircleFit], variances: Sequence[float]) -> FusedMode:
    """Fuse the circle fits of one mode on several channels (eqs. 7–10).

    Parameters
    ----------
    fits : sequence of CircleFit
        One fit per channel, all on the same dense frequency grid.
    variances : sequence of float
        Tangential error variance ν_i of each channel (:func:`tangential_variance`).

    Returns
    -------
    FusedMode
        Common ωn, η and per-channel b0.

    Raises
    ------
    ValueError
        If the fits use different frequency grids, or a variance is not positive.

    Examples
    --------
    >>> import numpy as np
    >>> from ctrl_uncertain.modal.circle import circle_fit_mode
    >>> from ctrl_uncertain.modal.fusion import fuse_circle_fits
    >>> w = np.linspace(2.7e4, 3.3e4, 400)
    >>> g1 = 1e8 / (3e4**2 - w**2 + 0.03j * 3e4**2)
    >>> g2 = -4e8 / (3e4**2 - w**2 + 0.03j * 3e4**2)
    >>> fused = fuse_circle_fits([circle_fit_mode(w, g1), circle_fit_mode(w, g2)], [1.0, 1.0])
    >>> bool(np.allclose(fused.b0, [1e8, -4e8], rtol=1e-3))
    True
    """
    fits = list(fits)
    variances = np.asarray(variances, dtype=float)
    if not fits or variances.shape != (len(fits),):
        raise ValueError("variances: need one variance per circle fit")
    if np.any(~np.isfinite(variances)) or np.any(variances <= 0):
        raise ValueError(f"variances: must be positive and finite, got {variances}")
    # fits may select slightly different arcs: fuse on the common frequencies
    common = fits[0].omega
    for fit in fits[1:]:
        common = np.intersect1d(common, fit.omega)
    if common.size < 8:
        raise ValueError("fits: the channels' arcs share fewer than 8 frequencies")
    d_theta = []
    for fit in fits:
        idx = np.searchsorted(fit.omega, common)
        d_theta.append(np.diff(fit.theta[idx]))
    d_theta = np.array(d_theta)
    radii = np.array([fit.radius for fit in fits])
    inv_var = radii**2 / variances  # eq. 8: ν_θ = ν / R² (the factor of eq. 9 cancels)
    weights = inv_var / inv_var.sum()
    fused_d_theta = weights @ d_theta  # eq. 10
    omega_mid, _ = sweep_rate(common, np.zeros_like(common))
    gamma = fused_d_theta / np.diff(common**2)  # eq. 3
    k = int(np.argmax(np.abs(gamma)))
    w2_n, gamma_max = _parabolic_peak(omega_mid**2, np.abs(gamma), k)
    eta = 2.0 / (w2_n * gamma_max)  # eq. 4
    b0 = np.array([fit.sign * 2.0 * fit.radius * w2_n * eta for fit in fits])  # eq. 5
    return FusedMode(float(np.sqrt(w2_n)), float(eta), b0, weights, omega_mid, gamma)
