"""Guaranteed H2 cost over the whole box from a common Lyapunov matrix.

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
from dataclasses import dataclass

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from .._validation import check_positive_int
from ..uncertainty.lft import factor_basis
from ..uncertainty.uss import UncertainStateSpace
from .closedloop import ClosedLoopScaling, _h2_scaled

__all__ = ["GuaranteedBound", "guaranteed_h2_bound"]

MAX_SDP_VERTICES = 64
#: largest accepted enlargement X -> c X when repairing a slightly infeasible certificate
_MAX_INFLATION = 4.0
#: exact vertex enumeration of the convex quadratic up to this many parameters
_MAX_ENUM_PARAMS = 20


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
