"""Robust H2 analysis of an affine uncertain closed loop.

The closed loop ``F_l(P(δ), K)`` of an affine generalised plant with a strictly
proper certain controller is affine in δ (see
:mod:`ctrl_uncertain.robust.interconnect`)::

    A(δ) = A₀ + Σ δ_i A_i,  B(δ) = B₀ + Σ δ_i B_i,  C(δ) = C₀ + Σ δ_i C_i,  D = 0.

Point values
------------
``‖T(δ)‖₂² = tr(C P Cᵀ)`` with ``A P + P Aᵀ + B Bᵀ = 0`` (Zhou, Doyle & Glover
1996, Lemma 4.4), evaluated on the time-scaled, state-balanced realisation of
``notes/findings.md`` ("H2 computations at HDD scale"):
``Ã = T⁻¹AT/ω₀``, ``B̃ = T⁻¹B/√ω₀``, ``C̃ = CT/√ω₀`` realise ``T(ω₀ s)``, whose
squared norm is ``‖T‖₂²/ω₀``; one ``(ω₀, T)`` from the nominal closed loop serves
every δ.

Guaranteed cost over the box (quadratic H2 performance)
-------------------------------------------------------
If a common ``X ≻ 0`` satisfies, for every δ of the box,

    (L1)  [[A(δ) X + X A(δ)ᵀ, B(δ)], [B(δ)ᵀ, −I]] ≺ 0
    (L2)  [[Z, C(δ) X], [X C(δ)ᵀ, X]] ⪰ 0,

then ``A(δ)X + XA(δ)ᵀ + B(δ)B(δ)ᵀ ≺ 0`` (Schur complement of L1) gives
``X ≻ P(δ)`` (the gramian) and robust stability, and
``‖T(δ)‖₂² = tr(C P Cᵀ) ≤ tr(C X Cᵀ) ≤ tr Z`` (Schur complement of L2):
``√tr Z`` bounds the H2 norm on the whole box.  Both matrices are affine in
``(A, B, C)`` jointly for fixed ``(X, Z)``, hence affine in δ, so holding them at
the ``2^k`` vertices implies them on the convex hull, i.e. the box
(Boyd, El Ghaoui, Feron & Balakrishnan, *Linear Matrix Inequalities in System
and Control Theory*, SIAM 1994, §6.2 and §10.2; Paganini & Feron, "Linear
matrix inequality methods for robust H2 analysis: a survey with comparisons",
in *Advances in LMI Methods in Control*, SIAM 2000).

With many parameters the vertices are replaced by full-block scalings: writing
the δ_i-term of an LMI as ``δ_i (L_i M_i + M_iᵀ L_iᵀ)`` with ``L_i`` constant
(a rank factorisation of the basis matrix, ``M_i`` linear in ``X``), for any
``S_i ≻ 0`` and ``|δ_i| ≤ 1``

    δ_i (L_i M_i + M_iᵀ L_iᵀ) ⪯ L_i S_i L_iᵀ + M_iᵀ S_i⁻¹ M_i,

so ``[[F₀ + Σ L_i S_i L_iᵀ, M₁ᵀ, …], [M₁, −S₁, …], …] ⪯ 0`` implies
``F(δ) ⪯ 0`` on the box (Young's inequality and a Schur complement; the
scaled-bounded-real / D-scaling relaxation, e.g. Scherer, "LMI relaxations in
robust control", *Eur. J. Control* 12, 2006).  It is more conservative than the
vertex test but grows linearly in k.

The bound returned is verified a posteriori in numpy: in vertex mode
``A_v X + X A_vᵀ + B_v B_vᵀ ⪯ 0`` is checked at every vertex (a small violation
is repaired by enlarging ``X``, which keeps the certificate exact), and the
reported value is ``max_δ tr(C(δ) X C(δ)ᵀ)`` over the box — a convex quadratic in
δ, so its maximum sits at a vertex and is computed exactly.
"""

from __future__ import annotations

import itertools
import time
import warnings
from dataclasses import dataclass, field

import control
import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .._validation import check_positive_int
from ..h2 import balance_states, time_scale
from ..uncertainty.lft import factor_basis
from ..uncertainty.uss import UncertainStateSpace
from .interconnect import lft as uss_lft

__all__ = [
    "ClosedLoopScaling",
    "GuaranteedBound",
    "RobustH2Analysis",
    "closed_loop",
    "closed_loop_h2",
    "guaranteed_h2_bound",
    "robust_h2_analysis",
]

