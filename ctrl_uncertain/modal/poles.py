"""Whose is each pole of the nominal fit: listed modes claim theirs, the rest are nuisance.

The nominal fit of a channel (:func:`ctrl_uncertain.modal.nominal.fit_nominal`) has a pole pair
for every resonance that stands above the noise, listed or not. Per plant and channel:

* each listed mode claims the pole of its band (the band of the mode table, which holds
  every plant's peak) whose resonance peak ``|r| / |Re p|`` is largest: the dominant one,
  so the mode is matched by its strength, not by its order in frequency, and its band
  follows the plant (:func:`plant_band`);
* every pole no listed mode claims becomes a nuisance pair ``(a s + b)/den(s)`` of the
  joint polish (:func:`nuisance_groups`) — unlisted modes in and near the bands, modes
  above the band, and on sampled data the images of modes above the Nyquist frequency —
  so that nothing the data show is left for the listed modes to absorb. Real poles are
  paired into overdamped pairs. No count is fixed in advance: the nominal fit's order
  (whiteness against the noise) decides.

On sampled data the bands are where the resonances appear (below the Nyquist frequency
π/h); a mode declared ``alias=n`` is the continuous mode behind its image (eq. A1 of
:mod:`ctrl_uncertain.modal_sum`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..modal_sum import continuous_pole
from .polish import ModeGroup

__all__: list[str] = []


@dataclass(frozen=True)
class Claim:
    """The nominal pole a listed mode claims on one channel of one plant.

    Parameters
    ----------
    index : int
        Index into the channel's ``NominalFit.poles``.
    wn, zeta : float
        The pole's (apparent) natural frequency (rad/s) and damping ratio.
    prominence : float
        Peak of the pole's term relative to the nominal curve there, ``|r|/|Re p| / |G|``.
    """

    index: int
    wn: float
    zeta: float
    prominence: float


def claim(spec, channel, nominal, omega) -> Claim | None:
    """The dominant complex pole of ``nominal`` inside ``spec.band`` (None if there is none).

    Inside: its half-power band ``ωn ± ζωn`` lies in the band and is at least one line
    spacing wide.

    Parameters
    ----------
    spec : ModeSpec
        The listed (resonant) mode, band clipped to the data.
    channel : tuple of int
        Channel index.
    nominal : NominalFit
        The channel's nominal fit.
    omega : ndarray
        Measured frequencies (rad/s).

    Returns
    -------
    Claim or None
        The claimed pole.
    """
    poles = nominal.poles
    wn = np.abs(poles)
    lo, hi = spec.band
    sigma = -poles.real
    # the resonance inside the band: its half-power band ωn ± σ (a pole at the band's
    # edge, e.g. fitting a step there, is not the band's mode), at least a line spacing
    # wide (a narrower one is not resolved by the grid: it fits one line's noise)
    spacing = np.interp(wn, omega[1:], np.diff(omega))
    ok = np.flatnonzero(
        (poles.imag > 0)
        & (wn - sigma >= lo)
        & (wn + sigma <= hi)
        & (sigma < 0.5 * wn)
        & (2.0 * sigma >= spacing)
    )
    if ok.size == 0:
        return None
    peak = np.abs(nominal.residues[ok]) / np.abs(poles[ok].real)
    level = np.abs(nominal(np.clip(poles[ok].imag, omega[0], omega[-1])))
    k = int(np.argmax(peak))
    i = int(ok[k])
    return Claim(i, float(wn[i]), float(-poles[i].real / wn[i]), float(peak[k] / level[k]))


def plant_band(spec, claimed: Claim, others_wn, omega) -> tuple[float, float]:
    """The plant's own band of a listed mode: its claimed peak ± 3 ζ, inside ``spec.band``.

    The circle fit (eqs. 2–5) uses ω² within ωn²(1 ± 2η) of the peak; ± 3ζ in ω holds
    that arc with margin. It stops halfway to the peak of a neighbouring listed mode.

    Parameters
    ----------
    spec : ModeSpec
        The listed mode (band clipped to the data).
    claimed : Claim
        Its pole on this plant.
    others_wn : sequence of float
        Claimed peaks of the other listed modes on the same channel.
    omega : ndarray
        Measured frequencies (rad/s).

    Returns
    -------
    (lo, hi) : tuple of float
        The band, rad/s.
    """
    half = 3.0 * claimed.zeta * claimed.wn
    lo, hi = claimed.wn - half, claimed.wn + half
    for w in others_wn:
        if w < claimed.wn:
            lo = max(lo, 0.5 * (w + claimed.wn))
        elif w > claimed.wn:
            hi = min(hi, 0.5 * (w + claimed.wn))
    return max(lo, spec.band[0], omega[0]), min(hi, spec.band[1], omega[-1])


def group_start(spec, claims: dict, hold_time: float | None) -> tuple[float, float]:
    """Starting continuous (ωn, ζ) of a listed mode from its most prominent claim."""
    best = max(claims.values(), key=lambda c: c.prominence)
    if spec.alias:
        return continuous_pole(best.wn, best.zeta, spec.alias, hold_time)
    return best.wn, best.zeta


def nuisance_groups(nominal: dict, claimed: dict, nyquist: float = np.inf) -> list[ModeGroup]:
    """A nuisance pair for every nominal pole no listed mode claims.

    Parameters
    ----------
    nominal : dict
        Channel → NominalFit.
    claimed : dict
        Channel → set of claimed pole indices.
    nyquist : float, optional
        π/h of sampled data: poles of the continuous nominal fit above it are dropped
        (their images are the in-band poles the fit already has); default: keep all.

    A pole closer to a claimed one than the narrower half-power width is the claimed
    resonance's doublet partner (vector fitting's way of bending one resonance), not a
    second mode: it gets no pair (if the data need one, the polish's whiteness growth
    adds it back).

    Returns
    -------
    list of ModeGroup
        ``kind="nuisance"`` groups, one channel each, sorted by frequency.
    """
    groups = []
    for c, fit in nominal.items():
        taken = claimed.get(c, set())
        poles = fit.poles
        real = []
        for i, p in enumerate(poles):
            if i in taken:
                continue
            if p.imag != 0 and any(
                abs(p - poles[j]) < min(-p.real, -poles[j].real) for j in taken
            ):
                continue  # a doublet partner of a claimed pole: the same resonance
            if p.imag == 0:
                real.append(-p.real)
                continue
            wn = float(abs(p))
            if wn < nyquist:
                zeta = float(max(-p.real / wn, 1e-4))
                groups.append(ModeGroup((c,), wn, zeta, "nuisance"))
        real = sorted(a for a in real if 0 < a < nyquist)
        if len(real) % 2:
            real.append(real[-1])  # a lone real pole: a critically damped pair
        for a1, a2 in zip(real[0::2], real[1::2], strict=True):
            # (s + a1)(s + a2) = s² + (a1 + a2) s + a1 a2: an overdamped pair
            wn = float(np.sqrt(a1 * a2))
            groups.append(ModeGroup((c,), wn, float((a1 + a2) / (2 * wn)), "nuisance"))
    return sorted(groups, key=lambda g: g.wn)
