"""Generalised plant of the dual-stage track-following problem.

The uncertain plant ``G(δ)`` (inputs ``vcm``, ``pzt`` in V; output ``y``, the
head position in the data's position units, "pu") is embedded in the standard
H2 configuration (Zhou, Doyle & Glover 1996, ch. 14) with exogenous inputs
``w`` (three unit-intensity white noises) and performance outputs ``z``::

    w = [w_r, w_f, w_n]          u = [u_vcm, u_pzt]
    d = W_r(s) w_r               runout (track position seen by the head), pu
    f = W_f(s) w_f               windage force at the VCM input, in V equivalent
    e = G(δ) [u_vcm + f; u_pzt] + d                  position error (true PES), pu
    s = G_pzt(δ) u_pzt           PZT stroke: the PZT's own contribution to y, pu
    z = [w_e e, ρ_vcm u_vcm, ρ_pzt u_pzt, w_s s]     (the stroke row only if w_s > 0)
    y = e + σ_n w_n              measured PES (sensor noise), pu

with the shaping filters (documented defaults in :class:`TrackFollowingWeights`)::

    W_r(s) = σ_r ω_r² / (s² + √2 ω_r s + ω_r²)     (2nd-order Butterworth low-pass)
    W_f(s) = σ_f ω_f / (s + ω_f)                   (1st-order low-pass)

``G_pzt`` is a copy of the states of ``G`` reachable from the PZT input (the
three PZT modes of the modal HDD model), driven by ``u_pzt`` only; it carries the
same δ, so ``P(δ)`` stays affine: every uncertain block of ``G`` is multiplied
only by certain filter or weight matrices.

Disturbances as the user knows them (issue 15)
---------------------------------------------
``disturbances=`` replaces the three default filters by any list of
:class:`~ctrl_uncertain.robust.Disturbance` (a shaping filter from a python-control LTI
model or fitted to a measured PSD) and
:class:`~ctrl_uncertain.robust.PeriodicDisturbance` (RRO, as narrowband filters of the
same power): each enters where its ``entry`` says — at the position output ``d``
(runout, fan/windage; position unit), at the VCM input ``f`` (rotational vibration,
windage torque; V, or an acceleration through the rigid body,
:meth:`~ctrl_uncertain.robust.Disturbance.from_acceleration`), or as sensor noise on
``y`` — with one exogenous input ``w_<name>`` per white-noise input of its filter.  The
default, :func:`default_disturbances`, is ``W_r``, ``W_f`` and ``σ_n`` of
:class:`TrackFollowingWeights`, and gives the default problem bit for bit.
``stroke_limit=ℓ`` (3σ, position unit) sets the stroke weight to ``3/ℓ``.

Why ``control.h2syn`` accepts the nominal plant, without shifting the rigid-body
double pole at s = 0 (assumptions of Zhou et al. §14.5 / SLICOT ``SB10HD``):

* ``D₁₁ = 0``: ``W_r`` and ``W_f`` are strictly proper and the noise only
  reaches ``y`` (not ``z``), so no ``w`` reaches ``z`` directly — for every δ,
  even when ``G`` has an uncertain feedthrough.
* ``D₁₂`` has full column rank 2 (the effort weights ρ > 0) and ``D₂₁ = [0, 0, σ_n]``
  full row rank 1 (σ_n > 0).
* ``[A − jωI, B₂; C₁, D₁₂]`` has full column rank for all ω: with the effort
  rows the only unobservable candidates are modes invisible in ``e`` — none.
* ``[A − jωI, B₁; C₂, D₂₁]`` has full row rank for all ω: this needs every
  marginal mode to be excited by a disturbance that is *not* the measured noise.
  An output disturbance alone (runout) leaves the rigid-body double integrator
  unexcited and the test fails at ω = 0; the windage force entering at the VCM
  input excites it, which is why that channel is part of the problem.  (A
  physical input disturbance rather than a damping shift of the plant.)  When every
  VCM-input disturbance given vanishes at DC (a band-pass rotational vibration), the
  problem adds its spectrum continued flat below its lowest corner (``<name>_dc``,
  with a warning; :func:`_dc_continuation`).

Discrete time (a plant with ``dt = T`` > 0, e.g. from
:func:`~ctrl_uncertain.uncertainty.c2d_uncertain`; issue 9)
---------------------------------------------------------------------------------
The same signals at the samples, with *discrete equivalents* of the continuous
weights: ``W_r`` and ``W_f`` are ZOH-discretised at ``T`` and every exogenous input is
scaled by ``1/√T``::

    d = W_r,zoh(z) w_r / √T,   f = W_f,zoh(z) w_f / √T,   y = e + (σ_n / √T) w_n,

with ``w`` unit-variance discrete white noise.  Why: a unit-variance white sequence held
over a sample has (low-frequency) intensity ``T``, so ``w/√T`` held is the sampled
stand-in for the unit-intensity continuous white noise of the continuous problem, and
``σ_n w_n/√T`` is unit-intensity sensor noise averaged over a sample by the converter.
The discrete H2 norm (no factor ``T``, :mod:`ctrl_uncertain.robust.closedloop`) is then
the RMS of ``z`` per sample for the same physical disturbances, so the discrete and the
continuous problems weigh runout, windage, noise and effort alike and their norms are
comparable (they agree as ``T → 0`` when the filters' corners are far below Nyquist,
here 300 Hz and 1 kHz against 20 kHz).  The ZOH filters are used rather than the exact
stochastic equivalent (Van Loan's covariance integral) because the windage enters
through the uncertain plant: its exact equivalent would make ``B₁`` depend on δ
non-affinely.  The windage enters the sampled plant at its input, i.e. through the hold
and the plant's computation delay.  Every plant block is still multiplied only by
certain matrices, so ``P(δ)`` stays affine in δ; ``D₁₁ = 0`` (ZOH images of strictly
proper filters are strictly proper).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from ..uncertainty.affine import (
    AffineMatrix,
    AffineSystem,
    affine_block,
    affine_zeros,
    finish,
    lift,
)
from ..uncertainty.uss import UncertainStateSpace
from .disturbances import Disturbance, PeriodicDisturbance

__all__ = ["TrackFollowingWeights", "default_disturbances", "track_following_problem"]


@dataclass(frozen=True)
class TrackFollowingWeights:
    """Weights of the dual-stage track-following H2 problem (units in brackets).

    Every disturbance is a unit-intensity white noise shaped by the filter below;
    position is in the data's units ("pu", whatever the FRF's output unit is),
    actuator inputs in V.

    Parameters
    ----------
    runout_gain : float
        σ_r, DC gain of the runout filter ``W_r`` [pu per unit noise].
    runout_corner_hz : float
        Corner of the 2nd-order Butterworth runout filter [Hz].
    windage_gain : float
        σ_f, DC gain of the windage filter ``W_f`` at the VCM input [V per unit noise].
    windage_corner_hz : float
        Corner of the 1st-order windage filter [Hz].
    noise : float
        σ_n, sensor (PES) noise level [pu per unit noise]; must be > 0.
    error_weight : float
        w_e, weight on the position error [1/pu]; must be > 0.
    vcm_effort : float
        ρ_vcm, weight on the VCM voltage [1/V]; must be > 0.
    pzt_effort : float
        ρ_pzt, weight on the PZT voltage [1/V]; must be > 0.
    stroke : float
        w_s, weight on the PZT stroke [1/pu]; 0 drops the stroke output and its
        states.

    Raises
    ------
    ValueError
        If a value is not finite, negative, or zero where it must be positive.

    Examples
    --------
    >>> w = TrackFollowingWeights(noise=0.1)
    >>> w.noise, w.vcm_effort
    (0.1, 1.0)
    """

    runout_gain: float = 1.0
    runout_corner_hz: float = 300.0
    windage_gain: float = 0.1
    windage_corner_hz: float = 1000.0
    noise: float = 0.3
    error_weight: float = 1.0
    vcm_effort: float = 1.0
    pzt_effort: float = 1.0
    stroke: float = 0.1

    def __post_init__(self):
        positive = ("runout_corner_hz", "windage_corner_hz", "noise", "error_weight")
        positive += ("vcm_effort", "pzt_effort")
        for name, value in vars(self).items():
            if not isinstance(value, (int, float, np.floating, np.integer)) or not np.isfinite(
                value
            ):
                raise ValueError(f"{name}: must be a finite number, got {value!r}")
            if value < 0 or (name in positive and value == 0):
                need = "> 0" if name in positive else ">= 0"
                raise ValueError(f"{name}: must be {need}, got {value}")


def _reachable(Apat: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Indices of the states driven (directly or through A) by an input column pattern."""
    reach = b.copy()
    while True:
        new = reach | np.any(Apat[:, reach], axis=1)
        if np.array_equal(new, reach):
            return np.flatnonzero(reach)
        reach = new