#: vertex-mode SDP up to this many vertices (2**6); full-block scalings above
MAX_SDP_VERTICES = 64
#: largest accepted enlargement X -> c X when repairing a slightly infeasible certificate
_MAX_INFLATION = 4.0
#: exact vertex enumeration of the convex quadratic up to this many parameters
_MAX_ENUM_PARAMS = 20


def closed_loop(P, K, nmeas: int | None = None, ncon: int | None = None) -> UncertainStateSpace:
    """Closed loop ``F_l(P(δ), K)`` of a generalised plant with a controller, checked for H2.

    Parameters
    ----------
    P : UncertainStateSpace or control.StateSpace
        Generalised plant, inputs ``[w; u]`` and outputs ``[z; y]``.
    K : control.StateSpace
        Controller with ``nmeas`` inputs and ``ncon`` outputs.
    nmeas : int, optional
        Number of measurements (default ``K.ninputs``).
    ncon : int, optional
        Number of controls (default ``K.noutputs``).

    Returns
    -------
    UncertainStateSpace
        Affine closed loop from ``w`` to ``z`` with ``D = 0`` for every δ.

    Raises
    ------
    ValueError
        If the interconnection is not affine (see
        :func:`ctrl_uncertain.robust.interconnect.lft`), or the closed loop has a
        feedthrough for some δ (infinite H2 norm; use ``D₁₁ = 0`` and a strictly
        proper controller).

    Examples
    --------
    >>> import control
    >>> P = control.ss(-1.0, [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 0.0]])
    >>> closed_loop(P, control.ss(-5.0, 1.0, -1.0, 0.0)).shape
    (2, 1, 1)
    """
    if isinstance(K, UncertainStateSpace) or not isinstance(
        K, (control.StateSpace, control.TransferFunction)
    ):
        raise ValueError(f"K: expected a certain control.StateSpace, got {type(K).__name__}")
    cl = uss_lft(P, K, nmeas=nmeas, ncon=ncon)
    n = cl.shape[0]
    Dall = np.concatenate([cl.nominal.D[None], cl.basis[:, n:, n:]])
    if np.any(Dall != 0):
        raise ValueError(
            "K: the closed loop has a nonzero feedthrough D (for some delta), so its H2 "
            "norm is infinite; use a plant with D11 = 0 and a strictly proper controller"
        )
    return cl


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
    def from_matrix(cls, a) -> ClosedLoopScaling:
        """Scaling for a (nominal) state matrix: ω₀ = spectral radius, balanced states.

        Parameters
        ----------
        a : array_like, shape (n, n)
            State matrix.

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


def _h2_scaled(St: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Squared H2 norms (scaled units) and spectral abscissae of scaled realisations."""
    N = St.shape[0]
    A, B, C = St[:, :n, :n], St[:, :n, n:], St[:, n:, :n]
    absc = np.max(np.linalg.eigvals(A).real, axis=1) if n else np.full(N, -np.inf)
    val = np.full(N, np.inf)
    for s in np.flatnonzero(absc < 0):
        q = sla.solve_continuous_lyapunov(A[s], -(B[s] @ B[s].T))
        val[s] = max(float(np.einsum("ij,jk,ik->", C[s], 0.5 * (q + q.T), C[s])), 0.0)
    return val, absc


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
        ``‖T(δ)‖₂`` (``inf`` where unstable).
    abscissa : numpy.ndarray, shape (N,)
        ``max Re λ(A(δ))`` in rad/s.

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
        scaling = ClosedLoopScaling.from_matrix(cl.nominal.A)
    S = scaling.apply(cl.matrices(deltas))
    val, absc = _h2_scaled(S, cl.shape[0])
    return np.sqrt(val * scaling.w0), absc * scaling.w0


def _corners(k: int) -> np.ndarray:
    if k == 0:
        return np.zeros((1, 0))
    return np.array(list(itertools.product((-1.0, 1.0), repeat=k)))


@dataclass(frozen=True)
class GuaranteedBound:
    """Result of :func:`guaranteed_h2_bound`.

    Parameters
    ----------
    bound : float
        Upper bound of ``‖T(δ)‖₂`` over the whole box (``inf`` if not certified).
    certified : bool
        Whether the LMIs were feasible and verified: robust (quadratic) stability
        and the bound hold on the box.
    method : str
        ``"vertex"`` or ``"scaling"``.
    X : numpy.ndarray or None
        The common Lyapunov matrix, in the closed loop's own coordinates and units.
    solve_time : float
        Seconds spent in the SDP solver.
    status : str
        Solver status.
    inflation : float
        Factor ``c ≥ 1`` by which the solver's ``X`` was enlarged to pass the
        numerical check (1 when it passed as is).

    Examples
    --------
    >>> GuaranteedBound(1.0, True, "vertex", None, 0.0, "optimal").certified
    True
    """

    bound: float
    certified: bool
    method: str
    X: np.ndarray | None
    solve_time: float
    status: str
    inflation: float = 1.0


