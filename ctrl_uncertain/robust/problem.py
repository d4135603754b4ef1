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
  physical input disturbance rather than a damping shift of the plant.)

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

from dataclasses import dataclass

import control
import numpy as np

from ..uncertainty.affine import (
    AffineMatrix,
    AffineSystem,
    affine_block,
    affine_zeros,
    finish,
    lift,
)
from ..uncertainty.uss import UncertainStateSpace

__all__ = ["TrackFollowingWeights", "track_following_problem"]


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


def track_following_problem(
    plant: UncertainStateSpace, weights: TrackFollowingWeights | None = None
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
        Weights and filters; default ``TrackFollowingWeights()``.

    Returns
    -------
    P : UncertainStateSpace
        Inputs ``[w_r, w_f, w_n, u_vcm, u_pzt]``, outputs ``[z_pes, z_vcm,
        z_pzt, (z_stroke,) pes]``; affine in the plant's δ; the plant's time base.
    nmeas : int
        Number of measurements (1, the PES, last output).
    ncon : int
        Number of controls (2, last inputs).

    Raises
    ------
    ValueError
        If ``plant`` is not a 1-output, 2-input system (continuous, or discrete with
        a numeric sample time) or ``weights`` is not a :class:`TrackFollowingWeights`.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> _, truth = cu.datasets.dual_stage_hdd(n_plants=3, seed=0)
    >>> g = [p.statespace(listed_only=True) for p in truth.plants]
    >>> P, nmeas, ncon = track_following_problem(cu.UncertainStateSpace.from_models(g))
    >>> P.shape, nmeas, ncon
    ((19, 5, 5), 1, 2)
    """
    P, _ = _track_following(plant, weights)
    return P, 1, 2


def _track_following(plant, weights, stroke_states=None) -> tuple[UncertainStateSpace, list]:
    """:func:`track_following_problem` and the plant states copied for the stroke.

    ``stroke_states`` forces that copy (a superset of the states reachable from the PZT
    input keeps it exact), so that plants with other sparsity give the same state order.
    """
    if weights is None:
        weights = TrackFollowingWeights()
    if not isinstance(weights, TrackFollowingWeights):
        raise ValueError(
            f"weights: expected a TrackFollowingWeights, got {type(weights).__name__}"
        )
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
    w = weights
    wr, wf = 2 * np.pi * w.runout_corner_hz, 2 * np.pi * w.windage_corner_hz
    Wr = control.ss(control.tf([w.runout_gain * wr**2], [1.0, np.sqrt(2.0) * wr, wr**2]))
    Wf = control.ss(control.tf([w.windage_gain * wf], [1.0, wf]))
    noise = w.noise
    if discrete:  # discrete equivalents (module docstring): ZOH filters, inputs / sqrt(T)
        root = np.sqrt(float(dt))
        Wr = control.c2d(Wr, float(dt), method="zoh") * (1.0 / root)
        Wf = control.c2d(Wf, float(dt), method="zoh") * (1.0 / root)
        noise = w.noise / root
    nr, nf = Wr.nstates, Wf.nstates

    def const(m) -> AffineMatrix:
        return AffineMatrix.const(np.asarray(m, dtype=float), k)

    Ag, Bg, Cg, Dg = g.A, g.B, g.C, g.D
    allx = list(range(n))
    Bv, Bp = Bg[allx, [iv]], Bg[allx, [ip]]
    Dv, Dp = Dg[[0], [iv]], Dg[[0], [ip]]
    Bu = affine_block([[Bv, Bp]])  # columns reordered to (vcm, pzt)
    Du = affine_block([[Dv, Dp]])
    if w.stroke > 0 and stroke_states is not None:
        sel = [int(i) for i in stroke_states]
    elif w.stroke > 0:
        pattern = np.any(np.abs(Ag.c) > 0, axis=0)
        sel = _reachable(pattern, np.any(np.abs(Bp.c[:, :, 0]) > 0, axis=0)).tolist()
    else:
        sel = []
    ns = len(sel)
    As, Bs, Cs = Ag[sel, sel], Bp[sel, [0]], Cg[[0], sel]
    # states: [x_G (n), x_r (nr), x_f (nf), x_s (ns)]
    A = affine_block(
        [
            [Ag, affine_zeros(n, nr, k), Bv.mul(const(Wf.C), "W_f"), affine_zeros(n, ns, k)],
            [affine_zeros(nr, n, k), const(Wr.A), affine_zeros(nr, nf + ns, k)],
            [affine_zeros(nf, n + nr, k), const(Wf.A), affine_zeros(nf, ns, k)],
            [affine_zeros(ns, n + nr + nf, k), As],
        ]
    )
    B1 = affine_block(
        [
            [affine_zeros(n, 3, k)],
            [const(np.hstack([Wr.B, np.zeros((nr, 2))]))],
            [const(np.hstack([np.zeros((nf, 1)), Wf.B, np.zeros((nf, 1))]))],
            [affine_zeros(ns, 3, k)],
        ]
    )
    B2 = affine_block(
        [[Bu], [affine_zeros(nr + nf, 2, k)], [affine_block([[affine_zeros(ns, 1, k), Bs]])]]
    )
    Ce = affine_block([[Cg, const(Wr.C), Dv.mul(const(Wf.C), "W_f"), affine_zeros(1, ns, k)]])
    rows_C = [Ce.scale(w.error_weight), affine_zeros(2, n + nr + nf + ns, k)]
    rows_D12 = [Du.scale(w.error_weight), const([[w.vcm_effort, 0.0], [0.0, w.pzt_effort]])]
    outputs = ["z_pes", "z_vcm", "z_pzt"]
    if ns:
        rows_C.append(affine_block([[affine_zeros(1, n + nr + nf, k), Cs.scale(w.stroke)]]))
        rows_D12.append(affine_block([[affine_zeros(1, 1, k), Dp.scale(w.stroke)]]))
        outputs.append("z_stroke")
    nz = len(outputs)
    C = affine_block([[r] for r in [*rows_C, Ce]])
    D = affine_block(
        [
            [affine_zeros(nz, 3, k), affine_block([[r] for r in rows_D12])],
            [const([[0.0, 0.0, noise]]), Du],
        ]
    )
    B = affine_block([[B1, B2]])
    sysP = AffineSystem(
        A,
        B,
        C,
        D,
        ["w_runout", "w_windage", "w_noise", "u_vcm", "u_pzt"],
        [*outputs, "pes"],
        float(dt) if discrete else 0,
    )
    P = finish(sysP, tuple(names))
    return P, sel
