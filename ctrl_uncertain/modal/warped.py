"""Nominal curve of sampled data: vector fitting in the Tustin variable (eqs. T1–T2).

Data measured through a zero-order hold are a rational function of ``z = e^{jωh}``
(eq. M1 of :mod:`ctrl_uncertain.data.measurement`), not of ``s = jω``: near the
Nyquist frequency every mode's image and its mirror image interact, which a continuous
fit can only mimic with extra poles. The bilinear map

    w = (2/h) (z − 1)/(z + 1),      z = e^{jωh}  ↦  w = jΩ,  Ω = (2/h) tan(ωh/2),   (T1)

takes the unit circle onto the imaginary axis and rational functions of z onto rational
functions of w of the same order, so ordinary vector fitting on the warped grid Ω fits
the sampled data exactly in form. Its poles map back to the z-domain poles and so to
the apparent continuous poles ``λ = log(z)/h`` of eq. A1 (:mod:`ctrl_uncertain.modal_sum`),
and near a pole ``r_w/(w − p_w) ≈ r_λ/(s − λ)`` with

    r_λ = r_w / (dw/dλ) = r_w cosh²(λh/2).                                          (T2)

A rigid body, ``ZOH[1/s²] = h²(z + 1)/(2(z − 1)²)``, is ``1/w² − h/(2w)`` in w. The
curve handed to the circle fits is the fit divided by the hold's own response (as the
data are for them).

With a fractional delay ε of the held input (eq. M1 of
:mod:`ctrl_uncertain.data.measurement`), the data with the known delay removed are
``q(z) R(z)``, ``q = z^{ε/h − 1} = e^{−jω(h − ε)}`` and R rational of the same order
(eq. ZD of :mod:`ctrl_uncertain.modal_sum`): the fit is made on ``F / q`` (rigid body
``1/w² + (h/2 − ε)/w`` + a constant) and q is put back wherever the fit is evaluated; at
a pole, ``q(λ) = e^{−λ(h − ε)}`` multiplies the residue of eq. T2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..modal_sum import delay_factor
from .nominal import NominalFit

__all__ = ["WarpedNominal", "warp"]


def warp(omega, hold_time: float) -> np.ndarray:
    """The Tustin frequency ``Ω = (2/h) tan(ωh/2)`` (eq. T1), rad/s.

    Parameters
    ----------
    omega : array_like
        Frequencies below π/h, rad/s.
    hold_time : float
        Hold time h in s.

    Returns
    -------
    ndarray
        Ω, strictly increasing with ω.
    """
    return (2.0 / hold_time) * np.tan(0.5 * np.asarray(omega, float) * hold_time)


def _hold(omega, hold_time):
    x = np.asarray(omega, float) * hold_time
    return np.exp(-0.5j * x) * np.sinc(x / (2.0 * np.pi))


@dataclass(frozen=True)
class WarpedNominal:
    """A nominal fit in the Tustin variable, seen from the continuous side (eqs. T1–T2).

    Parameters
    ----------
    fit : NominalFit
        The fit on the warped grid Ω.
    hold_time : float
        Hold time h in s.
    fraction : float, optional
        Fractional part ε (s) of the known delay of the held input: ``fit`` was made on
        the data divided by ``z^{ε/h − 1}`` (module docstring). Default 0.
    """

    fit: NominalFit
    hold_time: float
    fraction: float = 0.0

    def _factor(self, omega) -> np.ndarray:
        """``z^{ε/h − 1}`` at ``omega`` (1 without a delay fraction)."""
        z = np.exp(1j * np.asarray(omega, float) * self.hold_time)
        return delay_factor(z, self.hold_time, self.fraction)

    @property
    def poles(self) -> np.ndarray:
        """Apparent continuous poles ``log(z)/h`` (Im ≥ 0), in the fit's order."""
        h = self.hold_time
        z = (1.0 + 0.5 * h * self.fit.poles) / (1.0 - 0.5 * h * self.fit.poles)
        lam = np.log(z.astype(complex)) / h
        return np.where(lam.imag < 0, np.conj(lam), lam)

    @property
    def residues(self) -> np.ndarray:
        """Residues at the apparent poles, ``r_w cosh²(λh/2)`` (eq. T2), times
        ``e^{−λ(h − ε)}`` with a delay fraction ε."""
        r = self.fit.residues * np.cosh(0.5 * self.hold_time * self.poles) ** 2
        if self.fraction:
            r = r * np.exp(-self.poles * (self.hold_time - self.fraction))
        return r

    @property
    def noise(self) -> float:
        """The noise level the order was chosen against."""
        return self.fit.noise

    @property
    def whiteness(self):
        """The final whiteness test of the fit."""
        return self.fit.whiteness

    @property
    def rms_relative_error(self) -> float:
        """RMS relative error of the fit against the data."""
        return self.fit.rms_relative_error

    def pole_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Natural frequencies and damping ratios of the apparent complex pole pairs.

        Returns
        -------
        wn, zeta : ndarray
            ``|λ|`` and ``−Re λ / |λ|``.
        """
        pairs = self.poles[self.fit.poles.imag > 0]
        wn = np.abs(pairs)
        return wn, -pairs.real / wn

    def __call__(self, omega) -> np.ndarray:
        """The fit at ``omega`` with the hold's own response divided out.

        Parameters
        ----------
        omega : array_like
            Frequencies below π/h, rad/s.

        Returns
        -------
        ndarray of complex
            ``G_w(jΩ(ω)) / H(ω)``.
        """
        hold = _hold(omega, self.hold_time) / self._factor(omega)
        return self.fit(warp(omega, self.hold_time)) / hold

    def terms(self, omega, indices) -> np.ndarray:
        """The terms of the poles ``indices`` at ``omega`` (hold divided out).

        Parameters
        ----------
        omega : array_like
            Frequencies below π/h, rad/s.
        indices : sequence of int
            Poles.

        Returns
        -------
        ndarray of complex
            Same shape as ``omega``.
        """
        t = self.fit.terms(warp(omega, self.hold_time), indices)
        return t * self._factor(omega) / _hold(omega, self.hold_time)
