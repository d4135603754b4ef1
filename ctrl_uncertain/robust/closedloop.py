"""Closed loops of an affine uncertain plant and their H2 norms at points of the box.

The closed loop ``F_l(P(δ), K)`` of an affine generalised plant with a strictly
proper certain controller is affine in δ (see
:mod:`ctrl_uncertain.uncertainty.interconnect`)::

    A(δ) = A₀ + Σ δ_i A_i,  B(δ) = B₀ + Σ δ_i B_i,  C(δ) = C₀ + Σ δ_i C_i,  D = 0.

Point values
------------
``‖T(δ)‖₂² = tr(C P Cᵀ)`` with ``A P + P Aᵀ + B Bᵀ = 0`` (Zhou, Doyle & Glover
1996, Lemma 4.4), evaluated on the time-scaled, state-balanced realisation of
``notes/findings.md`` ("H2 computations at HDD scale"):
``Ã = T⁻¹AT/ω₀``, ``B̃ = T⁻¹B/√ω₀``, ``C̃ = CT/√ω₀`` realise ``T(ω₀ s)``, whose
squared norm is ``‖T‖₂²/ω₀``; one ``(ω₀, T)`` from the nominal closed loop serves
every δ.

Discrete time (``dt`` > 0, issue 9): ``‖T(δ)‖₂² = tr(C P Cᵀ + D Dᵀ)`` with the Stein
equation ``A P Aᵀ − P + B Bᵀ = 0`` (the sum of squares of the impulse response; Chen &
Francis, *Optimal Sampled-Data Control Systems*, 1995, §2.3), on the state-balanced
realisation (no time scaling, ``ω₀ = 1``).  A feedthrough is allowed (finite norm).
Stability is ``ρ(A) < 1``; to keep one sign convention the "abscissa" reported for a
discrete loop is ``ln ρ(A) / dt``, the abscissa of the equivalent continuous poles
``s = ln z / dt`` (negative iff stable, in rad/s).

Point closed loops
------------------
:func:`closed_loop_points` closes the loop point by point on stacked plant matrices with
the general formulas (controller feedthrough ``D_K`` and ``D₂₂`` included, module
docstring of :mod:`ctrl_uncertain.uncertainty.interconnect`); it needs no affinity and serves
exactly sampled plants and loops that are not affine in δ.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from ..linalg import balance_states, time_scale
from ..uncertainty.interconnect import lft as uss_lft
from ..uncertainty.uss import UncertainStateSpace
from ._stein import _Stein
from .controller import as_lft_controller

__all__ = [
    "ClosedLoopScaling",
    "closed_loop",
    "closed_loop_h2",
    "closed_loop_points",
    "points_h2",
]


def closed_loop(P, K, nmeas: int | None = None, ncon: int | None = None) -> UncertainStateSpace:
    """Closed loop ``F_l(P(δ), K)`` of a generalised plant with a controller, checked for H2.

    Parameters
    ----------
    P : UncertainStateSpace or control.StateSpace
        Generalised plant, inputs ``[w; u]`` and outputs ``[z; y]``.
    K : control.StateSpace or Controller
        Controller with ``nmeas`` inputs and ``ncon`` outputs, ``u = +K y`` (a
        ``Controller`` with ``sign = -1`` is converted).
    nmeas : int, optional
        Number of measurements (default ``K.ninputs``).
    ncon : int, optional
        Number of controls (default ``K.noutputs``).

    Returns
    -------
    UncertainStateSpace
        Affine closed loop from ``w`` to ``z``; ``D = 0`` for every δ in continuous
        time (a discrete loop may have a feedthrough: its H2 norm is finite).

    Raises
    ------
    ValueError
        If the interconnection is not affine (see
        :func:`ctrl_uncertain.uncertainty.interconnect.lft`), the plant and controller
        mix continuous and discrete time, or a continuous closed loop has a
        feedthrough for some δ (infinite H2 norm; use ``D₁₁ = 0`` and a strictly
        proper controller).

    Examples
    --------
    >>> import control
    >>> P = control.ss(-1.0, [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 0.0]])
    >>> closed_loop(P, control.ss(-5.0, 1.0, -1.0, 0.0)).shape
    (2, 1, 1)
    """
    K = as_lft_controller(K)
    if isinstance(K, UncertainStateSpace) or not isinstance(
        K, (control.StateSpace, control.TransferFunction)
    ):
        raise ValueError(f"K: expected a certain control.StateSpace, got {type(K).__name__}")
    _check_timebases(P, K)
    cl = uss_lft(P, K, nmeas=nmeas, ncon=ncon)
    n = cl.shape[0]
    Dall = np.concatenate([cl.nominal.D[None], cl.basis[:, n:, n:]])
    if not _is_discrete(cl.dt) and np.any(Dall != 0):
        raise ValueError(
            "K: the closed loop has a nonzero feedthrough D (for some delta), so its H2 "
            "norm is infinite; use a plant with D11 = 0 and a strictly proper controller"
        )
    return cl


def _is_discrete(dt) -> bool:
    """True for a discrete time base (``dt`` > 0 or True)."""
    return dt is True or (dt is not None and dt is not False and float(dt) > 0)


def _dt_value(dt) -> float:
    """Sample time for the ln ρ / dt "abscissa" (1 when unspecified, ``dt = True``)."""
    return 1.0 if dt is True else float(dt)


def _check_timebases(P, K) -> None:
    """ValueError naming ``K`` when plant and controller mix time bases."""
    dp, dk = getattr(P, "dt", None), getattr(K, "dt", None)
    if dk is None or dp is None:
        return
    if _is_discrete(dp) != _is_discrete(dk) or (
        _is_discrete(dp) and dp is not True and dk is not True and float(dp) != float(dk)
    ):
        raise ValueError(
            f"K: its time base (dt = {dk}) differs from the plant's (dt = {dp}); "
            "mixing continuous and discrete systems is not supported (discretise the "
            "controller, e.g. control.c2d(K, Ts, 'tustin'))"
        )


@dataclass(frozen=True)
class ClosedLoopScaling:
    """Time scale and diagonal state scaling shared by every δ of a closed loop.

    ``Ã = T⁻¹ A T / ω₀``, ``B̃ = T⁻¹ B / √ω₀``, ``C̃ = C T / √ω₀`` with
    ``T = diag(d)`` realise ``G̃(s) = G(ω₀ s)``, so ``‖G‖₂² = ω₀ ‖G̃‖₂²``.

    Parameters
    ----------
    w0 : float
        Time scale ω₀ (rad/s).
    d : numpy.ndarray
        Diagonal of ``T``.
    n : int
        Number of states.

    Examples
    --------
    >>> s = ClosedLoopScaling(2.0, np.ones(1), 1)
    >>> s.w0
    2.0
    """

    w0: float
    d: np.ndarray
    n: int

    @classmethod
    def from_matrix(cls, a, discrete: bool = False) -> ClosedLoopScaling:
        """Scaling for a (nominal) state matrix: ω₀ = spectral radius, balanced states.

        Parameters
        ----------
        a : array_like, shape (n, n)
            State matrix.
        discrete : bool, optional
            Discrete-time matrix: no time scaling (ω₀ = 1), balanced states only.

        Returns
        -------
        ClosedLoopScaling
            The scaling.

        Examples
        --------
        >>> ClosedLoopScaling.from_matrix([[-1e4, 0.0], [0.0, -1.0]]).w0
        10000.0
        """
        a = np.asarray(a, dtype=float)
        if discrete:
            return cls(1.0, balance_states(a), a.shape[0])
        w0 = time_scale(a)
        return cls(w0, balance_states(a / w0), a.shape[0])

    def apply(self, S: np.ndarray) -> np.ndarray:
        """Scale stacked packed realisations ``[A B; C D]`` of shape (N, n + p, n + m).

        Parameters
        ----------
        S : numpy.ndarray
            Packed matrices (D is left as is).

        Returns
        -------
        numpy.ndarray
            ``[Ã B̃; C̃ D]`` of the same shape.

        Examples
        --------
        >>> s = ClosedLoopScaling(4.0, np.ones(1), 1)
        >>> s.apply(np.array([[[-4.0, 2.0], [2.0, 0.0]]])).tolist()
        [[[-1.0, 1.0], [1.0, 0.0]]]
        """
        n, d, w0 = self.n, self.d, self.w0
        out = np.array(S, dtype=float, copy=True)
        out[:, :n, :n] = S[:, :n, :n] / d[:, None] * d[None, :] / w0
        out[:, :n, n:] = S[:, :n, n:] / d[:, None] / np.sqrt(w0)
        out[:, n:, :n] = S[:, n:, :n] * d[None, :] / np.sqrt(w0)
        return out


def _h2_scaled(St: np.ndarray, n: int, discrete: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Squared H2 norms (scaled units) and spectral abscissae of scaled realisations.

    Continuous: ``D`` is ignored (the callers check it is zero).  Discrete: Stein
    equation plus ``tr(D Dᵀ)``; the second output is ``ln ρ(A)`` (per sample).  Both
    from one real Schur form per loop (``_stein._Stein``: ``ρ`` from its blocks, the
    gramian by the Cayley transform and ``trsyl``): ~17 % less time than ``eigvals``
    plus ``solve_discrete_lyapunov`` on 110-state loops, the same values to 1e-14.
    """
    N = St.shape[0]
    A, B, C = St[:, :n, :n], St[:, :n, n:], St[:, n:, :n]
    if discrete:
        dd = np.einsum("kij,kij->k", St[:, n:, n:], St[:, n:, n:])
        if n == 0:  # static: ρ = 0, ‖T‖₂² = tr(D Dᵀ)
            return np.maximum(dd, 0.0), np.full(N, np.log(1e-300))
        val, absc = np.full(N, np.inf), np.empty(N)
        for s in range(N):
            st = _Stein(A[s])
            absc[s] = np.log(max(st.radius, 1e-300))
            if st.radius < 1.0:
                q = st.gramian(B[s] @ B[s].T)
                tr = float(np.einsum("ij,jk,ik->", C[s], 0.5 * (q + q.T), C[s]))
                val[s] = max(tr + float(dd[s]), 0.0)
        return val, absc
    absc = np.max(np.linalg.eigvals(A).real, axis=1) if n else np.full(N, -np.inf)
    val = np.full(N, np.inf)
    for s in np.flatnonzero(absc < 0):
        q = sla.solve_continuous_lyapunov(A[s], -(B[s] @ B[s].T))
        val[s] = max(float(np.einsum("ij,jk,ik->", C[s], 0.5 * (q + q.T), C[s])), 0.0)
    return val, absc