def _channel(labels, name: str, default: int) -> int:
    labels = list(labels)
    return labels.index(name) if name in labels else default


def default_disturbances(weights: TrackFollowingWeights | None = None) -> list[Disturbance]:
    """The disturbances of :class:`TrackFollowingWeights` as :class:`Disturbance` objects.

    Parameters
    ----------
    weights : TrackFollowingWeights, optional
        Default ``TrackFollowingWeights()``.

    Returns
    -------
    list of Disturbance
        ``runout`` (position, ``W_r``), ``windage`` (VCM input, ``W_f``) and ``noise``
        (white, intensity ``σ_n²``: one-sided PSD ``2σ_n²`` per Hz), in the data's units:
        the problem these give is the default one, bit for bit.

    Raises
    ------
    ValueError
        If ``weights`` is not a :class:`TrackFollowingWeights`.

    Examples
    --------
    >>> [d.name for d in default_disturbances()]
    ['runout', 'windage', 'noise']
    """
    w = _check_weights(weights)
    wr, wf = 2 * np.pi * w.runout_corner_hz, 2 * np.pi * w.windage_corner_hz
    Wr = control.ss(control.tf([w.runout_gain * wr**2], [1.0, np.sqrt(2.0) * wr, wr**2]))
    Wf = control.ss(control.tf([w.windage_gain * wf], [1.0, wf]))
    Wn = control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[w.noise]])
    return [
        Disturbance("runout", "position", Wr),
        Disturbance("windage", "vcm", Wf),
        Disturbance("noise", "noise", Wn),
    ]


