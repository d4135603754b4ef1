"""Noise level of measured FRFs from the data alone, with no model to bias it.

Measured FRFs carry relative complex noise, ``F_l = G(jω_l) (1 + σ e_l)`` with
``E|e_l|² = 1``, independent from line to line. On the complex logarithm the noise is
additive, ``log F_l = log G(jω_l) + σ e_l + O(σ²)``, and a k-th order difference of
adjacent lines,

    D_l = Σ_{j=0..k} c_j log F_{l+j},    Σ_j c_j ω_{l+j}^m = 0  for m < k,        (N1)

(on an even grid ``c_j = (−1)^j C(k, j)``; in general the divided-difference weights)
cancels every polynomial of degree below k, so a smooth ``log G`` leaves only
``O((Δω/r)^k)`` with r the distance of the nearest pole or zero from the axis, while
the noise gives ``E|D_l|² = σ² Σ c_j²``. The estimate is the median of
``|D_l|² / Σ c_j²`` divided by ln 2 (the median of an exponential variable of mean 1:
``|D_l|²`` is exponential for complex Gaussian e), which ignores the few lines where a
sharp resonance or anti-resonance does not cancel. Those can only raise the estimate,
so of the orders k = 2 … 6 the smallest estimate is taken (the least contaminated one).
No model is fitted, so no model error (unlisted modes, a too-low order) can be taken
for noise — unlike the residual of a fit, which is what it replaces.

Ratios of lines to the stencil's first line are used instead of the logs themselves,
``Σ c_j log(F_{l+j}/F_l)`` (the weights sum to 0), so that no phase unwrapping is needed.
"""

from __future__ import annotations

import numpy as np

from .._validation import as_finite_array, check_frequencies

__all__ = ["estimate_noise"]

_ORDERS = (2, 3, 4, 5, 6)


def _difference_weights(omega: np.ndarray, k: int) -> np.ndarray:
    """Weights (L − k, k + 1) of the k-th divided difference on every stencil, unit norm."""
    windows = np.lib.stride_tricks.sliding_window_view(omega, k + 1)
    centre = windows.mean(axis=1, keepdims=True)
    scale = windows[:, -1:] - windows[:, :1]
    x = (windows - centre) / scale  # well-conditioned local coordinate
    # c_j = 1 / Π_{i≠j} (x_j − x_i): annihilates polynomials of degree < k (eq. N1)
    diff = x[:, :, None] - x[:, None, :]
    diff[:, np.arange(k + 1), np.arange(k + 1)] = 1.0
    c = 1.0 / np.prod(diff, axis=2)
    return c / np.linalg.norm(c, axis=1, keepdims=True)


def _estimate_order(omega: np.ndarray, frf: np.ndarray, k: int) -> np.ndarray:
    """Median-based σ of every response (leading axes of ``frf``) at difference order k."""
    c = _difference_weights(omega, k)  # (M, k + 1)
    windows = np.lib.stride_tricks.sliding_window_view(frf, k + 1, axis=-1)  # (..., M, k+1)
    ratio = windows / windows[..., :1]
    d = np.einsum("...mj,mj->...m", np.log(ratio), c)  # eq. N1, Σ c_j = 0
    return np.sqrt(np.median(np.abs(d) ** 2, axis=-1) / np.log(2.0))


def estimate_noise(data, omega=None) -> np.ndarray:
    """Relative noise level σ of measured FRFs, from the data alone (eq. N1).

    Parameters
    ----------
    data : FRFBatch or array_like of complex, shape (..., L)
        The measured responses; an :class:`~ctrl_uncertain.frf.FRFBatch` gives one level
        per plant and channel.
    omega : array_like, shape (L,), optional
        Frequencies in rad/s; required for an array, taken from the batch otherwise.

    Returns
    -------
    ndarray, shape (...) or (P, ny, nu)
        The relative RMS noise level σ of each response (``F = G (1 + σ e)``,
        ``E|e|² = 1``): 0.005 for 0.5 % noise.

    Raises
    ------
    ValueError
        If ``omega`` is missing or invalid, the data hold a zero or a non-finite value, or
        there are fewer than 16 frequencies.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> w = np.linspace(100.0, 1e4, 2000)
    >>> g = 1e6 / ((1j * w) ** 2 + 2 * 0.02 * 3e3 * 1j * w + 3e3**2)
    >>> e = (rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size)) / np.sqrt(2)
    >>> bool(abs(estimate_noise(g * (1 + 0.01 * e), w) / 0.01 - 1) < 0.1)
    True
    """
    from .frf import FRFBatch

    if isinstance(data, FRFBatch):
        omega, frf = data.omega, data.frf
    else:
        if omega is None:
            raise ValueError("omega: needed when data is an array")
        frf = as_finite_array(data, "data", dtype=complex)
    omega = check_frequencies(omega, "omega", min_points=16)
    if frf.shape[-1] != omega.size:
        raise ValueError(f"data: {frf.shape[-1]} lines for {omega.size} frequencies")
    if np.any(frf == 0):
        raise ValueError("data: a response is exactly zero at some line (no relative noise)")
    return np.min([_estimate_order(omega, frf, k) for k in _ORDERS], axis=0)
