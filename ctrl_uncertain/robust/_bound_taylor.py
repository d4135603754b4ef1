"""Piecewise Taylor Lyapunov certificates: a guaranteed H2 bound without an SDP.

Certificate on one sub-box
--------------------------
Write a sub-box ``{c + diag(h) δ' : ‖δ'‖∞ ≤ 1}`` in its local coordinates:
``A(δ') = A₀ + Σ δ'_i A_i`` with ``A₀ = A(c)`` and ``A_i = h_i A_i^{box}``, the same
for ``B`` and ``C``.  Take the affine matrix ``X(δ') = X₀ + Σ δ'_i X_i`` built from
Lyapunov equations at the centre only,

    (T0)  A₀ X₀ + X₀ A₀ᵀ + B₀ B₀ᵀ + Q = 0                 (gramian of the centre + margin)
    (T1)  A₀ X_i + X_i A₀ᵀ + (A_i X₀ + X₀ A_iᵀ + B_i B₀ᵀ + B₀ B_iᵀ) = 0,

i.e. ``X₀ + Σ δ'_i X_i`` is the first-order Taylor expansion of the gramian of
``(A, B)`` with the source ``B Bᵀ + Q`` about the centre (Q ⪰ 0 chosen below).  The
residual ``R(δ') = A X + X Aᵀ + B Bᵀ`` is then a matrix polynomial of degree two in δ',

    R(δ') = R₀ + Σ_i δ'_i R_i + Σ_i δ'_i² R_ii + Σ_{i<j} δ'_i δ'_j R_ij,
    R₀   = A₀ X₀ + X₀ A₀ᵀ + B₀ B₀ᵀ                                  (= −Q by T0)
    R_i  = A₀ X_i + X_i A₀ᵀ + A_i X₀ + X₀ A_iᵀ + B_i B₀ᵀ + B₀ B_iᵀ   (= 0 by T1)
    R_ii = A_i X_i + X_i A_iᵀ + B_i B_iᵀ
    R_ij = A_i X_j + X_j A_iᵀ + A_j X_i + X_i A_jᵀ + B_i B_jᵀ + B_j B_iᵀ,

and for ``|δ'_i| ≤ 1``, with ``|M| = V |Λ| Vᵀ`` and ``M₊ = V max(Λ, 0) Vᵀ``
(``±M ⪯ |M|``; ``t M ⪯ t M₊ ⪯ M₊`` for ``t ∈ [0, 1]``),

    (V1)  S = R₀ + Σ_i |R_i| + Σ_i (R_ii)₊ + Σ_{i<j} |R_ij| ≺ 0   ⟹   R(δ') ≺ 0 on the sub-box.

With (V2) ``X(v) ≻ 0`` at the ``2^k`` vertices ``v`` (``X`` is affine, so ``X ≻ 0`` on
the sub-box), ``A X + X Aᵀ ≺ −B Bᵀ ⪯ 0`` proves that every ``A(δ')`` is Hurwitz and
``A (X − P) + (X − P) Aᵀ = R ≺ 0`` that ``X(δ') ⪰ P(δ')``, the gramian, so
``‖T(δ')‖₂² ≤ p(δ') = tr(C(δ') X(δ') C(δ')ᵀ)``, a polynomial of degree ≤ 3 in each δ'_i
whose maximum is bounded by its Bernstein coefficients
(:func:`._bound_sdp.cubic_box_max`).  (V1), (V2) and the Bernstein bound are all
recomputed by :func:`verify_cell` from ``X`` alone: how ``X`` was found does not
matter.

The margin ``Q`` must dominate the second-order terms, ``Q ≻ Σ (R_ii)₊ + Σ |R_ij|``,
which themselves depend on ``Q`` through ``X``; the fixed point
``Q ← (1 + θ)(Σ (R_ii)₊ + Σ |R_ij|) + Σ |R_i| + ε I`` (``θ = 1/4``) converges when
the sub-box is small enough, since the second-order terms scale with ``h²``.  The
certificate's excess over the true norm, ``tr(C 𝓛⁻¹(Q) Cᵀ)`` to first order, is
then ``O(h²)`` as well: a gramian Taylor expansion with a rigorous remainder.

Cost: per sub-box one real Schur form of ``A₀`` (``O(n³)``), ``k + 1`` triangular
Sylvester solves (LAPACK ``trsyl``), ``k(k + 1)/2 + k`` symmetric eigenvalue
decompositions per fixed-point step (a few steps), ``2^k`` for (V2) and ``4^k``
evaluations of ``p`` for the Bernstein bound: milliseconds at 38 states, k = 3,
against minutes for an interior-point SDP of the same loop.

Adaptive partition (branch and bound)
-------------------------------------
Sub-boxes are kept in a heap by their bound.  The sub-box with the largest bound
(``inf`` for one without a certificate) is bisected along the axis that carries
most of its second-order residual, ``‖(R_ii)₊‖ + ½ Σ_j ‖R_ij‖`` (that is the part
``Q`` has to absorb, and it shrinks by 4 along the bisected axis), until the
largest bound is within ``rtol`` of the largest H2 norm met (at the box vertices and
sub-box centres, exact gramians) or ``max_cells`` sub-boxes have been computed.  The
whole-box bound is the largest sub-box bound: every point of the box lies in a leaf.
A sub-box whose centre is unstable ends the search: the box is not robustly stable.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from tqdm.auto import tqdm

from ._bound_sdp import at, corners, cubic_box_max

#: fixed-point over-relaxation θ of the margin Q
_THETA = 0.25
#: ε of the margin, relative to ‖B₀ B₀ᵀ‖ (keeps (V1) strict where the quadratic terms vanish)
_EPS_Q = 1e-7
_MAX_FIXED_POINT = 12
#: (V1) must hold with this relative slack (rounding in S and in its eigenvalues)
_SLACK = 1e-12


def _sym(M: np.ndarray) -> np.ndarray:
    return 0.5 * (M + M.T)


def _abs(M: np.ndarray) -> np.ndarray:
    """Matrix absolute value ``V |Λ| Vᵀ`` of the symmetric part of ``M``."""
    lam, V = np.linalg.eigh(_sym(M))
    return (V * np.abs(lam)) @ V.T


def _pos(M: np.ndarray) -> np.ndarray:
    """Positive part ``V max(Λ, 0) Vᵀ`` of the symmetric part of ``M``."""
    lam, V = np.linalg.eigh(_sym(M))
    return (V * np.clip(lam, 0.0, None)) @ V.T


def local_stacks(As, Bs, Cs, centre, half):
    """Stacks of the sub-box ``c + diag(h) δ'`` in its local coordinates δ'.

    Parameters
    ----------
    As, Bs, Cs : numpy.ndarray
        Whole-box stacks, shape (k + 1, ·, ·): index 0 the nominal, index i the
        δ_i term.
    centre : numpy.ndarray, shape (k,)
        Sub-box centre ``c``.
    half : numpy.ndarray, shape (k,)
        Sub-box half widths ``h``.

    Returns
    -------
    tuple of numpy.ndarray
        ``(A, B, C)`` stacks with ``A[0] = A(c)`` and ``A[i] = h_i A_i``.
    """
    out = []
    for S in (As, Bs, Cs):
        out.append(np.concatenate([at(S, centre)[None], half[:, None, None] * S[1:]]))
    return tuple(out)


def residual_majorant(A, B, X):
    """The matrix ``S`` of (V1) and the per-axis second-order residual (module docstring).

    Parameters
    ----------
    A, B : numpy.ndarray
        Local stacks, shapes (k + 1, n, n) and (k + 1, n, m).
    X : numpy.ndarray, shape (k + 1, n, n)
        Affine ``X(δ') = X[0] + Σ δ'_i X[i]`` (symmetric).

    Returns
    -------
    S : numpy.ndarray, shape (n, n)
        ``R₀ + Σ |R_i| + Σ (R_ii)₊ + Σ_{i<j} |R_ij| ⪰ R(δ')`` on the sub-box.
    second : numpy.ndarray, shape (n, n)
        ``Σ (R_ii)₊ + Σ_{i<j} |R_ij|``.
    linear : numpy.ndarray, shape (n, n)
        ``Σ |R_i|`` (zero up to rounding for the Taylor construction).
    score : numpy.ndarray, shape (k,)
        ``‖(R_ii)₊‖₂ + ½ Σ_{j≠i} ‖R_ij‖₂``: where to bisect.
    scale : float
        Sum of the 2-norms of the terms (for the rounding slack).
    """
    k, n = A.shape[0] - 1, A.shape[1]
    AX = A[:, None] @ X[None]  # AX[i, j] = A_i X_j
    BB = B[:, None] @ B.transpose(0, 2, 1)[None]  # BB[i, j] = B_i B_jᵀ
    R0 = _sym(2.0 * AX[0, 0] + BB[0, 0])
    linear, second = np.zeros((n, n)), np.zeros((n, n))
    score, scale = np.zeros(k), float(np.linalg.norm(R0, 2))
    for i in range(1, k + 1):
        # δ'_i: A₀X_i + X_iA₀ᵀ + A_iX₀ + X₀A_iᵀ + B_iB₀ᵀ + B₀B_iᵀ
        Ri = _abs(2.0 * (AX[0, i] + AX[i, 0] + BB[i, 0]))
        linear += Ri
        # δ'_i²: A_iX_i + X_iA_iᵀ + B_iB_iᵀ, taken for δ'_i² ∈ [0, 1]
        Rii = _pos(2.0 * AX[i, i] + BB[i, i])
        second += Rii
        nii = float(np.linalg.norm(Rii, 2))
        score[i - 1] += nii
        scale += float(np.linalg.norm(Ri, 2)) + nii
        for j in range(i + 1, k + 1):
            # δ'_i δ'_j: A_iX_j + X_jA_iᵀ + A_jX_i + X_iA_jᵀ + B_iB_jᵀ + B_jB_iᵀ
            Rij = _abs(2.0 * (AX[i, j] + AX[j, i] + BB[i, j]))
            second += Rij
            nij = float(np.linalg.norm(Rij, 2))
            score[[i - 1, j - 1]] += 0.5 * nij
            scale += nij
    return R0 + linear + second, second, linear, score, scale


def verify_cell(A, B, C, X) -> float | None:
    """Rigorous ``max ‖T(δ')‖₂²`` over a sub-box from its certificate, or None.

    Checks (V1) and (V2) of the module docstring in numpy and bounds the cubic
    ``tr(C(δ') X(δ') C(δ')ᵀ)`` through its Bernstein coefficients.

    Parameters
    ----------
    A, B, C : numpy.ndarray
        Local stacks of the sub-box (:func:`local_stacks`).
    X : numpy.ndarray, shape (k + 1, n, n)
        The candidate certificate (its symmetric part is used).

    Returns
    -------
    float or None
        The bound of the squared H2 norm on the sub-box, None if the
        certificate does not verify.
    """
    k = A.shape[0] - 1
    X = 0.5 * (X + X.transpose(0, 2, 1))
    S, _, _, _, scale = residual_majorant(A, B, X)
    if np.linalg.eigvalsh(S)[-1] >= -_SLACK * scale:
        return None
    lam = np.linalg.eigvalsh(at(X, corners(k)))
    if lam[:, 0].min() <= _SLACK * lam[:, -1].max():
        return None

    def p(deltas):  # tr(C(δ') X(δ') C(δ')ᵀ) at many δ'
        Cd = at(C, deltas)
        return np.einsum("nab,nbc,nac->n", Cd, at(X, deltas), Cd)

    return cubic_box_max(p, k)


class _Lyapunov:
    """Solver of ``A X + X Aᵀ + M = 0`` for many ``M`` (one real Schur form of ``A``)."""

    def __init__(self, A: np.ndarray):
        self.T, self.U = sla.schur(A, output="real")
        (self.trsyl,) = sla.get_lapack_funcs(("trsyl",), (self.T,))

    def __call__(self, M: np.ndarray) -> np.ndarray:
        # A = U T Uᵀ: T Y + Y Tᵀ = −Uᵀ M U, X = U Y Uᵀ (Bartels–Stewart)
        F = -(self.U.T @ M @ self.U)
        Y, scale, info = self.trsyl(self.T, self.T, F, tranb="T")
        if info < 0:
            raise np.linalg.LinAlgError(f"trsyl: argument {-info} is invalid")
        return _sym(self.U @ (Y * (1.0 / scale)) @ self.U.T)


def build_cell(A, B, C):
    """Candidate certificate of one sub-box by the fixed point of the module docstring.

    Parameters
    ----------
    A, B, C : numpy.ndarray
        Local stacks of the sub-box (:func:`local_stacks`).

    Returns
    -------
    X : numpy.ndarray or None
        ``(k + 1, n, n)`` stack passing (V1), None if the fixed point failed.
    h2_centre : float
        Squared H2 norm at the centre (``inf`` if ``A₀`` is not Hurwitz).
    score : numpy.ndarray, shape (k,)
        Second-order residual per axis (:func:`residual_majorant`).
    """
    k, n = A.shape[0] - 1, A.shape[1]
    if np.max(np.linalg.eigvals(A[0]).real) >= 0:
        return None, np.inf, np.ones(k)
    lyap = _Lyapunov(A[0])
    BB0 = B[0] @ B[0].T
    eps = _EPS_Q * max(float(np.linalg.norm(BB0, 2)), 1e-300)
    Q = np.zeros((n, n))
    h2_centre, previous = np.nan, np.inf
    score = np.ones(k)
    for it in range(_MAX_FIXED_POINT):
        X0 = lyap(BB0 + Q)  # (T0)
        if it == 0:  # Q = 0: the exact gramian of the centre
            h2_centre = float(np.trace(C[0] @ X0 @ C[0].T))
        Xi = [lyap(2.0 * _sym(A[i] @ X0 + B[i] @ B[0].T)) for i in range(1, k + 1)]  # (T1)
        X = np.array([X0, *Xi])
        S, second, linear, score, scale = residual_majorant(A, B, X)
        if np.linalg.eigvalsh(S)[-1] < -_SLACK * scale:
            return X, h2_centre, score
        size = float(np.linalg.norm(second, 2))
        if it >= 3 and size > 1.5 * previous:  # the margin grows: the sub-box is too large
            break
        previous = size
        Q = (1.0 + _THETA) * second + linear + eps * np.eye(n)
    return None, h2_centre, score


@dataclass(frozen=True)
class Cell:
    """One leaf of the adaptive partition.

    Parameters
    ----------
    centre : numpy.ndarray
        Centre ``c`` (whole-box coordinates).
    half : numpy.ndarray
        Half widths ``h``.
    bound2 : float
        Verified bound of the squared H2 norm (whitened units), ``inf`` if none.
    X : numpy.ndarray or None
        Certificate in local coordinates (whitened), ``X(δ') = X[0] + Σ δ'_i X[i]``.
    """

    centre: np.ndarray
    half: np.ndarray
    bound2: float
    X: np.ndarray | None


def vertex_h2(As, Bs, Cs) -> np.ndarray:
    """Squared H2 norms at the ``2^k`` vertices (``inf`` where unstable), whitened units.

    Parameters
    ----------
    As, Bs, Cs : numpy.ndarray
        Whole-box stacks (index 0 the nominal).

    Returns
    -------
    numpy.ndarray, shape (2^k,)
        ``tr(C_v P_v C_vᵀ)`` with ``A_v P_v + P_v A_vᵀ + B_v B_vᵀ = 0``.
    """
    out = []
    for d in corners(As.shape[0] - 1):
        A, B, C = at(As, d), at(Bs, d), at(Cs, d)
        if np.max(np.linalg.eigvals(A).real) >= 0:
            out.append(np.inf)
            continue
        P = _Lyapunov(A)(B @ B.T)
        out.append(float(np.trace(C @ P @ C.T)))
    return np.array(out)


def _solve_cell(As, Bs, Cs, centre, half):
    A, B, C = local_stacks(As, Bs, Cs, centre, half)
    X, h2c, score = build_cell(A, B, C)
    b2 = verify_cell(A, B, C, X) if X is not None else None
    if b2 is None:
        return Cell(centre, half, np.inf, None), h2c, score
    return Cell(centre, half, b2, X), h2c, score


def adaptive_bound(As, Bs, Cs, lower2, rtol, max_cells, split=1, progress=False):
    """Branch and bound over sub-boxes (module docstring).

    Parameters
    ----------
    As, Bs, Cs : numpy.ndarray
        Whitened whole-box stacks (index 0 the nominal).
    lower2 : float
        A squared H2 norm attained in the box (e.g. the largest vertex value).
    rtol : float
        Stop when the largest sub-box bound is within ``1 + rtol`` of the largest
        H2 norm met (norms, not squares).
    max_cells : int
        Largest number of sub-boxes computed.
    split : int, optional
        Initial uniform partition, ``split`` parts per axis.
    progress : bool, optional
        Show a progress bar over the sub-boxes.

    Returns
    -------
    leaves : list of Cell
        The partition of the box; the bound is their largest ``bound2``.
    lower2 : float
        Largest squared H2 norm met.
    status : str
        ``"converged"``, ``"max_cells"`` or ``"unstable point"``.
    """
    k = As.shape[0] - 1
    h = 1.0 / split
    ticks = -1.0 + h * (2.0 * np.arange(split) + 1.0)
    if k:
        grid = np.stack(np.meshgrid(*[ticks] * k, indexing="ij"), axis=-1).reshape(-1, k)
    else:
        grid = np.zeros((1, 0))
    heap, count = [], 0
    bar = tqdm(desc="sub-box certificates", disable=not progress, unit="box")

    def push(centre, half):
        nonlocal count, lower2
        cell, h2c, score = _solve_cell(As, Bs, Cs, centre, half)
        count += 1
        bar.update()
        lower2 = max(lower2, h2c)
        heapq.heappush(heap, (-cell.bound2, count, cell, score))
        return np.isfinite(h2c)

    status = "converged"
    for c in grid:
        if not push(c, np.full(k, h)):
            status = "unstable point"
    while status == "converged":
        worst = -heap[0][0]
        if worst <= (1.0 + rtol) ** 2 * lower2:
            break
        if k == 0:  # a certain loop: nothing to split
            status = "converged" if np.isfinite(worst) else "no certificate"
            break
        if count + 2 > max_cells:
            status = "max_cells"
            break
        _, _, cell, score = heapq.heappop(heap)
        ax = int(np.argmax(score))
        half = cell.half.copy()
        half[ax] *= 0.5
        for side in (-1.0, 1.0):
            centre = cell.centre.copy()
            centre[ax] += side * half[ax]
            if not push(centre, half):
                status = "unstable point"
    bar.close()
    return [item[2] for item in heap], lower2, status
