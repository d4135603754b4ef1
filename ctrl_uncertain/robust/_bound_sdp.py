"""SDP formulations of the guaranteed H2 bound (see :mod:`ctrl_uncertain.robust.bound`).

Every builder takes the whitened stacks ``As, Bs, Cs`` (index 0 the nominal, index
i the δ_i basis term), builds a cvxpy problem and returns it with a function that
reads the solver's certificate as plain numpy arrays.  Checking the certificate
and turning it into a bound is done in :mod:`.bound`, never from the solver's
objective value.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from ..uncertainty.lft import factor_basis

#: largest accepted enlargement X -> c X when repairing a slightly infeasible certificate
_MAX_INFLATION = 4.0
#: exact vertex enumeration of the convex quadratic up to this many parameters
_MAX_ENUM_PARAMS = 20


def corners(k: int) -> np.ndarray:
    """The ``2^k`` vertices of the box ``[-1, 1]^k``, shape (2^k, k)."""
    if k == 0:
        return np.zeros((1, 0))
    return np.array(list(itertools.product((-1.0, 1.0), repeat=k)))


def grid3(k: int) -> np.ndarray:
    """The ``3^k`` points of ``{−1, 0, 1}^k``, shape (3^k, k)."""
    if k == 0:
        return np.zeros((1, 0))
    return np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=k)))


def at(stack: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """Affine matrix ``stack[0] + Σ δ_i stack[i]``; for deltas of shape (N, k), N of them."""
    delta = np.asarray(delta, dtype=float)
    return stack[0] + np.tensordot(delta, stack[1:], axes=(delta.ndim - 1, 0))


def _sym(M):
    return 0.5 * (M + M.T)


def lyapunov_term(A, X, discrete: bool):
    """``A X + X Aᵀ`` (continuous time) or ``A X Aᵀ − X`` (discrete time, Stein)."""
    return A @ X @ A.T - X if discrete else A @ X + X @ A.T


def vertex_sdp(As, Bs, Cs, margin: float, discrete: bool = False) -> tuple[cp.Problem, Callable]:
    """Common ``X``: ``A_v X + X A_vᵀ + B_v B_vᵀ ⪯ −ε I``, ``tr(C_v X C_vᵀ) ≤ t`` at every vertex.

    Discrete time: ``A_v X A_vᵀ − X + B_v B_vᵀ ⪯ −ε I``, the Schur complement of
    ``[[X, A X, B], [X Aᵀ, X, 0], [Bᵀ, 0, I]] ≻ 0``, which is affine in ``(A, B)``
    for fixed ``X``, so the vertices again imply the box (Boyd et al. 1994, §2.2).

    At a vertex the (L1), (L2) LMIs of :mod:`.bound` are equivalent to these
    (Schur complements): same feasible set, smaller cones, ``tr Z`` -> a scalar.
    """
    n, k = As.shape[1], As.shape[0] - 1
    X, t = cp.Variable((n, n), symmetric=True), cp.Variable()
    cons = []
    for dv in corners(k):
        Av, Bv, Cv = at(As, dv), at(Bs, dv), at(Cs, dv)
        cons.append(_sym(lyapunov_term(Av, X, discrete) + Bv @ Bv.T) << -margin * np.eye(n))
        cons.append(cp.trace((Cv.T @ Cv) @ X) <= t)
    return cp.Problem(cp.Minimize(t), cons), lambda: {"X": X.value}


def pdlf_sdp(As, Bs, Cs, margin: float, U: np.ndarray) -> tuple[cp.Problem, Callable]:
    """Affine ``X(δ) = X₀ + Σ δ_i U S_i Uᵀ`` with multi-convexity ((P1), (P2) of :mod:`.bound`).

    ``U`` (n × r, orthonormal columns) is the subspace in which ``X`` may vary with
    δ (``U = I``: any affine ``X(δ)``).  ``A_i X_i + X_i A_iᵀ`` then lives in
    ``V_i = orth[U, A_i U]``, and so does ``M_i = V_i N_i V_iᵀ``, which keeps the
    multi-convexity cones at size ``≤ 2r``::

        A_v X_v + X_v A_vᵀ + Σ M_i + B_v B_vᵀ ⪯ −ε I                          (vertices)
        tr(C(δ) X(δ) C(δ)ᵀ) ≤ t                                    (δ ∈ {−1, 0, 1}^k)
        V_iᵀ (A_i X_i + X_i A_iᵀ) V_i + N_i ⪰ 0,   N_i ⪰ 0                     (parameters)

    ``t`` (the largest value on the grid ``{−1, 0, 1}^k``) is only the objective:
    the bound is the maximum of the cubic ``tr(C(δ) X(δ) C(δ)ᵀ)`` over the box,
    computed afterwards.
    """
    n, k = As.shape[1], As.shape[0] - 1
    r = U.shape[1]
    X0 = cp.Variable((n, n), symmetric=True)
    S = [cp.Variable((r, r), symmetric=True) for _ in range(k)]
    Vs = [sla.orth(np.hstack([U, As[i + 1] @ U])) for i in range(k)]
    N = [cp.Variable((V.shape[1], V.shape[1]), symmetric=True) for V in Vs]
    t = cp.Variable()
    cons = []
    for i in range(k):
        Xi = U @ S[i] @ U.T
        cons.append(N[i] >> 0)
        cons.append(_sym(Vs[i].T @ (As[i + 1] @ Xi + Xi @ As[i + 1].T) @ Vs[i]) + N[i] >> 0)
    m_sum = sum(Vs[i] @ N[i] @ Vs[i].T for i in range(k)) if k else np.zeros((n, n))

    def x_at(dv):
        return X0 + U @ sum(dv[i] * S[i] for i in range(k)) @ U.T if k else X0

    for dv in corners(k):
        Av, Bv = at(As, dv), at(Bs, dv)
        Xv = x_at(dv)
        cons.append(_sym(Av @ Xv + Xv @ Av.T + m_sum) + Bv @ Bv.T << -margin * np.eye(n))
    # the cost is cubic, not convex, in δ: holding it on the grid {−1, 0, 1}^k (linear
    # in X for fixed δ) keeps the optimum from bulging between vertices
    for dv in grid3(k):
        Cv = at(Cs, dv)
        cons.append(cp.trace((Cv.T @ Cv) @ x_at(dv)) <= t)

    def read():
        if X0.value is None or any(v.value is None for v in S + N):
            return {"X": None}
        Xs = [X0.value] + [U @ v.value @ U.T for v in S]
        Ms = [V @ v.value @ V.T for V, v in zip(Vs, N, strict=True)]
        return {"X": np.array(Xs), "M": np.array(Ms).reshape(k, n, n)}

    return cp.Problem(cp.Minimize(t), cons), read


def scaling_sdp(As, Bs, Cs, margin: float) -> tuple[cp.Problem, Callable]:
    """Common ``X`` with full-block scalings (linear in k; bound module docstring)."""
    n, k, nz, nw = As.shape[1], As.shape[0] - 1, Cs.shape[1], Bs.shape[2]
    X = cp.Variable((n, n), symmetric=True)
    Z = cp.Variable((nz, nz), symmetric=True)
    cons = [X >> margin * np.eye(n)]
    F1 = cp.bmat([[As[0] @ X + X @ As[0].T, Bs[0]], [Bs[0].T, -np.eye(nw)]])
    F2 = -cp.bmat([[Z, Cs[0] @ X], [X @ Cs[0].T, X]])
    blocks1, blocks2 = [], []

    def add_blocks(stack, blocks, left, right):
        # one δ_i term L_i M_i per factor of the basis, with its scaling S_i ≻ 0
        for L, R in factor_basis(stack):
            r = L.shape[1]
            if r == 0:
                continue
            S = cp.Variable((r, r), symmetric=True)
            cons.append(S >> margin * np.eye(r))
            blocks.append((left(L), right(R), S))

    if k:
        add_blocks(
            np.concatenate([As[1:], Bs[1:]], axis=2),
            blocks1,
            lambda L: np.vstack([L, np.zeros((nw, L.shape[1]))]),
            lambda R: cp.hstack([R[:, :n] @ X, R[:, n:]]),
        )
        add_blocks(
            np.concatenate([Cs[1:], np.zeros((k, nz, 1))], axis=2),
            blocks2,
            lambda L: np.vstack([-L, np.zeros((n, L.shape[1]))]),
            lambda R: cp.hstack([np.zeros((R.shape[0], nz)), R[:, :n] @ X]),
        )

    def scaled(F0, blocks):
        if not blocks:
            return _sym(F0)
        top = F0 + sum(Lf @ S @ Lf.T for Lf, _, S in blocks)
        rs = [S.shape[0] for _, _, S in blocks]
        rows = [[top] + [Mi.T for _, Mi, _ in blocks]]
        for a, (_, Mi, S) in enumerate(blocks):
            rows.append(
                [Mi] + [-S if a == b else np.zeros((rs[a], rs[b])) for b in range(len(blocks))]
            )
        return _sym(cp.bmat(rows))

    big1 = scaled(F1, blocks1)
    cons.append(big1 << -margin * np.eye(big1.shape[0]))
    cons.append(scaled(F2, blocks2) << 0)

    def read():
        return {"X": X.value, "Z": Z.value}

    return cp.Problem(cp.Minimize(cp.trace(Z)), cons), read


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
    for chunk in np.array_split(corners(k), max(1, 2 ** max(k - 14, 0))):
        e = np.hstack([np.ones((chunk.shape[0], 1)), chunk])
        best = max(best, float(np.max(np.einsum("ni,ij,nj->n", e, G, e))))
    return best


def _neg_part(M: np.ndarray) -> np.ndarray:
    """The positive semidefinite ``N`` of least norm with ``M + N ⪰ 0``."""
    lam, V = np.linalg.eigh(0.5 * (M + M.T))
    return (V * np.clip(-lam, 0.0, None)) @ V.T


def _inflation(Ys, Bvs) -> float:
    """Least ``c ≥ 1`` with ``c Y_v + B_v B_vᵀ ⪯ 0`` (sufficient test); inf if impossible."""
    c = 1.0
    for Y, Bv in zip(Ys, Bvs, strict=True):
        Y = 0.5 * (Y + Y.T)
        ymax = np.linalg.eigvalsh(Y)[-1]
        eta = np.linalg.eigvalsh(Y + Bv @ Bv.T)[-1]
        if eta <= 0:
            continue
        if ymax >= 0:
            return np.inf
        # c Y + B Bᵀ = (c − 1) Y + (Y + B Bᵀ) ⪯ ((c − 1) ymax + η) I
        c = max(c, 1.0 + eta / -ymax)
    return c


def verify_common(As, Bs, Cs, X, method, discrete):
    """Common ``X``: check (L1) at vertices (or samples for ``scaling``); bound² or None."""
    k = As.shape[0] - 1
    X = 0.5 * (X + X.T)
    if np.linalg.eigvalsh(X)[0] <= 0:
        return None, X, np.inf
    if method == "vertex" or k <= 12:
        test = corners(k)
    else:  # the scaled LMI was solved with a margin; check a set of random vertices
        test = np.random.default_rng(0).choice([-1.0, 1.0], (4096, k))
    Ys = [lyapunov_term(at(As, d), X, discrete) for d in test]
    c = _inflation(Ys, [at(Bs, d) for d in test])
    if c > _MAX_INFLATION:
        return None, X, c
    return c * _quad_box_max(Cs, X), c * X, c


def verify_pdlf(As, Bs, Cs, cert):
    """Check and repair (P1), (P2) of :mod:`.bound`; bound², ``X`` stack, inflation."""
    if cert.get("X") is None:
        return None, None, np.inf
    k = As.shape[0] - 1
    Xs = 0.5 * (cert["X"] + cert["X"].transpose(0, 2, 1))
    M = 0.5 * (cert["M"] + cert["M"].transpose(0, 2, 1))
    for i in range(k):  # (P2): add the violated directions to M_i, then keep M_i ⪰ 0
        M[i] += _neg_part(As[i + 1] @ Xs[i + 1] + Xs[i + 1] @ As[i + 1].T + M[i])
        M[i] += _neg_part(M[i])
    m_sum = M.sum(axis=0) if k else 0.0
    V = corners(k)
    Xv = [at(Xs, d) for d in V]
    if min(np.linalg.eigvalsh(x)[0] for x in Xv) <= 0:
        return None, None, np.inf
    Ys = [lyapunov_term(at(As, d), x, False) + m_sum for d, x in zip(V, Xv, strict=True)]
    c = _inflation(Ys, [at(Bs, d) for d in V])
    if c > _MAX_INFLATION:
        return None, None, c

    def p(deltas):  # tr(C(δ) X(δ) C(δ)ᵀ) at many δ
        Cd = at(Cs, deltas)
        return np.einsum("nab,nbc,nac->n", Cd, at(Xs, deltas), Cd)

    return c * cubic_box_max(p, k), c * Xs, c


#: Bernstein collocation on the nodes 0, 1/3, 2/3, 1 of [0, 1], degree 3, inverted
_NODES = np.array([0.0, 1.0, 2.0, 3.0]) / 3.0
_BERNSTEIN_INV = np.linalg.inv(
    np.array([[math.comb(3, m) * u**m * (1 - u) ** (3 - m) for m in range(4)] for u in _NODES])
)


def cubic_box_max(fun: Callable, k: int, rtol: float = 1e-6, max_boxes: int = 4096) -> float:
    """Rigorous upper bound of ``max fun`` on ``[-1, 1]^k``, ``fun`` of degree ≤ 3 in each δ_i.

    On a box, ``fun`` is fixed by its values on the 4^k tensor grid of the nodes
    above; inverting the Bernstein collocation along each axis gives its
    Bernstein coefficients, whose maximum bounds ``fun`` on the box (Bernstein
    polynomials are non-negative and sum to one) and equals it at the vertices.
    Boxes whose bound exceeds the best value found by more than ``rtol`` are
    halved along every axis (branch and bound), up to ``max_boxes`` boxes.

    ``fun`` maps an (N, k) array of points to N values.
    """
    if k == 0:
        return float(fun(np.zeros((1, 0)))[0])
    boxes = [(-np.ones(k), np.ones(k))]
    lower, upper, done = -np.inf, -np.inf, 0
    while boxes:
        lo, hi = boxes.pop()
        axes = [lo[i] + (hi[i] - lo[i]) * _NODES for i in range(k)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, k)
        vals = np.asarray(fun(grid), dtype=float).reshape((4,) * k)
        coef = vals
        for ax in range(k):
            coef = np.moveaxis(np.tensordot(_BERNSTEIN_INV, coef, axes=(1, ax)), 0, ax)
        lower = max(lower, float(vals.max()))
        ub = float(coef.max())
        done += 1
        if ub <= lower + rtol * abs(lower) or done + len(boxes) + 2**k > max_boxes:
            upper = max(upper, ub)
            continue
        mid = 0.5 * (lo + hi)
        for side in corners(k) > 0:
            boxes.append((np.where(side, mid, lo), np.where(side, hi, mid)))
    return max(upper, lower)
