"""One structure for a batch: the nuisance terms of every plant matched across plants.

Each plant's joint polish leaves nuisance terms (:class:`~ctrl_uncertain.modal.model.NuisanceTerm`)
beside the listed modes: they stand for unlisted and out-of-band modes, and on sampled
data their ZOH images stand for modes above the Nyquist frequency aliased into the band
(a continuous term at the *apparent* pole has the true mode's z-domain pole). A design
model without them misses the data by the size of those modes. Exported as states they
must be one structure over the batch (``UncertainStateSpace.from_models``), but their
number and frequencies differ from plant to plant. This module matches them.

Matching (per channel, criterion without a tuned constant):

* every term is a point ``λ = log p`` of its upper pole ``p = ωn e^{j(π/2 + asin ζ)}``
  (on sampled data the apparent pole, :func:`~ctrl_uncertain.modal_sum.apparent_pole`,
  so that two images of one z-domain pole coincide); ``|λ_i − λ_j|`` is the relative
  distance of the poles (``≈ √((Δωn/ωn)² + Δζ²)``);
* the plants are visited in the order of their common frequency shift (the mean log
  shift of their listed modes from the batch median: a temperature-like factor, so that
  consecutive plants differ least); a plant's term joins a group when the two are
  **mutual nearest neighbours** (the term's nearest group, by the λ of the group's
  latest member, is that group, and the group's nearest term of this plant is that
  term); otherwise it opens a group of its own. Mutual nearest neighbours are
  one-to-one and need no threshold; tracking along the shift follows the batch's own
  spread (modes move by more than their spacing across the batch, but little from
  one plant to the next);
* on sampled data the members of a group are brought to one image of their z-domain
  pole (the one most members' fits landed on, eq. A1): images of one pole are far
  apart as entries of ``A``, and a box over them holds unstable plants;
* a group present in a **majority** of the plants is kept (one 2×2 block of every
  plant): where present with the plant's own values, where absent with the batch
  median (ωn, ζ, numerator) of the group; a group present in at most half the plants
  is dropped with a warning naming its channel, frequency, plant count and size
  relative to the noise (its peak over the noise level ``σ |G|`` of the plant's model
  at that frequency).

With ``spread=False`` every plant gets the group median (the term is then certain in
``from_models``); with ``spread=True`` (default) every plant keeps its own values and the
batch spread of the terms becomes extra uncertainty.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace

import numpy as np

from ..data.frf import FRFBatch
from ..linalg import _scaled_lstsq
from ..modal_sum import (
    apparent_pole,
    continuous_pole,
    delay_factor,
    realization_response,
    zoh_basis,
)
from .model import ModalModel, NuisanceTerm

__all__ = ["NuisanceGroup", "fitted_data", "match_nuisance", "refit_numerators"]


@dataclass(frozen=True)
class NuisanceGroup:
    """Nuisance terms of several plants matched as one term of the common structure.

    Parameters
    ----------
    channel : tuple of int
        (output, input) index.
    members : dict of int to NuisanceTerm
        Model index → that plant's term.
    median : NuisanceTerm
        Batch median of ωn, ζ and the numerator over the members.
    kept : bool
        Part of the common structure (see :func:`match_nuisance`).
    size_to_noise : float
        Largest peak of a member over the noise level ``σ |G|`` of its plant's model
        there (nan without the models' noise levels).
    """

    channel: tuple[int, int]
    members: dict
    median: NuisanceTerm
    kept: bool
    size_to_noise: float = float("nan")

    @property
    def frequency_hz(self) -> float:
        """Natural frequency of the median term in Hz."""
        return self.median.wn / (2.0 * np.pi)


def _log_pole(wn, zeta, hold_time) -> complex:
    """``log p`` of the upper pole (the apparent pole on sampled data)."""
    if hold_time is not None and zeta < 1.0:
        wn, zeta = (float(x) for x in apparent_pole(wn, zeta, hold_time))
    # p = ωn e^{j(π/2 + asin ζ)}: log p = log ωn + j(π/2 + asin ζ); ζ ≥ 1 is clipped (real
    # poles have no angle beyond π), ωn > 0 for every nuisance term
    return complex(np.log(max(wn, np.finfo(float).tiny)), 0.5 * np.pi + np.arcsin(min(zeta, 1.0)))


def _median_term(channel, terms) -> NuisanceTerm:
    wn = float(np.median([t.wn for t in terms]))
    zeta = float(np.median([t.zeta for t in terms]))
    a = float(np.median([t.numerator[0] for t in terms]))
    b = float(np.median([t.numerator[1] for t in terms]))
    return NuisanceTerm(channel, wn, zeta, (a, b))


def _group_channel(per_plant: list[list[NuisanceTerm]], order, hold_time) -> list[dict]:
    """Mutual-nearest-neighbour tracking of one channel's terms over the ordered plants."""
    groups: list[dict] = []  # {"members": {p: term}, "last": λ of the latest member}
    for p in order:
        terms = per_plant[p]
        if not terms:
            continue
        pts = np.array([_log_pole(t.wn, t.zeta, hold_time) for t in terms])
        joined = set()
        if groups:
            last = np.array([g["last"] for g in groups])
            dist = np.abs(pts[:, None] - last[None, :])  # (terms, groups)
            near_group = np.argmin(dist, axis=1)
            near_term = np.argmin(dist, axis=0)
            for i, g in enumerate(near_group):
                if near_term[g] == i:  # mutual nearest neighbours
                    groups[g]["members"][p] = terms[i]
                    groups[g]["last"] = pts[i]
                    joined.add(i)
        for i, t in enumerate(terms):
            if i not in joined:
                groups.append({"members": {p: t}, "last": pts[i]})
    return groups


def _image(term: NuisanceTerm, hold_time: float) -> int | None:
    """Image index n of a term's z-domain pole, ``ωd ∈ [nπ/h, (n + 1)π/h)`` (eq. A1)."""
    if term.zeta >= 1.0:
        return None
    return int(np.floor(term.wn * np.sqrt(1.0 - term.zeta**2) * hold_time / np.pi))


def _align_images(members: dict, hold_time: float, fraction: float) -> dict:
    """Every member of a group on the image most members chose (eq. A1).

    On sampled data a term's z-domain pole has one image per band ``[nπ/h, (n+1)π/h)``
    (eq. A1), and the fit lands on one of them from its start: a group may hold the
    40 kHz image of one plant and the 10 kHz image of the others. They are one pole,
    but as continuous entries of ``A`` they are far apart, and the batch's box over
    them spans both and holds unstable plants. The members on another image are moved
    to the majority's (ties: the lowest) with numerators of the same ZOH image; for a
    zero delay fraction the images of ``(a s + b)/den`` over (a, b) are one plane, so
    the least-squares match below is exact, otherwise it is the nearest sampled
    response (the data re-fit, :func:`refit_numerators`, then refits them).
    """
    images = {p: _image(t, hold_time) for p, t in members.items()}
    counts = np.bincount([n for n in images.values() if n is not None] or [0])
    target = int(np.argmax(counts))
    omega = np.linspace(0.02, 0.98, 64) * np.pi / hold_time
    z = np.exp(1j * omega * hold_time)
    out = {}
    for p, t in members.items():
        if images[p] is None or images[p] == target:
            out[p] = t
            continue
        wn_a, zeta_a = (float(x) for x in apparent_pole(t.wn, t.zeta, hold_time))
        wn, zeta = continuous_pole(wn_a, zeta_a, target, hold_time)
        # (a', b') with the same ZOH image: real LS on [ZOH[s/den'], ZOH[1/den']]
        h_b, h_a = zoh_basis(z, [t.wn], [t.zeta], hold_time, fraction)
        g_b, g_a = zoh_basis(z, [wn], [zeta], hold_time, fraction)
        rhs = t.numerator[0] * h_a[0] + t.numerator[1] * h_b[0]
        num = _scaled_lstsq(np.stack([g_a[0], g_b[0]], axis=1), rhs)
        out[p] = replace(t, wn=wn, zeta=zeta, numerator=(float(num[0]), float(num[1])))
    return out


def _plant_order(models) -> np.ndarray:
    """Plants in the order of their common frequency shift (a temperature-like factor).

    The shift of plant p is the mean of ``log(ωn,p / median ωn)`` over the listed
    resonant modes; in that order neighbouring plants differ least, so each term moves
    least from one plant to the next and can be tracked.
    """
    wn = np.array([[m.wn for m in model.modes if m.kind == "resonant"] for model in models])
    if wn.size == 0 or wn.shape[1] == 0:
        return np.arange(len(models))
    shift = np.mean(np.log(wn / np.median(wn, axis=0)), axis=1)
    return np.argsort(shift, kind="stable")


def _size_to_noise(model: ModalModel, term: NuisanceTerm, hold_time) -> float:
    """Peak of ``term`` over the noise level ``σ |G|`` of the plant's model, at the peak."""
    if model.noise is None:
        return float("nan")
    wn, zeta = term.wn, term.zeta
    if hold_time is not None and zeta < 1.0:
        wn, zeta = (float(x) for x in apparent_pole(wn, zeta, hold_time))
    w = np.array([wn * np.sqrt(max(1.0 - zeta**2, 1e-12))])
    one = replace(model, modes=(), nuisance=(term,), nuisance_feedthrough=None,
                  feedthrough=np.zeros_like(model.feedthrough))  # fmt: skip
    t = realization_response(*_abcd(one), w, hold_time)[term.channel][0]
    g = realization_response(*_abcd(model), w, hold_time)[term.channel][0]
    sigma = float(model.noise[term.channel])
    return float(abs(t) / max(sigma * abs(g), np.finfo(float).tiny))


def _abcd(model: ModalModel):
    sys = model.to_statespace(nuisance=True)
    return sys.A, sys.B, sys.C, sys.D


def _term_basis(omega, terms, hold_time, fraction=0.0):
    """Columns ``1/den`` and ``s/den`` of each term (their ZOH images on sampled data,
    with the known delay's fraction ε inside the hold: eq. ZD of ``modal_sum``)."""
    wn = np.array([t.wn for t in terms])
    zeta = np.array([t.zeta for t in terms])
    if hold_time is None:
        s = 1j * omega[None]
        den = s**2 + 2.0 * (zeta * wn)[:, None] * s + (wn**2)[:, None]
        return 1.0 / den, s / den
    return zoh_basis(np.exp(1j * omega * hold_time), wn, zeta, hold_time, fraction)


def refit_numerators(
    model: ModalModel, omega, frf, hold_time=None, fraction: float = 0.0
) -> ModalModel:
    """Numerators of the nuisance terms and their constant, by LS at the fixed poles.

    With the listed modes and every term's pole fixed, the model is linear in the
    numerators ``(a, b)`` and the constant ``D`` of each channel: minimise
    ``Σ_ω |F − G_listed − Σ_k (a_k s + b_k)/den_k − D|² / |F|²`` (the relative misfit of
    the joint polish), real unknowns, as a stacked real least-squares problem.

    Parameters
    ----------
    model : ModalModel
        One plant's model with the common nuisance terms.
    omega : ndarray, shape (L,)
        Frequencies, rad/s.
    frf : ndarray, shape (ny, nu, L)
        That plant's data, its known and fitted delay removed.
    hold_time : float, optional
        Hold time of sampled data (the terms enter through their exact ZOH image).
    fraction : float, optional
        Fraction ε (s) of the known delay within a hold period: the images are those
        of eq. ZD, and the constant enters as ``D z^{ε/h − 1}``. Default 0.

    Returns
    -------
    ModalModel
        The model with the re-fitted numerators and ``nuisance_feedthrough``.
    """
    listed = replace(model, nuisance=(), nuisance_feedthrough=None,
                     feedthrough=np.zeros_like(model.feedthrough))  # fmt: skip
    sys = listed.to_statespace()
    rest = frf - realization_response(sys.A, sys.B, sys.C, sys.D, omega, hold_time, fraction)
    terms = list(model.nuisance)
    feed = np.array(
        model.feedthrough if model.nuisance_feedthrough is None else model.nuisance_feedthrough,
        dtype=float,
    )
    for c in sorted({t.channel for t in terms}):
        idx = [k for k, t in enumerate(terms) if t.channel == c]
        h_b, h_a = _term_basis(omega, [terms[k] for k in idx], hold_time, fraction)
        w = 1.0 / np.maximum(np.abs(frf[c]), np.finfo(float).tiny)
        one = np.ones(omega.size) if hold_time is None else delay_factor(
            np.exp(1j * omega * hold_time), hold_time, fraction
        )  # fmt: skip
        cols = np.concatenate([h_a, h_b, one[None]]) * w  # a's, b's, D (D z^{ε/h−1})
        # unit-norm columns: the s/den and 1/den columns differ by ~ω (1e5), and an
        # unscaled SVD cut-off would drop the small ones (the own numerators are a
        # feasible point, so the re-fit must not fit worse than the plant's own model)
        sol = _scaled_lstsq(cols.T, rest[c] * w)
        n = len(idx)
        for j, k in enumerate(idx):
            terms[k] = replace(terms[k], numerator=(float(sol[j]), float(sol[n + j])))
        feed[c] = sol[-1]
    return replace(model, nuisance=tuple(terms), nuisance_feedthrough=feed)


def match_nuisance(
    models,
    hold_time: float | None = None,
    spread: bool = True,
    data=None,
    fraction: float = 0.0,
) -> tuple[list[ModalModel], list[NuisanceGroup]]:
    """Give every plant the same nuisance terms, matched across the batch (module docstring).

    Parameters
    ----------
    models : sequence of ModalModel
        The plants' identified models (same modes).
    hold_time : float, optional
        Hold time of sampled data: terms are matched by their apparent (z-domain) pole.
    spread : bool, optional
        ``True``: each plant keeps its own matched terms (their spread over the batch
        becomes uncertainty in ``from_models``); ``False``: every plant gets the batch
        median of each group (certain terms; with ``data``, the median of the
        re-fitted numerators).
    data : tuple (omega, frf), optional
        The plants' data, ``frf`` of shape (n_models, ny, nu, L) in model order with
        each plant's delay removed. Then every group whose peak stands above the noise
        in some plant is kept (also a minority group: the data show it) and each
        plant's numerators and constant are re-fitted at the common poles
        (:func:`refit_numerators`), so that each model reproduces its own data; the
        groups under the noise are dropped.
    fraction : float, optional
        Fraction ε (s) of the known delay within a hold period, for the re-fit
        (:func:`refit_numerators`). Default 0.

    Returns
    -------
    models : list of ModalModel
        The models with one common list of nuisance terms, ordered by channel and
        median frequency.
    groups : list of NuisanceGroup
        Every group found, kept or dropped.

    Raises
    ------
    ValueError
        If ``models`` is empty.

    Warns
    -----
    UserWarning
        For every dropped group (channel, frequency, plants, size relative to the noise).
    """
    models = list(models)
    if not models:
        raise ValueError("models: no model to match")
    channels = sorted({t.channel for m in models for t in m.nuisance})
    groups: list[NuisanceGroup] = []
    majority = len(models) / 2.0
    order = _plant_order(models)
    for c in channels:
        per_plant = [[t for t in m.nuisance if t.channel == c] for m in models]
        for g in _group_channel(per_plant, order, hold_time):
            members = g["members"]
            if hold_time is not None:
                members = _align_images(members, hold_time, fraction)
            size = max(_size_to_noise(models[p], t, hold_time) for p, t in members.items())
            # the data decide (with data: kept where some plant shows it above the noise)
            kept = len(members) > majority or (data is not None and size > 1.0)
            median = _median_term(c, list(members.values()))
            groups.append(NuisanceGroup(c, members, median, kept, size))
    groups.sort(key=lambda g: (g.channel, g.median.wn))
    kept = [g for g in groups if g.kept]
    for g in groups:
        if g.kept:
            continue
        out, inp = models[0].outputs[g.channel[0]], models[0].inputs[g.channel[1]]
        warnings.warn(
            f"nuisance term on {out}/{inp} near {g.frequency_hz:.6g} Hz "
            f"(ζ {g.median.zeta:.3g}) found in {len(g.members)} of {len(models)} plants: "
            f"dropped from the common structure; its peak is up to "
            f"{g.size_to_noise:.3g} times the noise level there"
            + (
                "; pass the data (ModalFit.statespaces(data=batch)) to keep it and "
                "re-fit the numerators"
                if data is None and g.size_to_noise > 1.0
                else ""
            ),
            stacklevel=3,
        )
    out_models = []
    for p, m in enumerate(models):
        terms = tuple(g.members[p] if (spread and p in g.members) else g.median for g in kept)
        m = replace(m, nuisance=terms)
        if data is not None and terms:
            m = refit_numerators(m, data[0], data[1][p], hold_time, fraction)
        out_models.append(m)
    if data is not None and not spread and kept:  # certain: the median re-fitted numerators
        common = tuple(
            replace(t, numerator=tuple(float(x) for x in np.median(
                [m.nuisance[k].numerator for m in out_models], axis=0)))
            for k, t in enumerate(out_models[0].nuisance)
        )  # fmt: skip
        out_models = [replace(m, nuisance=common) for m in out_models]
    return out_models, groups


def fitted_data(fit, data) -> tuple[np.ndarray, np.ndarray]:
    """``(omega, frf)`` of a fit's plants from their batch, each model's delay removed.

    Parameters
    ----------
    fit : ModalFit
        The batch's identification.
    data : FRFBatch
        The batch it came from.

    Returns
    -------
    omega : ndarray, shape (L,)
        Frequencies, rad/s.
    frf : ndarray, shape (n_models, ny, nu, L)
        The fitted plants' data, in model order, times ``e^{+jωτ}`` (τ the model's delay).

    Raises
    ------
    ValueError
        If ``data`` is not an FRFBatch or its plants are not the fitted ones.
    """
    if not isinstance(data, FRFBatch):
        raise ValueError(f"data: expected the FRFBatch of this fit, got {type(data).__name__}")
    if max(fit.plant_indices) >= data.n_plants or any(
        data.plants[p] != m.name for p, m in zip(fit.plant_indices, fit.models, strict=True)
    ):
        raise ValueError("data: the plants differ from the fitted ones (names or count)")
    frf = data.frf[list(fit.plant_indices)]
    delay = np.array([m.delay for m in fit.models])
    return data.omega, frf * np.exp(1j * data.omega[None, :] * delay[:, None])[:, None, None]
