"""Robust H2 analysis of an affine uncertain closed loop: nominal, vertices, samples, bound.

Point values come from :mod:`.closedloop`, the guaranteed bound over the box from
:mod:`.bound`; :func:`robust_h2_analysis` puts them together.  Discrete-time loops
(``dt`` > 0) use the Stein equations and report ``ln ρ / dt`` as their abscissa (see
:mod:`.closedloop`); a discrete controller with a feedthrough whose loop is not affine
in δ is evaluated point by point (:func:`.closedloop.closed_loop_points`), without the
affine closed loop and the bound.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import control
import numpy as np

from .._validation import check_positive_int
from ..uncertainty.persist import PersistentResult
from ..uncertainty.uss import UncertainStateSpace
from .bound import GuaranteedBound, _corners, guaranteed_h2_bound
from .closedloop import (
    ClosedLoopScaling,
    _check_timebases,
    _dt_value,
    _is_discrete,
    closed_loop,
    closed_loop_h2,
    closed_loop_points,
    points_h2,
)
from .controller import Controller, as_lft_controller

__all__ = [
    "ClosedLoopScaling",
    "GuaranteedBound",
    "RobustH2Analysis",
    "closed_loop",
    "closed_loop_h2",
    "guaranteed_h2_bound",
    "robust_h2_analysis",
]


@dataclass(frozen=True, repr=False)
class RobustH2Analysis(PersistentResult):
    """Result of :func:`robust_h2_analysis` (H2 norms in the closed loop's units).

    Parameters
    ----------
    nominal : float
        ``‖T(0)‖₂``.
    vertex_h2 : numpy.ndarray
        ``‖T(δ_v)‖₂`` at the vertices (``inf`` where unstable; empty if skipped).
    vertex_deltas : numpy.ndarray
        The vertices, shape (2^k, k).
    sample_h2 : numpy.ndarray
        ``‖T(δ)‖₂`` at the random samples.
    sample_deltas : numpy.ndarray
        The samples, shape (N, k), uniform in the box.
    bound : GuaranteedBound or None
        The guaranteed cost over the box.
    vertex_abscissa : numpy.ndarray
        ``max Re λ(A_cl)`` at each vertex [rad/s] (discrete time: ``ln ρ(A_cl) / dt``).
    sample_abscissa : numpy.ndarray
        ``max Re λ(A_cl)`` at each sample [rad/s] (discrete time: ``ln ρ(A_cl) / dt``).
    closed_loop : UncertainStateSpace or None
        The affine closed loop (None when it is not affine in δ and the points were
        closed one by one).
    times : dict
        Seconds spent on points and on the SDP.

    Examples
    --------
    >>> import control
    >>> P = control.ss(-1.0, [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 0.0]])
    >>> r = robust_h2_analysis(P, control.ss(-5.0, 1.0, -1.0, 0.0), n_samples=3)
    >>> r.robustly_stable, r.certified
    (True, True)
    """

    nominal: float
    vertex_h2: np.ndarray
    vertex_deltas: np.ndarray
    sample_h2: np.ndarray
    sample_deltas: np.ndarray
    bound: GuaranteedBound | None
    vertex_abscissa: np.ndarray
    sample_abscissa: np.ndarray
    closed_loop: UncertainStateSpace | None
    times: dict = field(default_factory=dict)

    @classmethod
    def _persist_types(cls) -> dict[str, type]:
        return {"GuaranteedBound": GuaranteedBound, "Controller": Controller}

    @property
    def worst_vertex(self) -> tuple[float, np.ndarray]:
        """Largest vertex H2 norm and its δ (``(nan, empty)`` if no vertices)."""
        if self.vertex_h2.size == 0:
            return float("nan"), np.zeros(0)
        i = int(np.argmax(self.vertex_h2))
        return float(self.vertex_h2[i]), self.vertex_deltas[i]

    @property
    def worst_sample(self) -> tuple[float, np.ndarray]:
        """Largest sampled H2 norm and its δ."""
        if self.sample_h2.size == 0:
            return float("nan"), np.zeros(0)
        i = int(np.argmax(self.sample_h2))
        return float(self.sample_h2[i]), self.sample_deltas[i]

    @property
    def worst(self) -> float:
        """Largest H2 norm found at the nominal, the vertices and the samples."""
        vals = [self.nominal, *self.vertex_h2.tolist(), *self.sample_h2.tolist()]
        return float(np.max(vals))

    @property
    def robustly_stable(self) -> bool:
        """Every evaluated point (vertices and samples) is stable (evidence, not proof)."""
        pts = np.concatenate([self.vertex_abscissa, self.sample_abscissa])
        return bool(np.all(pts < 0))

    @property
    def certified(self) -> bool:
        """The Lyapunov certificate holds: stability and the bound on the whole box."""
        return self.bound is not None and self.bound.certified

    def summary(self) -> str:
        """One-line text summary.

        Returns
        -------
        str
            Nominal, worst vertex, worst sample and bound.

        Examples
        --------
        >>> import control
        >>> P = control.ss(-1.0, [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 0.0]])
        >>> "nominal" in robust_h2_analysis(P, control.ss(-5.0, 1.0, -1.0, 0.0)).summary()
        True
        """
        if self.bound is None:
            bound = "guaranteed bound not computed"
        elif self.bound.certified:
            bound = f"guaranteed bound {self.bound.bound:.6g} (certified, {self.bound.method})"
        else:
            bound = f"guaranteed bound inf ({self.bound.status})"
        pts = np.concatenate([self.vertex_abscissa, self.sample_abscissa])
        unstable = int(np.sum(pts >= 0))
        stab = "all stable" if not unstable else f"{unstable} of {pts.size} points unstable"
        return (
            f"H2 nominal {self.nominal:.6g}, worst vertex {self.worst_vertex[0]:.6g}, "
            f"worst of {self.sample_h2.size} samples {self.worst_sample[0]:.6g} ({stab}), "
            f"{bound}"
        )


def robust_h2_analysis(
    P,
    K,
    n_samples: int = 1000,
    seed=0,
    nmeas: int | None = None,
    ncon: int | None = None,
    bound: bool = True,
    method: str = "auto",
    vertices: bool = True,
    progress: bool = False,
    scenarios=None,
) -> RobustH2Analysis:
    """Closed-loop H2 norm of ``F_l(P(δ), K)`` over the uncertainty box.

    Evaluates the nominal, every vertex (``2^k``) and ``n_samples`` uniform
    samples (see the module docstring for the scaled Lyapunov evaluation), and
    the guaranteed bound of :func:`guaranteed_h2_bound`.

    Parameters
    ----------
    P : UncertainStateSpace or control.StateSpace
        Generalised plant, inputs ``[w; u]``, outputs ``[z; y]``.
    K : control.StateSpace or Controller
        Strictly proper controller (``nmeas`` inputs, ``ncon`` outputs), in the
        plant's time base; in discrete time it may have a feedthrough.  The loop is
        ``u = +K y`` (LFT); a :class:`~ctrl_uncertain.robust.controller.Controller`
        with ``sign = -1`` (``K.negative``) is converted.
    n_samples : int, optional
        Number of random δ (0 for none).
    seed : int, numpy.random.Generator or None, optional
        Seed of the samples.
    nmeas : int, optional
        Number of measurements (default ``K.ninputs``).
    ncon : int, optional
        Number of controls (default ``K.noutputs``).
    bound : bool, optional
        Compute the guaranteed bound.
    method : {"auto", "taylor", "pdlf", "vertex", "scaling"}, optional
        Certificate (see :func:`guaranteed_h2_bound`; ``"auto"``: the piecewise
        Taylor certificate ``"taylor"``, or ``"vertex"`` in discrete time).
    vertices : bool, optional
        Evaluate every vertex (refused above 16 parameters).
    progress : bool, optional
        Show the bound's progress (sub-boxes; see :func:`guaranteed_h2_bound`).
    scenarios : callable, optional
        ``scenarios(deltas) -> ndarray (N, n + ny, n + nu)``: the plant matrices to
        evaluate instead of the affine ``P.matrices`` (e.g. exactly sampled plants,
        :meth:`~ctrl_uncertain.robust.SampledProblem.matrices`); the loop is then
        closed point by point and the bound (of the affine model only) is skipped.

    Returns
    -------
    RobustH2Analysis
        Values, worst cases with their δ, bound, spectral abscissae.

    Notes
    -----
    On the dual-stage HDD problem (3 parameters, 38-state closed loop; 2 shared cores)
    the nominal, the 8 vertices and 1,000 samples take about 1 s; ``bound=True`` adds
    the time of :func:`guaranteed_h2_bound`, about 4 s with the default Taylor
    certificate (its docstring gives the other methods), and is skipped at once when a
    point is unstable.

    Raises
    ------
    ValueError
        If the plant and controller mix time bases, the continuous closed loop is
        not affine or has a feedthrough, the nominal closed loop is unstable,
        ``n_samples`` is negative, there are too many parameters for
        ``vertices=True``, or ``scenarios`` is not callable or returns matrices of the
        wrong shape.

    Examples
    --------
    >>> import control
    >>> P = control.ss(-1.0, [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 0.0]])
    >>> r = robust_h2_analysis(P, control.ss(-5.0, 1.0, -1.0, 0.0), n_samples=10)
    >>> bool(r.bound.bound >= r.worst - 1e-9)
    True
    """
    n_samples = check_positive_int(n_samples, "n_samples", minimum=0)
    K = as_lft_controller(K)
    if isinstance(K, (control.StateSpace, UncertainStateSpace)):
        _check_timebases(P, K)
    if scenarios is not None and not callable(scenarios):
        raise ValueError(f"scenarios: expected a callable, got {type(scenarios).__name__}")
    try:
        cl = closed_loop(P, K, nmeas=nmeas, ncon=ncon)
    except ValueError:
        if not (_is_discrete(P.dt) and _has_feedthrough(K)):
            raise
        cl = None  # a discrete loop with D_K that is not affine in δ: close point by point
    exact = scenarios is not None
    if exact:  # the given (exact) plants, closed point by point; no affine loop
        cl = None
        evaluate, sampler, k = _pointwise(P, K, nmeas, ncon, scenarios)
    elif cl is not None:
        k, discrete = cl.n_params, _is_discrete(cl.dt)
        scaling = ClosedLoopScaling.from_matrix(cl.nominal.A, discrete)

        def evaluate(deltas):
            return closed_loop_h2(cl, deltas, scaling)

        sampler = cl.sample_delta
    else:
        evaluate, sampler, k = _pointwise(P, K, nmeas, ncon)
    t0 = time.perf_counter()
    h0, a0 = evaluate(np.zeros((1, k)))
    if not np.isfinite(h0[0]):
        what = (
            f"spectral radius {np.exp(a0[0] * _dt_value(P.dt)):.6g}"
            if _is_discrete(P.dt)
            else f"abscissa {a0[0]:.4g} rad/s"
        )
        raise ValueError(f"K: does not stabilise the nominal plant ({what})")
    if vertices and k > 16:
        raise ValueError(f"vertices: {k} parameters give 2**{k} vertices; pass vertices=False")
    vd = _corners(k) if vertices and k else np.zeros((0, k))
    vh, va = evaluate(vd) if vd.shape[0] else (np.zeros(0), np.zeros(0))
    if n_samples and k:
        sd = sampler(n_samples, seed)
        sh, sa = evaluate(sd)
    else:
        sd, sh, sa = np.zeros((0, k)), np.zeros(0), np.zeros(0)
    t_points = time.perf_counter() - t0
    if not bound:
        gb = None
    elif exact:
        gb = GuaranteedBound(np.inf, False, "skipped (exact scenarios)", None, 0.0, "skipped")
    elif cl is None:
        gb = GuaranteedBound(np.inf, False, "skipped (not affine)", None, 0.0, "skipped")
    elif np.any(va >= 0) or np.any(sa >= 0):
        # an unstable point rules out any Lyapunov certificate: skip the SDP
        gb = GuaranteedBound(np.inf, False, "skipped (unstable points)", None, 0.0, "skipped")
    else:
        gb = guaranteed_h2_bound(cl, method=method, scaling=scaling, progress=progress)
    t_sdp = time.perf_counter() - t0 - t_points
    return RobustH2Analysis(
        nominal=float(h0[0]),
        vertex_h2=vh,
        vertex_deltas=vd,
        sample_h2=sh,
        sample_deltas=sd,
        bound=gb,
        vertex_abscissa=va,
        sample_abscissa=sa,
        closed_loop=cl,
        times={"points": t_points, "sdp": t_sdp},
    )


def _has_feedthrough(K) -> bool:
    return isinstance(K, control.StateSpace) and bool(np.any(np.asarray(K.D) != 0))


def _pointwise(P, K, nmeas, ncon, matrices=None):
    """Evaluator closing the loop at each δ from ``matrices`` (default ``P.matrices``)."""
    if isinstance(P, control.StateSpace):
        P = UncertainStateSpace(P, [])
    if not isinstance(P, UncertainStateSpace):
        raise ValueError(
            f"P: expected an UncertainStateSpace or control.StateSpace, got {type(P).__name__}"
        )
    nmeas = K.ninputs if nmeas is None else int(nmeas)
    ncon = K.noutputs if ncon is None else int(ncon)
    n, k, dt = P.shape[0], P.n_params, P.dt
    n_cl = n + K.nstates
    shape = P.basis.shape[1:]

    def plants(deltas):
        if matrices is None:
            return P.matrices(deltas)
        S = np.asarray(matrices(deltas), dtype=float)
        if S.shape != (deltas.shape[0], *shape):
            raise ValueError(
                f"scenarios: returned shape {S.shape}, expected {(deltas.shape[0], *shape)}"
            )
        return S

    S0 = closed_loop_points(plants(np.zeros((1, k))), n, K, nmeas, ncon)
    scaling = ClosedLoopScaling.from_matrix(S0[0, :n_cl, :n_cl], _is_discrete(dt))

    def evaluate(deltas):
        return points_h2(closed_loop_points(plants(deltas), n, K, nmeas, ncon), n_cl, dt, scaling)

    return evaluate, P.sample_delta, k
