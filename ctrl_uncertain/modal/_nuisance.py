"""Starting values of the nuisance pole pairs of the joint polish.

The polish (:mod:`ctrl_uncertain.modal.polish`) models what the mode table leaves
out (modes above the band, weak unlisted modes, aliased modes of sampled data) by
a few free second-order terms per channel; notes/findings.md measured that 2–3
such pairs reach the accuracy floor and that more degrade it. Their starting
poles are the nominal fit's poles that no listed mode claims.
"""

from __future__ import annotations

import numpy as np

from .nominal import NominalFit
from .polish import ModeGroup

__all__: list[str] = []

MAX_NUISANCE = 3  # per channel; more free poles degrade the fit (notes/findings.md)


def _matched_poles(wn: np.ndarray, bands) -> set[int]:
    """Index of the nominal pole nearest each band's centre, for bands that hold one."""
    matched = set()
    for lo, hi in bands:
        inside = np.flatnonzero((wn >= lo) & (wn <= hi))
        if inside.size:
            centre = 0.5 * (lo + hi)
            matched.add(int(inside[np.argmin(np.abs(wn[inside] - centre))]))
    return matched


def nuisance_groups(omega, checked, nominal: dict[tuple, NominalFit]) -> list[ModeGroup]:
    """Nominal-fit poles not matched to a listed mode, plus pairs above the band."""
    groups = []
    for c, fit in nominal.items():
        bands = [spec.band for spec, chans in checked if c in chans and spec.kind == "resonant"]
        wn, zeta = fit.pole_pairs()
        matched = _matched_poles(wn, bands)
        lowest = min((b[0] for b in bands), default=omega[0])
        top = max((b[1] for b in bands), default=omega[-1])
        keep = [
            k
            for k in range(wn.size)
            if k not in matched
            and wn[k] > lowest
            and not any(lo <= wn[k] <= hi for lo, hi in bands)
            and zeta[k] < 1.0
        ]
        above = [k for k in keep if wn[k] > top]
        others = [k for k in keep if wn[k] <= top]
        chosen = [(wn[k], zeta[k]) for k in sorted(above, key=lambda k: wn[k])]
        for factor in (1.3, 2.0):
            if len(chosen) >= 2:
                break
            chosen.append((factor * omega[-1], 0.05))
        chosen += [(wn[k], zeta[k]) for k in others]
        for w, z in chosen[:MAX_NUISANCE]:
            groups.append(ModeGroup((c,), float(w), float(max(z, 1e-4)), "nuisance"))
    return groups


def aliased_nuisance_groups(
    omega,
    checked,
    nominal: dict[tuple, NominalFit],
    hold_time: float,
    above_band: bool = False,
) -> list[ModeGroup]:
    """Nuisance starts for sampled data: the unmatched nominal poles below π/h.

    ``h`` is the hold time (the sample time T for a plain ZOH, T/N for a
    multirate hold, eq. M2 of :mod:`ctrl_uncertain.data.measurement`): the z-domain
    model lives at rate h. There every continuous mode, also one above the band or
    above π/h, is one pole pair ``e^{λh}``, the same as that of a
    continuous pole inside (0, π/h) (an aliased mode: same σ, ``ωd' = 2π/h − ωd``,
    usually broad), which the nominal fit finds there. So, unlike
    :func:`nuisance_groups`, unmatched poles inside a listed mode's band are kept
    (the band's own mode is the pole closest to its centre), poles above π/h
    are dropped (artefacts of a continuous fit), and no default pairs above the
    band are added: surplus free poles only fit noise (notes/findings.md).

    ``above_band`` (a multirate hold, ``h = T/N`` with N > 1): the data end near
    π/T, well below π/h, so modes in between are not aliased into the band but lie
    above it, as for continuous data; then, as in :func:`nuisance_groups`, default
    pairs at 1.3 and 2 times the top frequency (those below π/h) fill up to two
    nuisance pairs per channel. On ``dual_stage_hdd(sampled=True,
    hold_divisions=4)`` this brings ζ from 8x to 1x the unsampled error.
    """
    nyquist = np.pi / hold_time
    groups = []
    for c, fit in nominal.items():
        bands = [spec.band for spec, chans in checked if c in chans and spec.kind == "resonant"]
        wn, zeta = fit.pole_pairs()
        matched = _matched_poles(wn, bands)
        lowest = min((b[0] for b in bands), default=omega[0])
        keep = [
            k
            for k in range(wn.size)
            if k not in matched and lowest < wn[k] < nyquist and zeta[k] < 1.0
        ]
        chosen = [(wn[k], zeta[k]) for k in sorted(keep, key=lambda k: wn[k])[:MAX_NUISANCE]]
        for factor in (1.3, 2.0) if above_band else ():
            if len(chosen) >= 2:
                break
            if factor * omega[-1] < nyquist:
                chosen.append((factor * omega[-1], 0.05))
        for w, z in chosen:
            groups.append(ModeGroup((c,), float(w), float(max(z, 1e-4)), "nuisance"))
    return groups
