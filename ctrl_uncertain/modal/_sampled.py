"""Exact zero-order-hold images of modal models, for sampled-data fits.

Helpers of :mod:`ctrl_uncertain.modal.fit` when ``batch.measurement`` has a sample
time: the ZOH basis itself is :func:`ctrl_uncertain.modal.polish.zoh_basis`
(eqs. Z1–Z4 there). Every helper takes the hold time h (``Measurement.hold_time``:
T for a plain ZOH, T/N for a multirate hold, eq. M2 of
:mod:`ctrl_uncertain.data.measurement`).
"""

from __future__ import annotations

import numpy as np

from .model import ModalModel
from .polish import zoh_basis

__all__: list[str] = []


def _hold_response(omega, hold_time: float) -> np.ndarray:
    """ZOH's own response ``e^{−jωh/2} sin(ωh/2)/(ωh/2)`` (the alias-free part of eq. M2)."""
    x = omega * hold_time
    return np.exp(-0.5j * x) * np.sinc(x / (2.0 * np.pi))


def _zoh_modal_response(model: ModalModel, omega, hold_time: float, nuisance: bool):
    """Exact ZOH image at the hold time h of the continuous modal model (eqs. Z1–Z4), no delay."""
    z = np.exp(1j * omega * hold_time)
    ny, nu = len(model.outputs), len(model.inputs)
    feed = model.feedthrough
    if nuisance and model.nuisance_feedthrough is not None:
        feed = model.nuisance_feedthrough
    out = np.broadcast_to(np.asarray(feed, float)[..., None], (ny, nu, z.size)).astype(complex)
    res = [m for m in model.modes if m.kind == "resonant"]
    if res:
        h_b, _ = zoh_basis(z, [m.wn for m in res], [m.zeta for m in res], hold_time)
        out += np.einsum("kij,kl->ijl", np.array([m.residues for m in res]), h_b)
    rigid = [m for m in model.modes if m.kind == "rigid"]
    if rigid:
        col = hold_time**2 * (z + 1.0) / (2.0 * (z - 1.0) ** 2)
        out += sum(m.residues for m in rigid)[..., None] * col
    if nuisance and model.nuisance:
        h_b, h_a = zoh_basis(
            z, [t.wn for t in model.nuisance], [t.zeta for t in model.nuisance], hold_time
        )
        for k, term in enumerate(model.nuisance):
            a, b = term.numerator
            out[term.channel] += a * h_a[k] + b * h_b[k]
    return out