def track_following_problem(
    plant: UncertainStateSpace,
    weights: TrackFollowingWeights | None = None,
    *,
    disturbances=None,
    stroke_limit: float | None = None,
) -> tuple[UncertainStateSpace, int, int]:
    """Build the generalised plant ``P(δ)`` of dual-stage track following.

    See the module docstring for the signals, the filters and why the nominal
    ``P`` satisfies the assumptions of :func:`control.h2syn`.

    Parameters
    ----------
    plant : UncertainStateSpace or control.StateSpace
        The dual-stage plant: one output (position) and two inputs, VCM and PZT.
        Inputs labelled ``"vcm"``/``"pzt"`` are found by label, otherwise the
        order (vcm, pzt) is assumed.  Continuous time, or discrete time with a
        sample time ``dt > 0`` (discrete equivalents of the weights, module
        docstring).
    weights : TrackFollowingWeights, optional
        Weights and filters; default ``TrackFollowingWeights()``.  With
        ``disturbances`` only its error, effort and stroke weights are used.
    disturbances : sequence of Disturbance or PeriodicDisturbance, optional
        The disturbances as the user knows them (:mod:`ctrl_uncertain.robust.disturbances`;
        units: position unit at the output and for the sensor noise, V at the VCM
        input), replacing the runout/windage/noise filters of ``weights``; one
        exogenous input ``w_<name>`` per white-noise input of each filter, in order.
        A periodic disturbance (RRO) enters as its narrowband stand-in
        (:meth:`PeriodicDisturbance.narrowband`).  At least one sensor noise with a
        white part is needed (``D₂₁`` full row rank).  If every VCM-input disturbance
        vanishes at DC, one more, ``w_<name>_dc``, continues the spectrum flat below
        its band (module docstring; warned).  Default :func:`default_disturbances` of
        ``weights``.
    stroke_limit : float, optional
        Allowed PZT stroke (3σ, position unit): the stroke output is
        ``z_stroke = (3 / stroke_limit) s``, so its share of the cost is
        ``(3σ_stroke / stroke_limit)²``; replaces ``weights.stroke``.

    Returns
    -------
    P : UncertainStateSpace
        Inputs ``[w_runout, w_windage, w_noise, u_vcm, u_pzt]`` (with
        ``disturbances``: their ``w_<name>``), outputs ``[z_pes, z_vcm, z_pzt,
        (z_stroke,) pes]``; affine in the plant's δ; the plant's time base.
    nmeas : int
        Number of measurements (1, the PES, last output).
    ncon : int
        Number of controls (2, last inputs).

    Raises
    ------
    ValueError
        If ``plant`` is not a 1-output, 2-input system (continuous, or discrete with
        a numeric sample time), ``weights`` is not a :class:`TrackFollowingWeights`,
        ``disturbances`` holds something else, repeats a name or has no white sensor
        noise, or ``stroke_limit`` is not positive.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> _, truth = cu.datasets.dual_stage_hdd(n_plants=3, seed=0)
    >>> g = [p.statespace(listed_only=True) for p in truth.plants]
    >>> P, nmeas, ncon = track_following_problem(cu.UncertainStateSpace.from_models(g))
    >>> P.shape, nmeas, ncon
    ((19, 5, 5), 1, 2)
    """
    P, _ = _track_following(plant, weights, None, disturbances, stroke_limit)
    return P, 1, 2