def _quad_box_max(Cs: np.ndarray, X: np.ndarray) -> float:
    """``max_{δ ∈ box} tr(C(δ) X C(δ)ᵀ)``, ``C(δ) = Cs[0] + Σ δ_i Cs[i]``, at the vertices."""
    k = Cs.shape[0] - 1
    G = np.einsum("iab,bc,jac->ij", Cs, X, Cs)  # Gram matrix of the C_i in the X inner product
    if k == 0:
        return float(G[0, 0])
    if k > _MAX_ENUM_PARAMS:
        # Cauchy–Schwarz: tr(C X Cᵀ) ≤ (Σ |δ_i| ‖C_i‖_X)² on the box
        return float(np.sum(np.sqrt(np.clip(np.diag(G), 0, None))) ** 2)
    best = -np.inf
    for chunk in np.array_split(_corners(k), max(1, 2 ** max(k - 14, 0))):
        e = np.hstack([np.ones((chunk.shape[0], 1)), chunk])
        best = max(best, float(np.max(np.einsum("ni,ij,nj->n", e, G, e))))
    return best


def guaranteed_h2_bound(
    cl: UncertainStateSpace,
    method: str = "auto",
    scaling: ClosedLoopScaling | None = None,
    margin: float = 1e-6,
    solver: str = "auto",
    eps: float = 1e-4,
    max_iters: int = 5000,
) -> GuaranteedBound:
    """Guaranteed H2 cost of an affine closed loop over the whole box ‖δ‖∞ ≤ 1.

    Solves ``min tr Z`` subject to (L1), (L2) of the module docstring, at every
    vertex (``method="vertex"``) or with full-block scalings
    (``method="scaling"``), on the time-scaled, balanced closed loop with the
    output normalised by the nominal norm and the states whitened by the
    nominal gramian (``P₀ = L Lᵀ``, ``x = L x̂``, so that ``X ≈ I``).
    Interior-point CLARABEL forms dense barrier Hessians of every PSD cone
    (cost ~ size⁶), which rules out the Schur-complement form at HDD size; the
    vertex form drops the Schur-complement cones, so CLARABEL handles HDD-size
    loops (38 states, 8 vertices) in a few minutes; SCS (first order) is faster
    but its ~1e-4 residuals usually fail the numerical check.
    Solver accuracy only affects tightness: the certificate is verified and,
    if needed, repaired in numpy (see the module docstring), so the returned
    bound is rigorous.

    Parameters
    ----------
    cl : UncertainStateSpace
        Closed loop with ``D = 0`` (see :func:`closed_loop`).
    method : {"auto", "vertex", "scaling"}, optional
        ``"auto"``: vertices if ``2^k ≤ 64``, else scalings.
    scaling : ClosedLoopScaling, optional
        Default: from the nominal ``A``.
    margin : float, optional
        Strictness margin ε of (L1) in scaled units (``⪯ −ε I``); it absorbs the
        solver's residuals so that the numerical check passes.
    solver : {"auto", "CLARABEL", "SCS"}, optional
        ``"auto"``: CLARABEL for the vertex form or at most 16 states, else SCS.
    eps : float, optional
        SCS tolerance (``eps_abs = eps_rel``).
    max_iters : int, optional
        SCS iteration limit.

    Returns
    -------
    GuaranteedBound
        The bound and certificate; ``bound = inf``, ``certified = False`` (with a
        warning) if the SDP is infeasible, e.g. the closed loop is not
        quadratically stable on the box.

    Raises
    ------
    ValueError
        If ``method`` is unknown, ``margin`` is not positive, or the nominal closed
        loop is unstable.

    Examples
    --------
    >>> import control
    >>> cl = UncertainStateSpace(control.ss(-2.0, 1.0, 1.0, 0.0), [np.diag([1.0, 0.0])])
    >>> res = guaranteed_h2_bound(cl)
    >>> res.certified, bool(abs(res.bound - 1 / np.sqrt(2)) < 1e-3)
    (True, True)
    """
    if method not in ("auto", "vertex", "scaling"):
        raise ValueError(f"method: expected 'auto', 'vertex' or 'scaling', got {method!r}")
    if not (np.isfinite(margin) and margin > 0):
        raise ValueError(f"margin: must be a positive number, got {margin}")
    if solver not in ("auto", "CLARABEL", "SCS"):
        raise ValueError(f"solver: expected 'auto', 'CLARABEL' or 'SCS', got {solver!r}")
    if not (np.isfinite(eps) and eps > 0):
        raise ValueError(f"eps: must be a positive number, got {eps}")
    max_iters = check_positive_int(max_iters, "max_iters")
    n, nz, nw = cl.shape
    if solver == "auto":
        solver = "CLARABEL" if method == "vertex" or n <= 16 else "SCS"

    k = cl.n_params
    if method == "auto":
        method = "vertex" if 2**k <= MAX_SDP_VERTICES else "scaling"
    if scaling is None:
        scaling = ClosedLoopScaling.from_matrix(cl.nominal.A)
    S0 = scaling.apply(cl.matrices(np.zeros((1, k))))[0]
    h0sq, absc = _h2_scaled(S0[None], n)
    if not np.isfinite(h0sq[0]):
        raise ValueError(
            f"cl: the nominal closed loop is unstable (abscissa {absc[0] * scaling.w0:.4g})"
        )
    # second change of coordinates x̃ = L x̂ with P₀ = L Lᵀ: nominal gramian -> I, norm -> 1
    P0 = sla.solve_continuous_lyapunov(S0[:n, :n], -(S0[:n, n:] @ S0[:n, n:].T))
    lam, V = np.linalg.eigh(0.5 * (P0 + P0.T))
    root = np.sqrt(np.clip(lam, 1e-12 * max(lam[-1], 1e-300), None))
    Lm, Li = V * root[None, :], V.T / root[:, None]
    hn = np.sqrt(max(h0sq[0], 1e-300))
    basis = np.concatenate([S0[None], scaling.apply(cl.basis) if k else np.zeros((0,) + S0.shape)])
    Sh = basis.copy()
    Sh[:, :n, :n] = Li @ basis[:, :n, :n] @ Lm
    Sh[:, :n, n:] = Li @ basis[:, :n, n:]
    Sh[:, n:, :n] = basis[:, n:, :n] @ Lm / hn
    As, Bs, Cs = Sh[:, :n, :n], Sh[:, :n, n:], Sh[:, n:, :n]
    X = cp.Variable((n, n), symmetric=True)
    Z = cp.Variable((nz, nz), symmetric=True) if method == "scaling" else None
    eps = margin
    # vertex form: X ≻ 0 follows from A_v X + X A_vᵀ ≺ 0 with A_v Hurwitz (checked in _verify)
    cons = [X >> eps * np.eye(n)] if method == "scaling" else []

    def sym(M):
        return 0.5 * (M + M.T)

    if method == "vertex":
        # at a vertex, (L1) <=> A_v X + X A_vᵀ + B_v B_vᵀ ≺ 0 and (L2) <=> Z ⪰ C_v X C_vᵀ
        # (Schur complements): same feasible set, smaller cones, and tr Z -> a scalar t
        t = cp.Variable()
        for dv in _corners(k):
            Av = As[0] + np.tensordot(dv, As[1:], axes=(0, 0))
            Bv = Bs[0] + np.tensordot(dv, Bs[1:], axes=(0, 0))
            Cv = Cs[0] + np.tensordot(dv, Cs[1:], axes=(0, 0))
            cons.append(sym(Av @ X + X @ Av.T + Bv @ Bv.T) << -eps * np.eye(n))
            cons.append(cp.trace((Cv.T @ Cv) @ X) <= t)
        objective = t
    else:
        F1 = cp.bmat([[As[0] @ X + X @ As[0].T, Bs[0]], [Bs[0].T, -np.eye(nw)]])
        F2 = -cp.bmat([[Z, Cs[0] @ X], [X @ Cs[0].T, X]])
        blocks1, blocks2 = [], []
        if k:
            fac = factor_basis(np.concatenate([As[1:], Bs[1:]], axis=2))
            for L, R in fac:
                r = L.shape[1]
                if r == 0:
                    continue
                Si = cp.Variable((r, r), symmetric=True)
                cons.append(Si >> eps * np.eye(r))
                Lf = np.vstack([L, np.zeros((nw, r))])
                Mi = cp.hstack([R[:, :n] @ X, R[:, n:]])
                blocks1.append((Lf, Mi, Si))
            facc = factor_basis(np.concatenate([Cs[1:], np.zeros((k, nz, 1))], axis=2))
            for L, R in facc:
                r = L.shape[1]
                if r == 0:
                    continue
                Ti = cp.Variable((r, r), symmetric=True)
                cons.append(Ti >> eps * np.eye(r))
                Lf = np.vstack([-L, np.zeros((n, r))])
                Mi = cp.hstack([np.zeros((r, nz)), R[:, :n] @ X])
                blocks2.append((Lf, Mi, Ti))

        def scaled(F0, blocks):
            if not blocks:
                return sym(F0)
            top = F0 + sum(Lf @ Si @ Lf.T for Lf, _, Si in blocks)
            rs = [Si.shape[0] for _, _, Si in blocks]
            rows = [[top] + [Mi.T for _, Mi, _ in blocks]]
            for a, (_, Mi, Si) in enumerate(blocks):
                row = [Mi]
                for b in range(len(blocks)):
                    row.append(-Si if a == b else np.zeros((rs[a], rs[b])))
                rows.append(row)
            return sym(cp.bmat(rows))

        big1 = scaled(F1, blocks1)
        cons.append(big1 << -eps * np.eye(big1.shape[0]))
        big2 = scaled(F2, blocks2)
        cons.append(big2 << 0)
        objective = cp.trace(Z)
    prob = cp.Problem(cp.Minimize(objective), cons)
    t0 = time.perf_counter()
    status, certified, infl, Xv = "error", False, np.inf, None
    for name in dict.fromkeys((solver, "SCS")):
        if name == "SCS":
            opts = {"eps_abs": eps, "eps_rel": eps, "max_iters": max_iters}
        else:  # default settings: looser tolerances fail the numerical check on HDD loops
            opts = {}
        try:
            prob.solve(solver=name, **opts)
        except cp.error.SolverError as exc:
            status = f"solver error: {exc}"
            continue
        status = str(prob.status)
        if status.startswith("infeasible"):
            break  # no common X: a certificate cannot exist, another solver will not help
        if X.value is None:
            continue
        # an inaccurate solution may still verify; if not, try the next solver
        certified, Xv, infl = _verify(As, Bs, 0.5 * (X.value + X.value.T), method, k)
        if certified:
            break
    solve_time = time.perf_counter() - t0
    if not certified:
        warnings.warn(
            f"guaranteed_h2_bound: no verified common Lyapunov certificate ({method} SDP "
            f"status {status}); the closed loop may not be quadratically stable on the box",
            stacklevel=2,
        )
        return GuaranteedBound(np.inf, False, method, None, solve_time, status, infl)
    val = _quad_box_max(Cs, Xv)
    if Z is not None and Z.value is not None:
        val = min(val, float(np.trace(Z.value)))
    bound = np.sqrt(scaling.w0) * hn * np.sqrt(max(val, 0.0))
    # back to the closed loop's coordinates: x = T x̃, T = diag(d s), time unit 1/ω₀
    Tt = scaling.d[:, None] * Lm  # x = diag(d) L x̂
    Xorig = Tt @ Xv @ Tt.T  # A X + X Aᵀ + B Bᵀ = ω₀ T (Â X̂ + X̂ Âᵀ + B̂ B̂ᵀ) Tᵀ
    return GuaranteedBound(float(bound), True, method, Xorig, solve_time, str(status), infl)


