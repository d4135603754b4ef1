"""The PES predicted from measured FRFs and disturbance spectra (issue 15, item 3).

With ``e = S d + S F_vcm f − T n`` (:mod:`ctrl_uncertain.robust.frf_checks`), each
stochastic disturbance contributes ``∫ |H(f)|² Φ(f) df`` (``H = S``, ``S F_vcm`` or ``T``,
Φ its one-sided PSD per Hz, trapezoidal rule on the grid), the PZT stroke
``G_pzt u_pzt = −L_pzt S (d + F_vcm f + n)`` likewise, and a periodic one
``Σ a_h² |H(f_h)|² / 2`` with ``H`` interpolated (real and imaginary parts linearly) at
its harmonics.  The grid is the measured band extended below by the low-frequency
asymptote of the Nyquist count; nothing is counted above the band (a note gives the
open-loop share of a disturbance's power there when above 1 %).
"""

from __future__ import annotations

import numpy as np

from .disturbances import PeriodicDisturbance

__all__: list[str] = []

_TWO_PI = 2.0 * np.pi


def _variances(f_hz, S, Lp, Gv, disturbances):
    """Predicted variances per disturbance and of the stroke (module docstring), (P,)."""
    T = 1.0 - S
    out, stroke = {}, np.zeros(S.shape[0])
    for d in disturbances:
        if isinstance(d, PeriodicDisturbance):
            continue
        phi = d.psd(f_hz)
        if d.entry == "position":
            H = S
            Hs = Lp * S
        elif d.entry == "vcm":
            H = S * Gv
            Hs = Lp * S * Gv
        else:
            H = T
            Hs = Lp * S
        out[d.name] = np.trapezoid(np.abs(H) ** 2 * phi, f_hz, axis=-1)
        stroke = stroke + np.trapezoid(np.abs(Hs) ** 2 * phi, f_hz, axis=-1)
    return out, stroke


def _periodic(f_hz, S, Lp, Gv, rro: PeriodicDisturbance):
    """RRO mean square ``Σ a²|H(f_h)|²/2`` and its stroke, by interpolation on the grid."""
    fh = rro.frequencies_hz
    inside = (fh >= f_hz[0]) & (fh <= f_hz[-1])

    def at(H):
        re = np.array([np.interp(fh[inside], f_hz, h.real) for h in H])
        im = np.array([np.interp(fh[inside], f_hz, h.imag) for h in H])
        return re + 1j * im

    H = S * Gv if rro.entry == "vcm" else S
    Hs = Lp * H
    a2 = rro.amplitudes[inside] ** 2 / 2.0
    return (
        (np.abs(at(H)) ** 2 * a2).sum(-1),
        (np.abs(at(Hs)) ** 2 * a2).sum(-1),
        int(np.sum(~inside)),
    )


def predict(dists, wl, w, Llow, Ltot, Gl, G, Lp, Kl, sign, sampled):
    """Predicted variances on the extended grid (low asymptote + data) and notes.

    Returns ``(variances by name (P,), stroke variance (P,), notes)``.
    """
    wx = np.concatenate([wl, w])
    fx = wx / _TWO_PI
    Lx = np.concatenate([Llow, Ltot], axis=-1)
    Sx = 1.0 / (1.0 + Lx)
    Gvx = np.concatenate([Gl[:, 0], G[:, 0]], axis=-1)
    Lpx = np.concatenate([-sign * Gl[:, 1] * Kl[1], Lp], axis=-1)
    variances, stroke = _variances(fx, Sx, Lpx, Gvx, dists)
    notes = []
    for d in dists:
        if isinstance(d, PeriodicDisturbance):
            v, s, n_out = _periodic(fx, Sx, Lpx, Gvx, d)
            variances[d.name] = v
            stroke = stroke + s
            if n_out:
                notes.append(f"{d.name}: {n_out} harmonics outside the band are not counted")
        elif not sampled and d.entry != "noise" and np.isfinite(d.variance) and d.variance > 0:
            inband = np.trapezoid(d.psd(fx), fx)
            share = 1.0 - inband / d.variance
            if share > 0.01:
                notes.append(
                    f"{d.name}: {100 * share:.1f} % of its power lies above the band "
                    "and is not counted"
                )
    return variances, stroke, tuple(notes)