def _check_weights(weights) -> TrackFollowingWeights:
    if weights is None:
        return TrackFollowingWeights()
    if not isinstance(weights, TrackFollowingWeights):
        raise ValueError(
            f"weights: expected a TrackFollowingWeights, got {type(weights).__name__}"
        )
    return weights


def _check_disturbances(disturbances, weights) -> list[Disturbance]:
    if disturbances is None:
        return default_disturbances(weights)
    if isinstance(disturbances, (Disturbance, PeriodicDisturbance)):
        disturbances = [disturbances]
    out = []
    for i, d in enumerate(disturbances):
        if isinstance(d, PeriodicDisturbance):
            d = d.narrowband()
        if not isinstance(d, Disturbance):
            raise ValueError(
                f"disturbances[{i}]: expected a Disturbance or PeriodicDisturbance, "
                f"got {type(d).__name__}"
            )
        out.append(d)
    names = [d.name for d in out]
    if len(set(names)) != len(names):
        raise ValueError(f"disturbances: names must be unique, got {names}")
    noise = [d for d in out if d.entry == "noise"]
    if not any(np.any(np.asarray(d.filter.D) != 0) for d in noise):
        raise ValueError(
            "disturbances: need a sensor noise with a white part (entry 'noise', D != 0) "
            "so that D21 has full row rank"
        )
    if not any(d.entry == "vcm" for d in out):
        warnings.warn(
            "disturbances: none enters at the VCM input, so no disturbance excites the "
            "rigid-body double integrator; the H2 assumptions fail at omega = 0",
            stacklevel=3,
        )
    elif not any(_has_dc(d.filter) for d in out if d.entry == "vcm"):
        # a zero at s = 0 cancels the excitation of the rigid body at DC: the estimator
        # Riccati equation leaves a closed-loop pole on s = 0 (z = 1), e.g. 1 − 8e-10,
        # and the robust design stalls on it; regularise with the spectrum continued flat
        # below its lowest corner (_dc_continuation)
        dc, corner_hz = _dc_continuation([d for d in out if d.entry == "vcm"], set(names))
        warnings.warn(
            "disturbances: every VCM-input disturbance has a zero at s = 0 (e.g. a "
            "band-pass rotational vibration), so nothing excites the rigid body at DC and "
            "the H2 problem is singular at omega = 0 (a closed-loop pole stays at s = 0 / "
            f"z = 1); added {dc.name!r}: the spectrum continued flat below its lowest "
            f"corner, {corner_hz:.3g} Hz; pass a VCM-input disturbance with DC gain "
            "(e.g. a windage or bias torque) to choose it yourself",
            stacklevel=3,
        )
        out.append(dc)
    return out


def _dc_continuation(vcm: list[Disturbance], taken: set) -> tuple[Disturbance, float]:
    """The VCM-input disturbances' spectrum continued flat below its lowest corner.

    Returns the added disturbance and its corner in Hz.

    For each filter ``H`` (zero at s = 0) take its lowest corner ``ω_c`` (smallest
    non-zero pole magnitude: below it ``|H|`` falls as ``ω`` towards DC) and its level
    ``‖H(jω_c)‖``; the largest level gives ``H_dc(s) = ‖H(jω_c)‖ ω_c / (s + ω_c)``:
    flat at the disturbance's level at its corner from DC up to the corner, falling
    above it, so that the band the user specified keeps its own spectrum.  Why: a band-
    pass model says nothing about the spectrum below its band, and every real actuator
    sees bias and windage torques there; continuing the spectrum flat (not to zero)
    needs no chosen constant, and any DC level makes ``[A − jωI, B₁; C₂, D₂₁]`` full
    row rank at ω = 0 (module docstring), so the Riccati equations are regular.
    """
    best = None
    for d in vcm:
        h = d.filter
        w = np.abs(np.linalg.eigvals(np.asarray(h.A, float)))
        w = w[w > 0]
        if w.size == 0:  # a static filter has DC gain; not reached
            continue
        wc = float(w.min())
        level = float(np.linalg.norm(np.atleast_2d(h(1j * wc)), 2))
        if best is None or level > best[0]:
            best = (level, wc, d)
    level, wc, d = best
    name = f"{d.name}_dc"
    while name in taken:
        name += "_"
    lowpass = control.ss([[-wc]], [[1.0]], [[level * wc]], [[0.0]])
    return Disturbance(name, "vcm", lowpass, unit=d.unit), wc / (2 * np.pi)


