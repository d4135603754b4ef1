"""Aliased modes of sampled data: a continuous mode above the Nyquist frequency (§III.B).

Through a zero-order hold of hold time h (``Measurement.hold_time``) a continuous pole
``λ = −σ + jωd`` becomes the z-domain pole ``e^{λh}``, whose angle ``ωd h`` is only known
modulo 2π. In the data (frequencies below π/h) the mode therefore shows at the apparent
damped frequency ``ωa ∈ (0, π/h)`` with the same decay rate σ,

    ωd = (n + 1) π/h − ωa   for odd n,      ωd = n π/h + ωa   for even n,          (A1)

where the image index ``n = floor(ωd h / π)`` says in which band ``(nπ/h, (n + 1)π/h)``
the continuous mode lies (n = 0: an ordinary mode, ωd = ωa). The ZOH image of the
continuous mode (eqs. Z1–Z3 of :mod:`ctrl_uncertain.modal.polish`) has the same poles
as an ordinary mode at ωa but another numerator, so a mode declared as an alias
(:attr:`~ctrl_uncertain.modal.spec.ModeSpec.alias`) is fitted as the continuous mode, with a
physical ωn, ζ and modal constant.
"""

from __future__ import annotations

import numpy as np

__all__ = ["alias_index", "apparent_pole", "continuous_pole"]


def alias_index(wd, hold_time: float) -> np.ndarray:
    """Image index ``n = floor(ωd h / π)`` of continuous damped frequencies (eq. A1).

    Parameters
    ----------
    wd : array_like
        Damped frequencies ``ωn √(1 − ζ²)`` in rad/s.
    hold_time : float
        Hold time h in s.

    Returns
    -------
    ndarray of int
        0 below the Nyquist frequency π/h, 1 between π/h and 2π/h, ...
    """
    return np.floor(np.asarray(wd, float) * hold_time / np.pi).astype(int)


def _polar(wd, sigma):
    wn = np.hypot(wd, sigma)
    return wn, sigma / wn


def apparent_pole(wn, zeta, hold_time: float) -> tuple[np.ndarray, np.ndarray]:
    """(ωn, ζ) of the ordinary mode with the same z-domain pole (eq. A1, folded).

    Parameters
    ----------
    wn, zeta : array_like
        Continuous natural frequencies (rad/s) and damping ratios (ζ < 1).
    hold_time : float
        Hold time h in s.

    Returns
    -------
    wn_a, zeta_a : ndarray
        Apparent natural frequency and damping ratio (same decay rate σ = ζωn).
    """
    wn, zeta = np.asarray(wn, float), np.asarray(zeta, float)
    sigma, wd = zeta * wn, wn * np.sqrt(1.0 - zeta**2)
    period = 2.0 * np.pi / hold_time
    folded = np.mod(wd, period)
    wa = np.where(folded > 0.5 * period, period - folded, folded)  # eq. A1 inverted
    return _polar(wa, sigma)


def continuous_pole(wn_a, zeta_a, alias: int, hold_time: float) -> tuple[float, float]:
    """(ωn, ζ) of the continuous mode of image ``alias`` behind an apparent pole (eq. A1).

    Parameters
    ----------
    wn_a, zeta_a : float
        Apparent natural frequency (rad/s, below π/h) and damping ratio.
    alias : int
        Image index n ≥ 0 (0 returns the apparent pole unchanged).
    hold_time : float
        Hold time h in s.

    Returns
    -------
    wn, zeta : float
        The continuous mode, ``ωd ∈ (nπ/h, (n + 1)π/h)``, same σ.

    Raises
    ------
    ValueError
        If ``alias`` is negative or the apparent pole is overdamped.

    Examples
    --------
    >>> import numpy as np
    >>> h = 1 / 50.4e3
    >>> wn, zeta = continuous_pole(2 * np.pi * 6.4e3, 0.1, 1, h)
    >>> wa, za = apparent_pole(wn, zeta, h)
    >>> bool(np.isclose(wa, 2 * np.pi * 6.4e3) and np.isclose(za, 0.1))
    True
    """
    if int(alias) != alias or alias < 0:
        raise ValueError(f"alias: expected an integer >= 0, got {alias!r}")
    if not zeta_a < 1.0:
        raise ValueError(f"zeta_a: an overdamped pole has no image, got {zeta_a!r}")
    sigma, wa = zeta_a * wn_a, wn_a * np.sqrt(1.0 - zeta_a**2)
    half = np.pi / hold_time
    wd = (alias + 1) * half - wa if alias % 2 else alias * half + wa  # eq. A1
    wn, zeta = _polar(wd, sigma)
    return float(wn), float(zeta)
