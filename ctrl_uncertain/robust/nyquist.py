"""Nyquist stability and stability margins from a loop measured on a finite band.

Sign convention
---------------
The package's controllers act by ``u = +K y`` (``sign=+1``, the positive-feedback LFT
convention of :func:`control.h2syn`); ``sign=−1`` is ``u = −K y`` (the
:func:`control.feedback` convention).  With the plant ``y = G u + d`` (``G = [G_vcm,
G_pzt]``), the loop is ``y = sign·G K y + d``, so the **return ratio** (the loop
transfer in the standard negative-feedback form) and the sensitivity are

    L = −sign · (G_vcm K_vcm + G_pzt K_pzt),      S = 1 / (1 + L),      T = 1 − S.   (N1)

For ``sign=+1``: ``L = −G K`` and ``S = 1/(1 − G K)``.

Counting closed-loop unstable poles (argument principle)
--------------------------------------------------------
With the open-loop characteristic polynomial ``φ_ol = det(sI − A_G) det(sI − A_K)`` and
the closed-loop one ``φ_cl = det(sI − A_cl)``, the state-space interconnection gives
``1 + L = φ_cl / φ_ol`` (both of degree ``n``).  For a real polynomial with ``n₋``
roots in the open left half-plane and ``n₊`` in the right, none on the axis, the phase
of ``p(jω)`` changes by ``(π/2)(n₋ − n₊)`` as ω runs over ``[0, ∞)``.  The ``m`` open-loop
poles at ``s = 0`` (the rigid body's double integrator, controller integrators) are
moved to ``−ε`` (the Nyquist contour's indentation passes them on the right, so they
count as stable); on ``[0, ε']`` the loop ``≈ c/(jω + ε)^m`` is large and turns by
``−mπ/2``.  Subtracting gives the count used here::

    Z = P + m/2 − (1/π) Δ_{ω ∈ (0⁺, ω_top]} arg(1 + L(jω))                          (N2)

with ``Z`` the closed-loop poles in the open right half-plane, ``P`` the open-loop ones
(the controller's unstable poles plus any unstable plant poles, the poles at 0
excluded).  In discrete time the contour is the unit circle, ``z = e^{jωT}``,
ω ∈ ``[0, π/T]``; a polynomial with ``n_in`` roots inside turns by ``π n_in`` over that
half circle, poles at ``z = 1`` are moved inside, and (N2) holds as it stands, with
``Z`` and ``P`` counted outside the unit circle and ``ω_top = π/T``.

On a measured FRF the loop is known only on ``[ω₁, ω_L]``.  What is assumed outside:

* **below the band** the plant follows its low-frequency asymptote, ``G_j ≈ a_j /
  (jω)^{r_j}`` (the rigid body ``b/s²`` on the VCM, ``r = 2``; a static gain on the PZT,
  ``r = 0``), ``a_j`` fitted to the lowest octave of the data; the controller is known
  exactly.  The loop is evaluated on a logarithmic grid from ``ω_lo`` (three decades
  below ``ω₁`` and below every non-zero controller pole and zero) up to ``ω₁``; at
  ``ω_lo``, ``L ≈ c/(jω)^m`` with ``c`` real, so ``arg(1 + L(0⁺)) = (k − m/2)π`` for an
  integer ``k``: the change over ``(0⁺, ω_lo]`` is the difference from the nearest
  such value, and ``m`` is read from the slope of ``|L|`` there;
* **above the band**, continuous time: ``|L| < 1`` up to ∞, so ``1 + L`` stays in the
  right half-plane and its phase returns from ``arg(1 + L(jω_L))`` to
  ``arg(1 + L(j∞)) = 0`` without a turn (a loop gain ≥ 1 at the top of the band
  violates this, and is reported).  Discrete time: between the top of the band and the
  Nyquist frequency (a sampled FRF normally stops just below it) the locus goes straight
  to the real axis, which a real rational loop reaches at ``z = −1``: ``1 + L = x + jy``
  at ``ω_L`` ends at ``x`` (arg 0 if ``x > 0``, ``π·sign(y)`` if ``x < 0``).  With
  ``|L(ω_L)| < 1`` both rules give the same count; the discrete one also catches a
  loop that is unstable at the Nyquist frequency (a pole near ``z = −1``).  A loop gain
  ≥ 1 at the top of the band is reported, since the count then rests on the unmeasured
  gap.

The count is an integer when these hold; its distance to the nearest integer, a loop
gain ≥ 1 at the band top, a phase step above π/2 between two grid points (the grid is
too coarse where the locus passes close to −1) and a low-frequency loop gain below 2
(the count then depends on the assumed plant below the band) are reported as notes.

Margins (all crossings)
-----------------------
Gain crossovers ``|L| = 1`` (log-log interpolation), with phase margins
``PM_i = arg L + 180°`` wrapped to (−180°, 180°]; phase crossovers where ``L`` crosses
the negative real axis (``Im L`` changes sign, ``Re L < 0`` at the interpolated point),
with gain margins ``GM_i = −20 log10 |L|`` (negative where the loop gain is above 1:
a gain *reduction* margin of a conditionally stable loop).  The margins of the loop
are ``min |PM_i|`` and ``min |GM_i|``: the smallest phase or gain change that moves the
locus onto −1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LoopMargins", "NyquistCount", "loop_margins", "low_grid", "nyquist_count"]


@dataclass(frozen=True)
class NyquistCount:
    """Closed-loop unstable poles from the argument principle (eq. N2).

    Parameters
    ----------
    unstable : int
        ``Z``: closed-loop poles in the open right half-plane (continuous) or outside
        the unit circle (discrete).
    open_loop_unstable : int
        ``P``, the open-loop unstable poles (integrators excluded).
    integrators : int
        ``m``, open-loop poles at ``s = 0`` / ``z = 1`` (from the loop's low-frequency slope).
    phase_change : float
        ``Δ arg(1 + L)`` over ``(0⁺, ω_top]`` in rad, tails included.
    residual : float
        Distance of the real-valued count to the nearest integer (0 when the assumptions
        hold exactly).
    notes : tuple of str
        Violated or doubtful assumptions (empty when none).

    Examples
    --------
    >>> NyquistCount(0, 0, 3, 1.5 * np.pi, 0.0, ()).stable
    True
    """

    unstable: int
    open_loop_unstable: int
    integrators: int
    phase_change: float
    residual: float
    notes: tuple

    @property
    def stable(self) -> bool:
        """``Z = 0``."""
        return self.unstable == 0


def nyquist_count(
    loop, low_omega, low_loop, open_loop_unstable: int = 0, discrete: bool = False
) -> NyquistCount:
    """Count closed-loop unstable poles from a loop known on a band (module docstring).

    Parameters
    ----------
    loop : array_like, shape (L,)
        Return ratio ``L`` (eq. N1) on the measured band, increasing frequency.
    low_omega : array_like, shape (M,)
        Increasing frequencies below the band, from ``ω_lo`` (e.g. :func:`low_grid`).
    low_loop : array_like, shape (M,)
        ``L`` at ``low_omega``, from the low-frequency plant asymptote and the exact
        controller; ``M ≥ 2`` (the first two points give the integrator count).
    open_loop_unstable : int, optional
        ``P``, open-loop poles in the right half-plane / outside the unit circle,
        integrators excluded.
    discrete : bool, optional
        A discrete loop (``z = e^{jωT}``): the locus is closed to the real axis at the
        Nyquist frequency (module docstring) rather than by ``|L| < 1``.

    Returns
    -------
    NyquistCount
        ``Z``, the integrator count, the phase change and any notes.

    Raises
    ------
    ValueError
        If the arrays are not finite 1-d, ``low_loop`` has fewer than two points, or
        ``open_loop_unstable`` is negative.

    Examples
    --------
    A loop ``k/(s (s + 1))`` (stable for every k > 0), measured on [0.1, 1000] rad/s:

    >>> w = np.logspace(-1, 3, 400); lo = np.logspace(-5, -1, 50)
    >>> L = lambda w, k: k / (1j * w * (1j * w + 1.0))
    >>> nyquist_count(L(w, 2.0), lo, L(lo, 2.0)).unstable
    0
    >>> nyquist_count(L(w, -2.0), lo, L(lo, -2.0)).unstable   # a negative gain: one pole
    1
    """
    band = np.asarray(loop, dtype=complex).ravel()
    low = np.asarray(low_loop, dtype=complex).ravel()
    wlo = np.asarray(low_omega, dtype=float).ravel()
    if band.size < 2 or not np.all(np.isfinite(band)):
        raise ValueError("loop: expected a finite 1-d array of at least 2 points")
    if low.size < 2 or not np.all(np.isfinite(low)) or np.any(low == 0):
        raise ValueError("low_loop: expected a finite, non-zero 1-d array of at least 2 points")
    if wlo.shape != low.shape or np.any(wlo <= 0) or np.any(np.diff(wlo) <= 0):
        raise ValueError("low_omega: expected increasing positive frequencies, one per low_loop")
    if isinstance(open_loop_unstable, bool) or int(open_loop_unstable) != open_loop_unstable:
        raise ValueError(f"open_loop_unstable: expected an integer, got {open_loop_unstable!r}")
    P = int(open_loop_unstable)
    if P < 0:
        raise ValueError(f"open_loop_unstable: must be >= 0, got {P}")
    notes = []
    # m from the slope of |L| between the two lowest points (L ≈ c/(jω)^m there)
    m_float = -np.log(np.abs(low[1]) / np.abs(low[0])) / np.log(wlo[1] / wlo[0])
    m = int(round(m_float))
    if abs(m_float - m) > 0.05:
        notes.append(
            f"the loop's low-frequency slope ({m_float:.2f}) is not an integer number of "
            "integrators: the lowest frequency of the extrapolation is not low enough"
        )
    F = 1.0 + np.concatenate([low, band])
    ph = np.unwrap(np.angle(F))
    steps = np.abs(np.diff(ph))
    if steps.size and steps.max() > np.pi / 2:
        notes.append(
            f"a phase step of {np.degrees(steps.max()):.0f}° between two grid points of "
            "1 + L: the grid is too coarse near −1 for an unambiguous count"
        )
    t = ph[0] + m * np.pi / 2  # arg(1 + L(0⁺)) = (k − m/2) π: the nearest such value
    d_start = t - np.pi * np.round(t / np.pi)
    # above the band: back to arg 0 without a turn (|L| < 1), or (discrete) straight
    # to the real axis at z = −1: arg x, approached from the side of y
    end = 0.0 if (not discrete or F[-1].real > 0) else np.pi * np.sign(F[-1].imag)
    d_end = end - np.angle(F[-1])
    if abs(band[-1]) >= 1.0:
        rule = (
            "rests on a straight path to the real axis up to the Nyquist frequency"
            if discrete
            else "assumes |L| < 1 above it"
        )
        notes.append(f"|L| = {abs(band[-1]):.2f} >= 1 at the top of the band: the count {rule}")
    if np.min(np.abs(low)) < 2.0:
        notes.append(
            "the loop gain below the band falls under 2: the count depends on the "
            "assumed low-frequency plant there"
        )
    dphi = d_start + (ph[-1] - ph[0]) + d_end
    z_float = P + m / 2.0 - dphi / np.pi
    Z = int(round(z_float))
    resid = abs(z_float - Z)
    if resid > 0.25:
        notes.append(f"the count is {z_float:.2f}, not close to an integer")
    return NyquistCount(max(Z, 0), P, m, float(dphi), float(resid), tuple(notes))


#: frequency ratio between consecutive points of the logarithmic low-frequency grid
_LOW_RATIO = 10 ** (1 / 16)


def low_grid(omega_lo: float, omega_1: float) -> np.ndarray:
    """The logarithmic grid below the band used with :func:`nyquist_count`.

    Parameters
    ----------
    omega_lo : float
        Lowest frequency (rad/s), ``0 < omega_lo < omega_1``.
    omega_1 : float
        First frequency of the band.

    Returns
    -------
    numpy.ndarray
        ``omega_lo · r^i`` (``r = 10^{1/16}``, 16 points a decade) below ``omega_1``.

    Raises
    ------
    ValueError
        If not ``0 < omega_lo < omega_1``.

    Examples
    --------
    >>> low_grid(1e-3, 1.0).size
    48
    """
    if not (0 < omega_lo < omega_1 and np.isfinite(omega_1)):
        raise ValueError(f"omega_lo: need 0 < omega_lo < omega_1, got {omega_lo}, {omega_1}")
    n = int(np.ceil(np.log(omega_1 / omega_lo) / np.log(_LOW_RATIO) - 1e-9))
    return omega_lo * _LOW_RATIO ** np.arange(max(n, 2))


@dataclass(frozen=True)
class LoopMargins:
    """Every gain and phase crossing of a loop on a band (module docstring).

    Parameters
    ----------
    gain_crossovers : numpy.ndarray
        Frequencies of ``|L| = 1`` (units of the grid given).
    phase_margins : numpy.ndarray
        ``PM_i`` at each, degrees in (−180, 180].
    phase_crossovers : numpy.ndarray
        Frequencies where ``L`` crosses the negative real axis.
    gain_margins : numpy.ndarray
        ``GM_i = −20 log10 |L|`` at each, dB.

    Examples
    --------
    >>> m = LoopMargins(np.array([1.0]), np.array([45.0]), np.array([]), np.array([]))
    >>> m.phase_margin, m.gain_margin
    (45.0, inf)
    """

    gain_crossovers: np.ndarray
    phase_margins: np.ndarray
    phase_crossovers: np.ndarray
    gain_margins: np.ndarray

    @property
    def phase_margin(self) -> float:
        """``min |PM_i|`` in degrees (``inf`` without a gain crossover)."""
        return float(np.min(np.abs(self.phase_margins))) if self.phase_margins.size else np.inf

    @property
    def gain_margin(self) -> float:
        """``min |GM_i|`` in dB (``inf`` without a phase crossover)."""
        return float(np.min(np.abs(self.gain_margins))) if self.gain_margins.size else np.inf


def _crossings(x: np.ndarray) -> np.ndarray:
    """Intervals ``[i, i+1]`` where ``x`` changes sign (a zero counts as non-negative, so a
    crossing through an exact zero on the grid is found once)."""
    neg = x < 0
    return np.flatnonzero(neg[:-1] != neg[1:])


def loop_margins(freq, loop) -> LoopMargins:
    """All gain and phase crossings of a loop on a grid (module docstring).

    Parameters
    ----------
    freq : array_like, shape (L,)
        Increasing frequencies (any unit; returned crossings are in it).
    loop : array_like, shape (L,)
        Return ratio ``L`` (eq. N1).

    Returns
    -------
    LoopMargins
        Crossover frequencies and margins.

    Raises
    ------
    ValueError
        If the shapes differ or the values are not finite.

    Examples
    --------
    >>> w = np.logspace(-2, 2, 2000)
    >>> m = loop_margins(w, 1.0 / (1j * w * (1j * w + 1.0) ** 2))    # 1/(s (s+1)²)
    >>> round(m.gain_margin, 2), round(float(m.phase_crossovers[0]), 3)
    (6.02, 1.0)
    """
    f = np.asarray(freq, dtype=float).ravel()
    L = np.asarray(loop, dtype=complex).ravel()
    if f.shape != L.shape or f.size < 2 or not (np.all(np.isfinite(f)) and np.all(np.isfinite(L))):
        raise ValueError("freq, loop: expected finite 1-d arrays of the same length (>= 2)")
    mag = np.log(np.abs(L))
    lf = np.log(f)
    i = _crossings(mag)
    t = mag[i] / (mag[i] - mag[i + 1])
    wc = np.exp(lf[i] + t * (lf[i + 1] - lf[i]))
    ph = np.unwrap(np.angle(L))
    pc = ph[i] + t * (ph[i + 1] - ph[i])
    pm = np.degrees(np.angle(-np.exp(1j * pc)))  # arg L + 180°, wrapped to (−180, 180]
    im = L.imag
    j = _crossings(im)
    tj = im[j] / (im[j] - im[j + 1])
    Lx = L[j] + tj * (L[j + 1] - L[j])
    neg = Lx.real < 0
    wp = np.exp(lf[j] + tj * (lf[j + 1] - lf[j]))[neg]
    gm = -20.0 * np.log10(np.abs(Lx[neg].real))
    return LoopMargins(wc, pm, wp, gm)