def _has_dc(h: control.StateSpace) -> bool:
    """``|H(0)|`` is not zero relative to the filter's gain at its pole magnitudes."""
    A, B, C, D = (np.asarray(m, float) for m in (h.A, h.B, h.C, h.D))
    if A.shape[0] == 0:
        return bool(np.any(D != 0))
    dc = np.abs(C @ np.linalg.solve(-A, B) + D).max()
    w = np.abs(np.linalg.eigvals(A))
    peak = max(np.abs(h(1j * wk)).max() for wk in w[w > 0]) if np.any(w > 0) else dc
    return bool(dc > 1e-6 * max(peak, dc))


def _filters(dists: list[Disturbance], dt) -> list[tuple]:
    """``(entry, A, B, C, D, labels)`` per disturbance, discrete equivalents if ``dt``."""
    out = []
    for d in dists:
        h = d.filter
        if dt is not None:
            root = np.sqrt(float(dt))
            if h.nstates:
                h = d.discrete_filter(float(dt))
            else:  # a static (white) filter: its per-sample equivalent D / sqrt(T)
                h = control.ss(h.A, h.B, h.C, np.asarray(h.D) / root, float(dt))
        q = h.ninputs
        labels = [f"w_{d.name}"] if q == 1 else [f"w_{d.name}[{j}]" for j in range(q)]
        mats = (np.asarray(m, float) for m in (h.A, h.B, h.C, h.D))
        out.append((d.entry, *mats, labels))
    return out


