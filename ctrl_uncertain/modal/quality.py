"""Does the identified model reproduce the data? Checked on the model as exported.

After the fit of one plant the *exported* realization — the listed modes plus the
nuisance terms as states (:meth:`ModalModel.to_statespace` with ``nuisance=True``),
the model a controller is designed on (DESIGN.md) — is evaluated from its state-space
matrices (through the exact ZOH at the hold time on sampled data, eqs. M1–M2) and
compared with the data by the whiteness test of :mod:`ctrl_uncertain.modal.whiteness`
against the data-only noise level, at a false-alarm probability of 1e-4 per channel
(:data:`ALPHA`). A failure is reported with the figures: RMS misfit
against the noise, the worst frequency, and the misfit of the listed modes alone; a
phase of the misfit falling linearly with frequency points at a pure delay.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np

from ..modal_sum import apparent_pole, realization_response
from .whiteness import whiteness_test

__all__: list[str] = []

#: probability that white noise is reported as a misfit: about one false warning per
#: 10,000 channels (the fits themselves test at 1 %, where a false alarm only costs a
#: rejected trial)
ALPHA = 1e-4


def _response(sys, omega, hold_time, fraction=0.0):
    """The realization's response from its matrices (block by block, closed form)."""
    return realization_response(sys.A, sys.B, sys.C, sys.D, omega, hold_time, fraction)


def _delay_hint(omega, ratio) -> str:
    phase = np.unwrap(np.angle(ratio))
    slope, offset = np.polyfit(omega, phase, 1)
    linear = phase - (slope * omega + offset)
    if np.std(linear) < 0.2 * np.std(phase) and slope < 0:
        return (
            f"; its phase falls linearly with frequency, as from a pure delay of about "
            f"{-slope:.3g} s: fit with delay=True or remove the delay from the data"
        )
    return ""


def check_exported(
    model, omega, frf, noise, labels, *, hold_time=None, fitted_delay=False, fraction=0.0
):
    """Warn, with the figures, where the exported model misses the data.

    Parameters
    ----------
    model : ModalModel
        The identified plant.
    omega : ndarray
        Frequencies, rad/s.
    frf : ndarray, shape (ny, nu, L)
        The data (known delay removed).
    noise : dict
        Channel → data-only relative noise level.
    labels : dict
        Channel → ``"output/input"``.
    hold_time : float, optional
        Hold time of sampled data.
    fitted_delay : bool, optional
        The model's fitted pure delay is part of what was fitted.
    fraction : float, optional
        Sampled data: the fractional part ε (s) of the known delay removed from ``frf``,
        inside the hold (eq. ZD of :mod:`ctrl_uncertain.modal_sum`); default 0.

    Returns
    -------
    dict
        Channel → RMS relative misfit of the exported model.
    """
    full = _response(model.to_statespace(nuisance=True), omega, hold_time, fraction)
    listed = _response(model.to_statespace(), omega, hold_time, fraction)
    if fitted_delay and model.delay:
        shift = np.exp(-1j * omega * model.delay)
        full, listed = full * shift, listed * shift
    out = {}
    for c, sigma in noise.items():
        ratio = frf[c] / full[c]
        rel = float(np.sqrt(np.mean(np.abs(ratio - 1) ** 2)))
        out[c] = rel
        test = whiteness_test((frf[c] - full[c]) / (sigma * frf[c]), ALPHA)  # eq. W1
        if test.white:
            continue
        a, b = test.regions[0]
        where = 0.5 * (omega[a] + omega[b - 1]) / (2 * np.pi)
        alone = float(np.sqrt(np.mean(np.abs(frf[c] / listed[c] - 1) ** 2)))
        warnings.warn(
            f"plant {model.name!r}, channel {labels[c]}: the modal model misses the data by "
            f"{100 * rel:.2g} % RMS while the noise is about {100 * sigma:.2g} % "
            f"({rel / sigma:.3g} times the noise; worst near {where:.6g} Hz; the exported "
            f"model with its {len(model.nuisance)} nuisance terms as states; the listed modes "
            f"alone miss by {100 * alone:.2g} %): dynamics outside the model form (unlisted "
            f"modes, complex residues of non-proportional damping, sampling)"
            f"{_delay_hint(omega, ratio)}",
            stacklevel=3,
        )
    _check_cancellation(model, omega, frf, labels, hold_time, fraction)
    return out


#: a listed mode whose own term exceeds the data at its peak by more than an order of
#: magnitude is being cancelled by nuisance terms: the fit is not its resonance
AMPLIFICATION = 10.0


