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

import numpy as np

from ..modal_sum import realization_response
from .whiteness import whiteness_test

__all__: list[str] = []

#: probability that white noise is reported as a misfit: about one false warning per
#: 10,000 channels (the fits themselves test at 1 %, where a false alarm only costs a
#: rejected trial)
ALPHA = 1e-4


def _response(sys, omega, hold_time):
    """The realization's response from its matrices (block by block, closed form)."""
    return realization_response(sys.A, sys.B, sys.C, sys.D, omega, hold_time)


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


def check_exported(model, omega, frf, noise, labels, *, hold_time=None, fitted_delay=False):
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

    Returns
    -------
    dict
        Channel → RMS relative misfit of the exported model.
    """
    full = _response(model.to_statespace(nuisance=True), omega, hold_time)
    listed = _response(model.to_statespace(), omega, hold_time)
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
    return out