def _track_following(
    plant, weights, stroke_states=None, disturbances=None, stroke_limit=None
) -> tuple[UncertainStateSpace, list]:
    """:func:`track_following_problem` and the plant states copied for the stroke.

    ``stroke_states`` forces that copy (a superset of the states reachable from the PZT
    input keeps it exact), so that plants with other sparsity give the same state order.
    """
    weights = _check_weights(weights)
    dists = _check_disturbances(disturbances, weights)
    stroke = weights.stroke
    if stroke_limit is not None:
        if not (
            isinstance(stroke_limit, (int, float, np.number))
            and np.isfinite(stroke_limit)
            and stroke_limit > 0
        ):
            raise ValueError(f"stroke_limit: must be a positive number, got {stroke_limit!r}")
        stroke = 3.0 / float(stroke_limit)
    if not isinstance(plant, (UncertainStateSpace, control.StateSpace)):
        raise ValueError(
            f"plant: expected an UncertainStateSpace or control.StateSpace, "
            f"got {type(plant).__name__}"
        )
    nom = plant.nominal if isinstance(plant, UncertainStateSpace) else plant
    if nom.noutputs != 1 or nom.ninputs != 2:
        raise ValueError(
            f"plant: expected 1 output and 2 inputs (vcm, pzt), got {nom.noutputs} "
            f"outputs and {nom.ninputs} inputs"
        )
    dt = nom.dt
    if dt is True:
        raise ValueError(
            "plant: discrete time with an unspecified sample time (dt = True); the "
            "weights need a numeric dt"
        )
    discrete = dt is not None and float(dt) > 0
    names = plant.names if isinstance(plant, UncertainStateSpace) else ()
    k = len(names)
    g = lift(plant, names)
    iv = _channel(nom.input_labels, "vcm", 0)
    ip = _channel(nom.input_labels, "pzt", 1)
    if iv == ip:
        raise ValueError("plant: the vcm and pzt inputs resolve to the same channel")
    n = g.dims[0]
    filters = _filters(dists, float(dt) if discrete else None)

    def const(m) -> AffineMatrix:
        return AffineMatrix.const(np.asarray(m, dtype=float), k)

    Ag, Bg, Cg, Dg = g.A, g.B, g.C, g.D
    allx = list(range(n))
    Bv, Bp = Bg[allx, [iv]], Bg[allx, [ip]]
    Dv, Dp = Dg[[0], [iv]], Dg[[0], [ip]]
    Bu = affine_block([[Bv, Bp]])  # columns reordered to (vcm, pzt)
    Du = affine_block([[Dv, Dp]])
    if stroke > 0 and stroke_states is not None:
        sel = [int(i) for i in stroke_states]
    elif stroke > 0:
        pattern = np.any(np.abs(Ag.c) > 0, axis=0)
        sel = _reachable(pattern, np.any(np.abs(Bp.c[:, :, 0]) > 0, axis=0)).tolist()
    else:
        sel = []
    ns = len(sel)
    As, Bs, Cs = Ag[sel, sel], Bp[sel, [0]], Cg[[0], sel]
    nf = sum(f[1].shape[0] for f in filters)
    nw = sum(f[2].shape[1] for f in filters)
    # states: [x_G (n), x_filter_1, ..., x_filter_m (nf in all), x_s (ns)]
    top = [Ag]  # G rows: a VCM-input disturbance f = C_f x_f drives B_vcm
    e_row = [Cg]  # e = C_G x_G + D_vcm f + d
    y_extra = [affine_zeros(1, n, k)]  # sensor-noise states reach y only
    f_rows, b1_rows, d_e, d_y, col = [], [], [], [], 0
    for entry, Af, Bf, Cf, Df, _ in filters:
        m, q = Af.shape[0], Bf.shape[1]
        top.append(Bv.mul(const(Cf), "W_f") if entry == "vcm" else affine_zeros(n, m, k))
        if entry == "position":
            e_row.append(const(Cf))
        elif entry == "vcm":
            e_row.append(Dv.mul(const(Cf), "W_f"))
        else:
            e_row.append(affine_zeros(1, m, k))
        y_extra.append(const(Cf) if entry == "noise" else affine_zeros(1, m, k))
        B1f = np.zeros((m, nw))
        B1f[:, col : col + q] = Bf
        b1_rows.append([const(B1f)])
        De = np.zeros((1, nw))
        Dy = np.zeros((1, nw))
        (Dy if entry == "noise" else De)[:, col : col + q] = Df
        d_e.append(De)
        d_y.append(Dy)
        col += q
        f_rows.append(m)
    top.append(affine_zeros(n, ns, k))
    e_row.append(affine_zeros(1, ns, k))
    y_extra.append(affine_zeros(1, ns, k))
    Af_all = sla.block_diag(*[f[1] for f in filters]) if nf else np.zeros((0, 0))
    A = affine_block(
        [
            top,
            [affine_zeros(nf, n, k), const(Af_all), affine_zeros(nf, ns, k)],
            [affine_zeros(ns, n + nf, k), As],
        ]
    )
    B1 = affine_block([[affine_zeros(n, nw, k)], *b1_rows, [affine_zeros(ns, nw, k)]])
    B2 = affine_block(
        [[Bu], [affine_zeros(nf, 2, k)], [affine_block([[affine_zeros(ns, 1, k), Bs]])]]
    )
    Ce = affine_block([e_row])
    Cy = Ce + affine_block([y_extra])
    De_w = np.sum(d_e, axis=0) if d_e else np.zeros((1, nw))
    Dy_w = De_w + (np.sum(d_y, axis=0) if d_y else 0.0)
    w = weights
    rows_C = [Ce.scale(w.error_weight), affine_zeros(2, n + nf + ns, k)]
    rows_D11 = [De_w * w.error_weight, np.zeros((2, nw))]
    rows_D12 = [Du.scale(w.error_weight), const([[w.vcm_effort, 0.0], [0.0, w.pzt_effort]])]
    outputs = ["z_pes", "z_vcm", "z_pzt"]
    if ns:
        rows_C.append(affine_block([[affine_zeros(1, n + nf, k), Cs.scale(stroke)]]))
        rows_D11.append(np.zeros((1, nw)))
        rows_D12.append(affine_block([[affine_zeros(1, 1, k), Dp.scale(stroke)]]))
        outputs.append("z_stroke")
    C = affine_block([[r] for r in [*rows_C, Cy]])
    D = affine_block(
        [
            [const(np.vstack(rows_D11)), affine_block([[r] for r in rows_D12])],
            [const(Dy_w), Du],
        ]
    )
    B = affine_block([[B1, B2]])
    w_labels = [lab for f in filters for lab in f[5]]
    sysP = AffineSystem(
        A,
        B,
        C,
        D,
        [*w_labels, "u_vcm", "u_pzt"],
        [*outputs, "pes"],
        float(dt) if discrete else 0,
    )
    P = finish(sysP, tuple(names))
    return P, sel
