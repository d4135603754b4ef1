"""Exact zero-order-hold images of modal models, for sampled-data fits.

Helpers of :mod:`ctrl_uncertain.modal.fit` when ``batch.measurement`` has a sample
time: the ZOH basis itself is :func:`ctrl_uncertain.modal.polish.zoh_basis`
(eqs. Z1–Z4 there). Every helper takes the hold time h (``Measurement.hold_time``:
T for a plain ZOH, T/N for a multirate hold, eq. M2 of
:mod:`ctrl_uncertain.data.measurement`) and the fractional part ε of the known
computation delay (``Measurement.delay_split``): with ε > 0 the images are those of the
delay inside the hold (eq. ZD of :mod:`ctrl_uncertain.modal_sum`), known delay removed.
"""

from __future__ import annotations

import numpy as np

from ..modal_sum import delay_factor
from .model import ModalModel
from .polish import zoh_basis

__all__: list[str] = []


def _hold_response(omega, hold_time: float) -> np.ndarray:
    """ZOH's own response ``e^{−jωh/2} sin(ωh/2)/(ωh/2)`` (the alias-free part of eq. M2)."""
    x = omega * hold_time
    return np.exp(-0.5j * x) * np.sinc(x / (2.0 * np.pi))


def _zoh_modal_response(
    model: ModalModel, omega, hold_time: float, nuisance: bool, fraction: float = 0.0
):
    """Exact sampled image at the hold time h of the continuous modal model (eqs. Z1–Z4;
    ZD with the delay fraction ε), known delay removed."""
    z = np.exp(1j * omega * hold_time)
    feed = model.feedthrough
    if nuisance and model.nuisance_feedthrough is not None:
        feed = model.nuisance_feedthrough
    # D through the delayed hold is D z^{ε/h − 1} (eq. ZD), D when ε = 0
    out = np.asarray(feed, float)[..., None] * delay_factor(z, hold_time, fraction)
    res = [m for m in model.modes if m.kind == "resonant"]
    if res:
        wn, zeta = [m.wn for m in res], [m.zeta for m in res]
        h_b, _ = zoh_basis(z, wn, zeta, hold_time, fraction)
        out = out + np.einsum("kij,kl->ijl", np.array([m.residues for m in res]), h_b)
    rigid = [m for m in model.modes if m.kind == "rigid"]
    if rigid:
        if fraction:  # eq. ZD at ωn = 0
            col = zoh_basis(z, [0.0], [0.0], hold_time, fraction)[0][0]
        else:  # eq. Z4
            col = hold_time**2 * (z + 1.0) / (2.0 * (z - 1.0) ** 2)
        out = out + sum(m.residues for m in rigid)[..., None] * col
    if nuisance and model.nuisance:
        wn, zeta = [t.wn for t in model.nuisance], [t.zeta for t in model.nuisance]
        h_b, h_a = zoh_basis(z, wn, zeta, hold_time, fraction)
        for k, term in enumerate(model.nuisance):
            a, b = term.numerator
            out[term.channel] += a * h_a[k] + b * h_b[k]
    return out