def _check_cancellation(model, omega, frf, labels, hold_time, fraction=0.0) -> None:
    """Warn when a listed mode's term alone dwarfs the data at its own peak.

    A listed mode is a resonance the data show: at its peak its term is of the order of
    the measured response. Ten times more means nuisance terms cancel it — the data
    hold something the model form cannot (a pure delay rotating every residue, complex
    residues of non-proportional damping) and the polish traded it for huge opposite
    terms. The listed parameters are then not the mode's.
    """
    for mode in model.modes:
        if mode.kind != "resonant":
            continue
        wn, zeta = mode.wn, mode.zeta
        if hold_time is not None and zeta < 1.0:
            wn, zeta = apparent_pole(wn, zeta, hold_time)
        peak = float(np.clip(wn * np.sqrt(max(1.0 - zeta**2, 0.0)), omega[0], omega[-1]))
        k = int(np.argmin(np.abs(omega - peak)))
        single = replace(model, modes=(mode,), nuisance=(), feedthrough=0 * model.feedthrough)
        term = _response(single.to_statespace(), omega[k : k + 1], hold_time, fraction)[..., 0]
        for c in zip(*np.nonzero(mode.residues), strict=True):
            ratio = abs(term[c]) / abs(frf[c][k])
            if ratio > AMPLIFICATION:
                warnings.warn(
                    f"plant {model.name!r}, channel {labels.get(c, c)}: the modal model "
                    f"misses the data: listed mode {mode.name!r} is cancelled by nuisance "
                    f"terms (its own term is {ratio:.3g} times the data at its peak, "
                    f"{peak / (2 * np.pi):.6g} Hz), so its parameters are not the mode's: "
                    "dynamics outside the model form (a pure delay: fit with delay=True or "
                    "remove it from the data; complex residues of non-proportional damping)",
                    stacklevel=4,
                )


def residue_delay(claims: dict, nominal: dict) -> tuple[float, float]:
    """Pure delay seen in the phases of the listed modes' residues, and its t-statistic.

    A mode with a real modal constant has, at its pole p, the residue
    ``b0 / (2j Im p)``: its phase is ±90°. Through a pure delay τ the data show
    ``b0 e^{−pτ} / (2j Im p)``, rotated by ``−ωd τ``. The phase deviations φ_k of the
    nominal fit's claimed residues from ±90° are fitted by ``φ = −ωd τ`` (least squares
    through the origin); the t-statistic is τ over its standard error from the scatter
    of the deviations about that line (non-proportional damping scatters them, a delay
    lines them up).

    Parameters
    ----------
    claims : dict
        Mode name → {channel: Claim, "band": ...}.
    nominal : dict
        Channel → NominalFit.

    Returns
    -------
    tau, t : float
        Estimated delay in s (0 with fewer than three residues) and its t-statistic.
    """
    wd, phi = [], []
    for per in claims.values():
        for c, got in per.items():
            if c == "band":
                continue
            p, r = nominal[c].poles[got.index], nominal[c].residues[got.index]
            dev = np.angle(r * 2j * p.imag)
            phi.append((dev + 0.5 * np.pi) % np.pi - 0.5 * np.pi)  # the sign of b0 is free
            wd.append(p.imag)
    if len(wd) < 3:
        return 0.0, 0.0
    wd, phi = np.array(wd), np.array(phi)
    tau = -float(wd @ phi / (wd @ wd))
    scatter = np.sqrt(np.sum((phi + wd * tau) ** 2) / (wd.size - 1))
    se = scatter / np.sqrt(wd @ wd)
    return tau, float(abs(tau) / se) if se > 0 else float("inf")


def check_delay(claims, nominal, omega, plant) -> None:
    """Warn when the listed residues' phases show a pure delay the model form lacks.

    Reported when the delay is significant (t > 3, :func:`residue_delay`) and matters
    (over 0.01 rad of phase at the top frequency, as for a fitted delay).

    Parameters
    ----------
    claims : dict
        Mode name → {channel: Claim, "band": ...}.
    nominal : dict
        Channel → NominalFit.
    omega : ndarray
        Frequencies, rad/s.
    plant : str
        Plant name.
    """
    tau, t = residue_delay(claims, nominal)
    if t > 3.0 and abs(tau) * omega[-1] > 1e-2:
        warnings.warn(
            f"plant {plant!r}: the modal model misses the data: the phases of the listed "
            f"modes' residues fall linearly with frequency, as from a pure delay of about "
            f"{tau:.3g} s ({np.degrees(abs(tau) * omega[-1]):.3g} deg at the top): fit with "
            "delay=True or remove the delay from the data",
            stacklevel=3,
        )