def _stack_h2(S: np.ndarray, n: int, dt, scaling: ClosedLoopScaling):
    """H2 norms and abscissae (rad/s; discrete: ln ρ / dt) of packed closed loops."""
    discrete = _is_discrete(dt)
    val, absc = _h2_scaled(scaling.apply(S), n, discrete)
    if discrete:
        return np.sqrt(val), absc / _dt_value(dt)
    return np.sqrt(val * scaling.w0), absc * scaling.w0


def closed_loop_h2(cl: UncertainStateSpace, deltas, scaling: ClosedLoopScaling | None = None):
    """H2 norms and spectral abscissae of an affine closed loop at many δ.

    Parameters
    ----------
    cl : UncertainStateSpace
        Closed loop with ``D = 0`` (see :func:`closed_loop`).
    deltas : array_like, shape (N, k)
        Parameter values (any magnitude).
    scaling : ClosedLoopScaling, optional
        Default: from the nominal ``A``.

    Returns
    -------
    h2 : numpy.ndarray, shape (N,)
        ``‖T(δ)‖₂`` (``inf`` where unstable; discrete time: Stein equation, see the
        module docstring).
    abscissa : numpy.ndarray, shape (N,)
        ``max Re λ(A(δ))`` in rad/s; for a discrete loop ``ln ρ(A(δ)) / dt``
        (negative iff ``ρ < 1``).

    Raises
    ------
    ValueError
        If ``deltas`` has the wrong shape.

    Examples
    --------
    >>> import control
    >>> cl = UncertainStateSpace(control.ss(-2.0, 1.0, 1.0, 0.0), [np.diag([1.0, 0.0])])
    >>> h, a = closed_loop_h2(cl, [[0.0], [1.0]])
    >>> np.round(h**2, 12).tolist(), a.tolist()
    ([0.25, 0.5], [-2.0, -1.0])
    """
    if scaling is None:
        scaling = ClosedLoopScaling.from_matrix(cl.nominal.A, _is_discrete(cl.dt))
    return _stack_h2(cl.matrices(deltas), cl.shape[0], cl.dt, scaling)


