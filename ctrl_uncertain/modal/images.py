"""Which continuous mode is a resonance of sampled data the image of? (eq. A1)

On data measured through a zero-order hold (hold time h) a resonance at the apparent
frequency ωa can be an ordinary mode (image 0) or the image n ≥ 1 of a mode above the
Nyquist frequency π/h (:func:`ctrl_uncertain.modal_sum.continuous_pole`). All images share
the z-domain pole, so the pole cannot tell; the numerator can: the ZOH image of a mode
with a *real* modal constant (eqs. Z1–Z2 of :mod:`ctrl_uncertain.modal.polish`) has a
fixed shape — the orientation of its circle — that differs from image to image. Per
hypothesis n the data in the band are fitted by ``b0 · ZOH_n[1/den](z)`` plus an affine
background, b0 real; the image is the hypothesis with the smallest misfit. All
hypotheses have the same number of parameters, so that is also the information
criterion's choice.
"""

from __future__ import annotations

import numpy as np

from ..modal_sum import continuous_pole, zoh_basis
from .nominal import vector_fit

__all__ = ["image_index"]


def _misfit(omega, data, weight, wn, zeta, hold_time, fraction=0.0) -> float:
    """Weighted LS misfit of ``b0 ZOH[1/den] + c0 + c1 (ω − ω̄)``, b0 real, c complex
    (the image with a delay fraction ε inside the hold, eq. ZD, when ``fraction``)."""
    z = np.exp(1j * omega * hold_time)
    col = zoh_basis(z, [wn], [zeta], hold_time, fraction)[0][0]
    x = (omega - omega.mean()) / np.ptp(omega)
    # real unknowns: b0, Re/Im c0, Re/Im c1
    cols = [col, np.ones_like(z), 1j * np.ones_like(z), x + 0j, 1j * x]
    a = np.array(cols).T * weight[:, None]
    rows = np.concatenate([a.real, a.imag])
    rhs = np.concatenate([(data * weight).real, (data * weight).imag])
    sol, *_ = np.linalg.lstsq(rows, rhs, rcond=None)
    r = rows @ sol - rhs
    return float(r @ r)


def image_index(
    omega, data, band, hold_time: float, max_image: int = 2, fraction: float = 0.0
) -> int:
    """The image index n (0: ordinary mode) of the resonance of ``data`` in ``band``.

    Parameters
    ----------
    omega : ndarray, shape (L,)
        Frequencies, rad/s (below π/h).
    data : ndarray of complex, shape (L,)
        One channel of one plant, measured through the hold (known delay removed,
        ``F e^{jωτ}``).
    band : (float, float)
        The resonance's band, rad/s.
    hold_time : float
        Hold time h in s.
    max_image : int, optional
        Highest image tried (continuous modes up to ``(max_image + 1) π/h``).
    fraction : float, optional
        Fractional part ε (s) of the known delay of the held input: the images are then
        those with the delay inside the hold (eq. ZD of :mod:`ctrl_uncertain.modal_sum`;
        for ε = h/2 an odd image changes sign). Default 0.

    Returns
    -------
    int
        The best-fitting image, 0 when the band holds too few lines to tell.
    """
    inside = (omega >= band[0]) & (omega <= band[1])
    if np.count_nonzero(inside) < 8:
        return 0
    w, f = omega[inside], data[inside]
    weight = 1.0 / np.abs(f)
    centre = 0.5 * (w[0] + w[-1])
    zeta0 = float(np.clip(0.25 * (w[-1] - w[0]) / centre, 1e-3, 0.3))
    fit = vector_fit(w, f, [centre * (-zeta0 + 1j)], weight=weight, n_iter=10)
    pairs = fit.poles[fit.poles.imag > 0]
    if pairs.size == 0:
        return 0
    p = pairs[np.argmin(np.abs(np.abs(pairs) - centre))]
    wa, za = float(abs(p)), float(-p.real / abs(p))
    if not 0 < za < 1:
        return 0
    costs = []
    for n in range(max_image + 1):
        wn, zeta = continuous_pole(wa, za, n, hold_time)
        costs.append(_misfit(w, f, weight, wn, zeta, hold_time, fraction))
    return int(np.argmin(costs))
