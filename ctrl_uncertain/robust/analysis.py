"""Robust H2 analysis of an affine uncertain closed loop: nominal, vertices, samples, bound.

Point values come from :mod:`.closedloop`, the guaranteed bound over the box from
:mod:`.bound`; :func:`robust_h2_analysis` puts them together.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .._validation import check_positive_int
from ..uncertainty.uss import UncertainStateSpace
from .bound import GuaranteedBound, _corners, guaranteed_h2_bound
from .closedloop import ClosedLoopScaling, closed_loop, closed_loop_h2

__all__ = [
    "ClosedLoopScaling",
    "GuaranteedBound",
    "RobustH2Analysis",
    "closed_loop",
    "closed_loop_h2",
    "guaranteed_h2_bound",
    "robust_h2_analysis",
]


@dataclass(frozen=True)
class RobustH2Analysis:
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
        ``max Re λ(A_cl)`` at each vertex [rad/s].
    sample_abscissa : numpy.ndarray
        ``max Re λ(A_cl)`` at each sample [rad/s].
    closed_loop : UncertainStateSpace
        The affine closed loop.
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
    closed_loop: UncertainStateSpace
    times: dict = field(default_factory=dict)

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
        """The common-Lyapunov certificate holds: stability and the bound on the whole box."""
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
        b = self.bound.bound if self.bound is not None else float("nan")
        return (
            f"H2 nominal {self.nominal:.6g}, worst vertex {self.worst_vertex[0]:.6g}, "
            f"worst of {self.sample_h2.size} samples {self.worst_sample[0]:.6g}, "
            f"guaranteed bound {b:.6g}"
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
) -> RobustH2Analysis:
    """Closed-loop H2 norm of ``F_l(P(δ), K)`` over the uncertainty box.

    Evaluates the nominal, every vertex (``2^k``) and ``n_samples`` uniform
    samples (see the module docstring for the scaled Lyapunov evaluation), and
    the guaranteed bound of :func:`guaranteed_h2_bound`.

    Parameters
    ----------
    P : UncertainStateSpace or control.StateSpace
        Generalised plant, inputs ``[w; u]``, outputs ``[z; y]``.
    K : control.StateSpace
        Strictly proper controller (``nmeas`` inputs, ``ncon`` outputs).
    n_samples : int, optional
        Number of random δ (0 for none).
    seed : int, numpy.random.Generator or None, optional
        Seed of the samples.
    nmeas : int, optional
        Number of measurements (default ``K.ninputs``).
    ncon : int, optional
        Number of controls (default ``K.noutputs``).
    bound : bool, optional
        Compute the guaranteed bound (an SDP).
    method : {"auto", "vertex", "scaling"}, optional
        SDP formulation (see :func:`guaranteed_h2_bound`).
    vertices : bool, optional
        Evaluate every vertex (refused above 16 parameters).

    Returns
    -------
    RobustH2Analysis
        Values, worst cases with their δ, bound, spectral abscissae.

    Raises
    ------
    ValueError
        If the closed loop is not affine or has a feedthrough, the nominal closed
        loop is unstable, ``n_samples`` is negative, or there are too many
        parameters for ``vertices=True``.

    Examples
    --------
    >>> import control
    >>> P = control.ss(-1.0, [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 0.0]])
    >>> r = robust_h2_analysis(P, control.ss(-5.0, 1.0, -1.0, 0.0), n_samples=10)
    >>> bool(r.bound.bound >= r.worst - 1e-9)
    True
    """
    n_samples = check_positive_int(n_samples, "n_samples", minimum=0)
    cl = closed_loop(P, K, nmeas=nmeas, ncon=ncon)
    k = cl.n_params
    scaling = ClosedLoopScaling.from_matrix(cl.nominal.A)
    t0 = time.perf_counter()
    h0, a0 = closed_loop_h2(cl, np.zeros((1, k)), scaling)
    if not np.isfinite(h0[0]):
        raise ValueError(f"K: does not stabilise the nominal plant (abscissa {a0[0]:.4g} rad/s)")
    if vertices and k > 16:
        raise ValueError(f"vertices: {k} parameters give 2**{k} vertices; pass vertices=False")
    vd = _corners(k) if vertices and k else np.zeros((0, k))
    vh, va = closed_loop_h2(cl, vd, scaling) if vd.shape[0] else (np.zeros(0), np.zeros(0))
    if n_samples and k:
        sd = cl.sample_delta(n_samples, seed)
        sh, sa = closed_loop_h2(cl, sd, scaling)
    else:
        sd, sh, sa = np.zeros((0, k)), np.zeros(0), np.zeros(0)
    t_points = time.perf_counter() - t0
    if not bound:
        gb = None
    elif np.any(va >= 0) or np.any(sa >= 0):
        # an unstable point rules out any common Lyapunov certificate: skip the SDP
        gb = GuaranteedBound(np.inf, False, "skipped (unstable points)", None, 0.0, "skipped")
    else:
        gb = guaranteed_h2_bound(cl, method=method, scaling=scaling)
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