def closed_loop_points(S, n: int, K, nmeas: int, ncon: int) -> np.ndarray:
    """Closed loops ``F_l(P, K)`` of stacked plant matrices, point by point.

    The general lower-LFT formulas (``R = (I − D₂₂ D_K)⁻¹``, ``R̃ = I + D_K R D₂₂``;
    see :mod:`ctrl_uncertain.uncertainty.interconnect`), vectorised over the stack, for any
    certain controller, also one with a feedthrough; no affinity in δ is needed.

    Parameters
    ----------
    S : array_like, shape (N, n + ny, n + nu)
        Packed plant matrices ``[A B; C D]``, inputs ``[w; u]``, outputs ``[z; y]``
        (e.g. ``P.matrices(deltas)`` or exactly sampled plants).
    n : int
        Number of plant states.
    K : control.StateSpace or Controller
        Controller with ``nmeas`` inputs and ``ncon`` outputs, ``u = +K y`` (a
        ``Controller`` with ``sign = -1`` is converted).
    nmeas : int
        Number of measurements (last outputs).
    ncon : int
        Number of controls (last inputs).

    Returns
    -------
    numpy.ndarray, shape (N, n + nk + nz, n + nk + nw)
        Packed closed loops, states ``(x_P, x_K)``.

    Raises
    ------
    ValueError
        If the sizes do not match or ``I − D₂₂ D_K`` is singular at some point.

    Examples
    --------
    >>> import control
    >>> P = control.ss(0.0, [[1.0, 1.0]], [[1.0], [1.0]], 0.0)      # w, u -> z, y
    >>> S = np.block([[P.A, P.B], [P.C, P.D]])[None]
    >>> float(closed_loop_points(S, 1, control.ss([], [], [], [[-2.0]]), 1, 1)[0, 0, 0])
    -2.0
    """
    S = np.asarray(S, dtype=float)
    K = as_lft_controller(K)
    if S.ndim != 3 or S.shape[1] <= n or S.shape[2] <= n:
        raise ValueError(f"S: expected a stack of shape (N, n + ny, n + nu), got {S.shape}")
    ak, bk, ck, dk = (np.asarray(getattr(K, m), dtype=float) for m in "ABCD")
    ny, nu = S.shape[1] - n, S.shape[2] - n
    if dk.shape != (ncon, nmeas) or not (0 < nmeas < ny and 0 < ncon < nu):
        raise ValueError(
            f"K: has {dk.shape[1]} inputs and {dk.shape[0]} outputs; expected nmeas = "
            f"{nmeas} and ncon = {ncon} for a plant with {ny} outputs and {nu} inputs"
        )
    nz, nw = ny - nmeas, nu - ncon
    A, B1, B2 = S[:, :n, :n], S[:, :n, n : n + nw], S[:, :n, n + nw :]
    C1, C2 = S[:, n : n + nz, :n], S[:, n + nz :, :n]
    D11, D12 = S[:, n : n + nz, n : n + nw], S[:, n : n + nz, n + nw :]
    D21, D22 = S[:, n + nz :, n : n + nw], S[:, n + nz :, n + nw :]
    E = np.eye(nmeas) - D22 @ dk
    if np.any(np.linalg.cond(E) > 1e12):
        raise ValueError("K: the algebraic loop I - D22 D_K is singular (ill-posed feedback)")
    R = np.linalg.inv(E)
    Rt = np.eye(ncon) + dk @ R @ D22
    RtDk, RtCk, BkR = Rt @ dk, Rt @ ck, bk @ R
    top = np.concatenate([A + B2 @ RtDk @ C2, B2 @ RtCk], axis=2)
    bot = np.concatenate([BkR @ C2, ak + BkR @ D22 @ ck], axis=2)
    Acl = np.concatenate([top, bot], axis=1)
    Bcl = np.concatenate([B1 + B2 @ RtDk @ D21, BkR @ D21], axis=1)
    Ccl = np.concatenate([C1 + D12 @ RtDk @ C2, D12 @ RtCk], axis=2)
    Dcl = D11 + D12 @ RtDk @ D21
    return np.concatenate(
        [np.concatenate([Acl, Bcl], axis=2), np.concatenate([Ccl, Dcl], axis=2)], axis=1
    )