def _verify(As, Bs, X, method, k) -> tuple[bool, np.ndarray, float]:
    """Check (L1) numerically; in vertex mode repair small violations by scaling X."""
    lam = np.linalg.eigvalsh(X)
    if lam[0] <= 0:
        return False, X, np.inf
    if method != "vertex":
        # the scaled LMI was solved with a margin; check a set of vertices/samples
        test = _corners(k) if k <= 12 else np.random.default_rng(0).choice([-1.0, 1.0], (4096, k))
    else:
        test = _corners(k)
    c = 1.0
    for dv in test:
        Av = As[0] + np.tensordot(dv, As[1:], axes=(0, 0))
        Bv = Bs[0] + np.tensordot(dv, Bs[1:], axes=(0, 0))
        Y = Av @ X + X @ Av.T
        ymax = np.linalg.eigvalsh(0.5 * (Y + Y.T))[-1]
        eta = np.linalg.eigvalsh(0.5 * (Y + Y.T) + Bv @ Bv.T)[-1]
        if eta <= 0:
            continue
        if ymax >= 0:
            return False, X, np.inf
        # c Y + B Bᵀ ⪯ (c − 1) ymax I + η I ⪯ 0 for c ≥ 1 + η / |ymax|
        c = max(c, 1.0 + eta / -ymax)
    if c > _MAX_INFLATION:
        return False, X, c
    return True, X * c, c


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