def points_h2(Scl, n: int, dt, scaling: ClosedLoopScaling | None = None):
    """H2 norms and abscissae of packed closed loops (e.g. from :func:`closed_loop_points`).

    Parameters
    ----------
    Scl : array_like, shape (N, n + nz, n + nw)
        Packed closed loops.
    n : int
        Number of closed-loop states.
    dt : float or True or None
        Time base (0 or None: continuous).
    scaling : ClosedLoopScaling, optional
        Default: from the first loop's ``A``.

    Returns
    -------
    h2 : numpy.ndarray, shape (N,)
        ``‖T‖₂``; ``inf`` where unstable or, in continuous time, where ``D ≠ 0``.
    abscissa : numpy.ndarray, shape (N,)
        ``max Re λ`` (rad/s), or ``ln ρ / dt`` in discrete time.

    Examples
    --------
    >>> h, a = points_h2(np.array([[[0.5, 1.0], [1.0, 0.0]]]), 1, 1.0)
    >>> round(float(h[0] ** 2), 12), round(float(a[0]), 6)      # Σ 0.25^k = 4/3
    (1.333333333333, -0.693147)
    """
    Scl = np.asarray(Scl, dtype=float)
    if scaling is None:
        scaling = ClosedLoopScaling.from_matrix(Scl[0, :n, :n], _is_discrete(dt))
    h, a = _stack_h2(Scl, n, dt, scaling)
    if not _is_discrete(dt):
        h = np.where(np.any(Scl[:, n:, n:] != 0, axis=(1, 2)), np.inf, h)
    return h, a
