"""Realisation-level algorithms on the affine model: exact LFT, batched responses.

Exact LFT
---------

``[A B; C D](δ) = S₀ + Σ δ_i S_i`` with ``S_i = L_i R_i`` (rank factorisation,
``L_i`` of ``r_i`` columns) equals ``S₀ + L Δ R`` with
``Δ = diag(δ_i I_{r_i})``, ``L = [L_1 … L_k]``, ``R = [R_1; …; R_k]``.  Writing
``L = [L_x; L_y]`` (state / output rows) and ``R = [R_x, R_u]`` (state / input
columns), the generalised plant::

    ẋ = A₀ x + L_x w + B₀ u
    z = R_x x + 0 w  + R_u u
    y = C₀ x + L_y w + D₀ u

closed with ``w = Δ z`` gives back ``ẋ = (A₀ + L_x Δ R_x) x + (B₀ + L_x Δ R_u) u``
etc. exactly: the upper LFT ``F_u(M, Δ)``.  The repetition ``r_i = rank S_i``
is the smallest possible for a real parameter entering affinely.

Batched frequency response
--------------------------
:func:`batch_frequency_response` evaluates ``C (sI − A)⁻¹ B + D`` for thousands of
sampled realisations at once (used by ``UncertainStateSpace.frequency_response``).

Private helpers on packed realisations ``[A B; C D]`` used by ``uss.py``: stacking a
batch with a structural check, ``ureal``-like ranges to an affine basis, and the
least-squares δ of a realisation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import control
import numpy as np

from .._validation import (
    as_finite_array,
    check_frequencies,
    check_positive_int,
    check_statespace,
)

__all__ = ["batch_frequency_response", "factor_basis", "lft", "uss_to_lft"]

_CHUNK = 16  # samples per chunk: keeps the (chunk, K, L) work arrays in cache (findings.md)


def factor_basis(basis, rtol: float = 1e-12) -> list[tuple[np.ndarray, np.ndarray]]:
    """Rank factorisation ``S_i = L_i R_i`` of each basis matrix.

    The rank ``r_i`` is decided on the matrix with rows and columns scaled by their
    largest entries (entries span 1e-2 … 1e10, so units must not decide it):
    singular values above ``rtol σ_max`` count.  When ``S_i`` has exactly ``r_i``
    non-zero rows (the usual case for a modal model: one row per mode) the
    factorisation is a row selection, ``L_i`` = columns of the identity and
    ``R_i`` = those rows, which is exact in floating point and keeps every
    structural zero of the closed LFT exactly zero; likewise for columns.
    Otherwise the truncated SVD ``S̃ = U Σ Vᵀ`` of the scaled matrix is used,
    ``L_i = D_r U √Σ``, ``R_i = √Σ Vᵀ D_c``.

    Parameters
    ----------
    basis : array_like, shape (k, p, q)
        The matrices ``S_i``.
    rtol : float, optional
        Relative singular-value threshold, in (0, 1).

    Returns
    -------
    list of (L_i, R_i)
        ``L_i`` of shape (p, r_i), ``R_i`` of shape (r_i, q).

    Raises
    ------
    ValueError
        If ``basis`` is not a finite 3-d array or ``rtol`` is not in (0, 1).

    Examples
    --------
    >>> (L, R), = factor_basis([np.outer([1.0, 2.0], [3.0, 1e9])])
    >>> L.shape, R.shape, bool(np.allclose(L @ R, np.outer([1.0, 2.0], [3.0, 1e9])))
    ((2, 1), (1, 2), True)
    """
    basis = as_finite_array(basis, "basis", ndim=3)
    if not (0 < rtol < 1):
        raise ValueError(f"rtol: must lie in (0, 1), got {rtol}")
    factors = []
    for Si in basis:
        row = np.abs(Si).max(axis=1)
        col_raw = np.abs(Si).max(axis=0)
        rows, cols = np.flatnonzero(row > 0), np.flatnonzero(col_raw > 0)
        row[row == 0] = 1.0
        Ss = Si / row[:, None]
        col = np.abs(Ss).max(axis=0)
        col[col == 0] = 1.0
        Ss = Ss / col[None, :]
        U, sv, Vt = np.linalg.svd(Ss, full_matrices=False)
        r = int(np.sum(sv > rtol * sv[0])) if sv.size and sv[0] > 0 else 0
        if rows.size == r:
            # S_i = E E^T S_i with E the selected identity columns: exact in floating point
            L = np.eye(Si.shape[0])[:, rows]
            R = Si[rows].copy()
        elif cols.size == r:
            L = Si[:, cols].copy()
            R = np.eye(Si.shape[1])[cols]
        else:
            root = np.sqrt(sv[:r])
            # undo the scaling: S_i = D_r S̃ D_c = (D_r U √Σ)(√Σ Vᵀ D_c)
            L = row[:, None] * (U[:, :r] * root)
            R = (root[:, None] * Vt[:r]) * col[None, :]
            L[_zero_mask(Si, axis=1)] = 0.0  # keep all-zero rows/columns exactly zero
            R[:, _zero_mask(Si, axis=0)] = 0.0
        factors.append((L, R))
    return factors


def _zero_mask(S: np.ndarray, axis: int) -> np.ndarray:
    """Mask of the all-zero rows (``axis=1``) or columns (``axis=0``) of ``S``."""
    return ~np.any(S != 0, axis=axis)


def uss_to_lft(uss, rtol: float = 1e-12) -> tuple[control.StateSpace, tuple[int, ...]]:
    """Exact LFT of an :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace`.

    Parameters
    ----------
    uss : UncertainStateSpace
        The affine model ``S₀ + Σ δ_i S_i``.
    rtol : float, optional
        Relative singular-value threshold for ``rank S_i`` (see :func:`factor_basis`).

    Returns
    -------
    M : control.StateSpace
        Generalised plant with inputs ``(w, u)`` and outputs ``(z, y)``, the first
        ``sum(blocks)`` inputs/outputs being the Δ channels ``w`` / ``z`` (named
        ``w[name,j]`` / ``z[name,j]``); ``D₁₁ = 0``.
    blocks : tuple of int
        ``rank S_i``: δ_i is repeated ``blocks[i]`` times in ``Δ``.

    Raises
    ------
    ValueError
        If ``rtol`` is not in (0, 1).

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
    >>> M, blocks = uss_to_lft(u)
    >>> M.ninputs, M.noutputs, blocks
    (3, 3, (2,))
    """
    n, ny, nu = uss.shape
    S0 = np.block([[uss.nominal.A, uss.nominal.B], [uss.nominal.C, uss.nominal.D]])
    if uss.n_params:
        factors = factor_basis(uss.basis, rtol=rtol)
    else:
        factors = []
    blocks = tuple(int(L.shape[1]) for L, _ in factors)
    r = sum(blocks)
    L = np.hstack([f[0] for f in factors]) if factors else np.zeros((n + ny, 0))
    R = np.vstack([f[1] for f in factors]) if factors else np.zeros((0, n + nu))
    Lx, Ly = L[:n], L[n:]
    Rx, Ru = R[:, :n], R[:, n:]
    # generalised plant of the module docstring: inputs (w, u), outputs (z, y), D11 = 0
    A = S0[:n, :n]
    B = np.hstack([Lx, S0[:n, n:]])
    C = np.vstack([Rx, S0[n:, :n]])
    D = np.block([[np.zeros((r, r)), Ru], [Ly, S0[n:, n:]]])
    w_names = [f"w[{nm},{j}]" for nm, b in zip(uss.names, blocks, strict=True) for j in range(b)]
    z_names = [f"z[{nm},{j}]" for nm, b in zip(uss.names, blocks, strict=True) for j in range(b)]
    M = control.StateSpace(
        A,
        B,
        C,
        D,
        uss.dt,
        inputs=w_names + list(uss.nominal.input_labels),
        outputs=z_names + list(uss.nominal.output_labels),
    )
    return M, blocks


def lft(M, delta, blocks: Sequence[int]) -> control.StateSpace:
    """Close the upper LFT ``F_u(M, Δ)`` with ``Δ = diag(δ_i I_{blocks[i]})``.

    With ``w = Δ z`` on the first ``r = Σ blocks`` channels and
    ``E = (I − D₁₁ Δ)⁻¹``::

        A = A_M + B₁ Δ E C₁        B = B₂ + B₁ Δ E D₁₂
        C = C₂ + D₂₁ Δ E C₁        D = D₂₂ + D₂₁ Δ E D₁₂

    δ is not restricted to the unit box here.

    Parameters
    ----------
    M : control.StateSpace
        Generalised plant whose first ``r`` inputs/outputs are the Δ channels.
    delta : array_like, shape (len(blocks),)
        Parameter values.
    blocks : sequence of int
        Repetition of each δ_i (non-negative integers).

    Returns
    -------
    control.StateSpace
        The closed system (remaining inputs and outputs of ``M``).

    Raises
    ------
    ValueError
        If ``delta`` and ``blocks`` disagree in length, the blocks do not fit in
        ``M``'s channels, or ``I − D₁₁ Δ`` is singular (ill-posed loop).
    TypeError
        If ``M`` is not a ``control.StateSpace``.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
    >>> M, blocks = u.lft()
    >>> float(lft(M, [0.5], blocks).A[0, 0])
    -0.5
    """
    M = check_statespace(M, "M")
    blocks = [check_positive_int(b, f"blocks[{i}]", minimum=0) for i, b in enumerate(blocks)]
    delta = as_finite_array(delta, "delta", ndim=1)
    if delta.size != len(blocks):
        raise ValueError(f"delta: expected {len(blocks)} values (one per block), got {delta.size}")
    r = sum(blocks)
    if r > min(M.ninputs, M.noutputs):
        raise ValueError(
            f"blocks: sum(blocks) = {r} exceeds M's channels "
            f"({M.ninputs} inputs, {M.noutputs} outputs)"
        )
    Dl = np.diag(np.repeat(delta, blocks))
    B1, B2 = M.B[:, :r], M.B[:, r:]
    C1, C2 = M.C[:r], M.C[r:]
    D11, D12 = M.D[:r, :r], M.D[:r, r:]
    D21, D22 = M.D[r:, :r], M.D[r:, r:]
    loop = np.eye(r) - D11 @ Dl
    if r and np.linalg.cond(loop) > 1e14:
        raise ValueError("delta: I - D11 Delta is singular; the LFT is ill-posed")
    # w = Δ z, z = C1 x + D11 w + D12 u  =>  w = Δ E (C1 x + D12 u), E = (I − D11 Δ)^{-1}
    DE = (
        Dl @ np.linalg.solve(loop, np.hstack([C1, D12]))
        if r
        else np.zeros((0, M.nstates + M.ninputs))
    )
    DEC, DED = DE[:, : M.nstates], DE[:, M.nstates :]
    return control.StateSpace(
        M.A + B1 @ DEC,
        B2 + B1 @ DED,
        C2 + D21 @ DEC,
        D22 + D21 @ DED,
        M.dt,
        inputs=list(M.input_labels[r:]),
        outputs=list(M.output_labels[r:]),
    )


# --------------------------------------------------------------------------------------
# batched frequency response
# --------------------------------------------------------------------------------------


def _modal_blocks(pattern: np.ndarray):
    """State blocks (1 or 2 states) of a structural pattern of A, or None."""
    from scipy.sparse.csgraph import connected_components

    if pattern.shape[0] == 0:
        return None
    ncomp, label = connected_components(pattern | pattern.T, directed=False)
    groups = [np.flatnonzero(label == c) for c in range(ncomp)]
    if any(g.size > 2 for g in groups):
        return None
    return [g for g in groups if g.size == 1], [g for g in groups if g.size == 2]


def _modal_coefficients(S, n, blocks):
    """Per-sample, per-block ``α, β, γ`` and numerators ``[Q; P]`` (see below)."""
    one, two = blocks
    i1 = np.array([g[0] for g in one], dtype=int)
    i2 = np.array(two, dtype=int).reshape(-1, 2)
    N, ny, nu = S.shape[0], S.shape[1] - n, S.shape[2] - n
    A, B, C, D = S[:, :n, :n], S[:, :n, n:], S[:, n:, :n], S[:, n:, n:]
    a = A[:, i2[:, 0], i2[:, 0]]
    b = A[:, i2[:, 0], i2[:, 1]]
    cc = A[:, i2[:, 1], i2[:, 0]]
    d = A[:, i2[:, 1], i2[:, 1]]
    tr = a + d
    Ak = A[:, i2[:, :, None], i2[:, None, :]]  # (N, K2, 2, 2)
    Ck = np.moveaxis(C[:, :, i2], 1, 2)  # (N, K2, ny, 2)
    Bk = B[:, i2, :]  # (N, K2, 2, nu)
    # adj(sI - A_k) = sI + (A_k - tr(A_k) I): numerator C_k adj B_k = s P_k + Q_k
    P2 = Ck @ Bk
    Q2 = Ck @ (Ak - tr[..., None, None] * np.eye(2)) @ Bk
    Q1 = C[:, :, i1].transpose(0, 2, 1)[..., None] * B[:, i1, None, :]  # c_k b_k
    # det(jωI - A_k) = x - j y, x = α + γ ω², y = β ω
    # 2x2: α = det A_k, γ = -1, β = tr A_k;   1x1: α = -a, γ = 0, β = -1
    alpha = np.concatenate([-A[:, i1, i1], a * d - b * cc], axis=1)
    beta = np.concatenate([-np.ones((N, i1.size)), tr], axis=1)
    gamma = np.concatenate([np.zeros(i1.size), -np.ones(i2.shape[0])])
    K = alpha.shape[1]
    Q = np.concatenate([Q1, Q2], axis=1).reshape(N, K, ny * nu).transpose(0, 2, 1)
    P = np.concatenate([np.zeros_like(Q1), P2], axis=1).reshape(N, K, ny * nu)
    P = P.transpose(0, 2, 1)
    # (Q + jωP)(x + jy)/den with y = βω and inv = 1/den = 1/(x² + β²ω²):
    #   Re = Σ_k Q_k x_k inv_k − ω² Σ_k (β_k P_k) inv_k
    #   Im = ω [Σ_k P_k x_k inv_k + Σ_k (β_k Q_k) inv_k]
    # so two matmuls, [Q; P] @ (x inv) and [βP; βQ] @ inv, give everything
    coef_r = np.ascontiguousarray(np.concatenate([Q, P], axis=1))  # (N, 2 ny nu, K)
    beta_row = beta[:, None, :]
    coef_i = np.ascontiguousarray(np.concatenate([beta_row * P, beta_row * Q], axis=1))
    return alpha, beta, gamma, coef_r, coef_i, D


def _frf_modal(S, n, omega, blocks, out) -> None:
    alpha, beta, gamma, coef_r, coef_i, D = _modal_coefficients(S, n, blocks)
    N, K = alpha.shape
    p, L = out.shape[1] * out.shape[2], omega.size
    w2 = omega**2
    gw2 = gamma[:, None] * w2  # (K, L)
    beta2 = beta**2
    c = min(_CHUNK, N)
    x, inv, tmp = (np.empty((c, K, L)) for _ in range(3))
    a_r, a_i = np.empty((c, 2 * p, L)), np.empty((c, 2 * p, L))
    for s0 in range(0, N, c):
        m = min(c, N - s0)
        sl = slice(s0, s0 + m)
        xs, vs, ts = x[:m], inv[:m], tmp[:m]
        np.add(alpha[sl, :, None], gw2, out=xs)  # x = α + γω²
        np.multiply(xs, xs, out=vs)
        np.multiply(beta2[sl, :, None], w2, out=ts)
        vs += ts  # |det(jωI − A_k)|² = x² + β²ω²
        with np.errstate(divide="raise", invalid="raise"):
            try:
                np.divide(1.0, vs, out=vs)
            except FloatingPointError as exc:
                raise ValueError("omega: a frequency hits an undamped pole of a sample") from exc
        np.multiply(xs, vs, out=xs)  # x inv
        np.matmul(coef_r[sl], xs, out=a_r[:m])  # [Σ Q x inv; Σ P x inv]
        np.matmul(coef_i[sl], vs, out=a_i[:m])  # [Σ βP inv; Σ βQ inv]
        blk = out[sl].reshape(m, p, L)
        blk.real = a_r[:m, :p] - a_i[:m, :p] * w2 + D[sl].reshape(m, p, 1)
        blk.imag = (a_r[:m, p:] + a_i[:m, p:]) * omega


def _frf_general(S, n, omega, dt, out) -> None:
    N, ny, nu, L = S.shape[0], S.shape[1] - n, S.shape[2] - n, omega.size
    if dt == 0:
        s = 1j * omega
    else:
        s = np.exp(1j * omega * (1.0 if dt is True else float(dt)))
    # chunk so the (c, L, n, n) complex work array stays below ~32 MB
    chunk = max(1, int(32e6 // max(1, L * n * (n + nu) * 16)))
    eye = np.eye(n)
    for s0 in range(0, N, chunk):
        Sc = S[s0 : s0 + chunk]
        A, B, C, D = Sc[:, :n, :n], Sc[:, :n, n:], Sc[:, n:, :n], Sc[:, n:, n:]
        if n:
            lhs = s[None, :, None, None] * eye - A[:, None]
            try:
                X = np.linalg.solve(lhs, np.broadcast_to(B[:, None], lhs.shape[:2] + (n, nu)))
            except np.linalg.LinAlgError as exc:
                raise ValueError(f"omega: a frequency hits a pole of a sample ({exc})") from exc
            G = C[:, None] @ X + D[:, None]
        else:
            G = np.broadcast_to(D[:, None], (Sc.shape[0], L, ny, nu))
        out[s0 : s0 + chunk] = np.moveaxis(G, 1, 3)


def batch_frequency_response(S, n: int, omega, dt=0, pattern=None) -> np.ndarray:
    """Frequency responses ``C (sI − A)⁻¹ B + D`` of many realisations at once.

    When ``A`` is block diagonal with 1×1 and 2×2 blocks (the canonical modal
    form; detected from the structural pattern) each block's resolvent is closed
    form: ``adj(sI − A_k) = sI + A_k − tr(A_k) I``, so
    ``C_k (sI − A_k)⁻¹ B_k = (Q_k + s P_k) / (s² − tr(A_k) s + det A_k)`` with
    ``P_k = C_k B_k``, ``Q_k = C_k (A_k − tr(A_k) I) B_k`` (eq. 6 per mode).  It
    is evaluated in real arithmetic, ``1/(x − jy) = (x + jy)/(x² + y²)``, with two
    ``matmul`` per chunk of 16 samples so that the work arrays stay in cache
    (``notes/findings.md``, "Sampling Bodes fast").  Other structures and
    discrete time use batched :func:`numpy.linalg.solve` in bounded chunks.

    Parameters
    ----------
    S : array_like, shape (N, n + ny, n + nu)
        Stacked ``[A B; C D]`` of the realisations.
    n : int
        Number of states.
    omega : array_like, shape (L,)
        Frequencies in rad/s, positive and increasing.
    dt : float or True, optional
        Time base: 0 for continuous time (``s = jω``), else ``s = e^{jω dt}``.
    pattern : array_like of bool, shape (n, n), optional
        Structural non-zero pattern of ``A`` shared by all realisations (default:
        the union over ``S``).

    Returns
    -------
    numpy.ndarray, complex, shape (N, ny, nu, L)
        ``frf[s, i, j, l]``.

    Raises
    ------
    ValueError
        If the shapes disagree, ``omega`` is invalid, or a frequency hits a pole.

    Examples
    --------
    >>> S = np.array([[[0.0, 1.0, 0.0], [-4.0, -0.4, 1.0], [1.0, 0.0, 0.0]]])
    >>> frf = batch_frequency_response(S, 2, [1.0, 2.0])
    >>> bool(np.isclose(frf[0, 0, 0, 1], 1 / ((2j) ** 2 + 0.4 * 2j + 4)))
    True
    """
    S = as_finite_array(S, "S", ndim=3)
    n = check_positive_int(n, "n", minimum=0)
    omega = check_frequencies(omega, "omega")
    if S.shape[1] <= n or S.shape[2] <= n:
        raise ValueError(f"S: shape {S.shape} has no room for {n} states plus outputs/inputs")
    if pattern is None:
        pattern = np.any(S[:, :n, :n] != 0, axis=0)
    pattern = np.asarray(pattern, dtype=bool)
    if pattern.shape != (n, n):
        raise ValueError(f"pattern: expected shape ({n}, {n}), got {pattern.shape}")
    out = np.empty((S.shape[0], S.shape[1] - n, S.shape[2] - n, omega.size), dtype=complex)
    blocks = _modal_blocks(pattern) if dt == 0 else None
    if blocks is not None:
        _frf_modal(S, n, omega, blocks, out)
    else:
        _frf_general(S, n, omega, dt, out)
    return out


# --------------------------------------------------------------------------------------
# packed realisations [A B; C D]: private helpers of uss.py
# --------------------------------------------------------------------------------------


def _pack(sys) -> np.ndarray:
    """``[A B; C D]`` of a state-space system as one float array."""
    return np.block([[sys.A, sys.B], [sys.C, sys.D]]).astype(float)


def _entry_label(r: int, c: int, n: int) -> str:
    """Name the entry (r, c) of ``[A B; C D]`` as e.g. ``"B[4, 1]"``."""
    mat = ("A" if c < n else "B") if r < n else ("C" if c < n else "D")
    return f"{mat}[{r if r < n else r - n}, {c if c < n else c - n}]"


def _stack_realizations(models: list) -> tuple[np.ndarray, np.ndarray]:
    """Stack ``[A B; C D]`` of ``models``; check sizes, time base and zero pattern.

    Returns the stack (P, n + ny, n + nu) and the structural zero mask of models[0];
    raises ValueError naming the first model and entry that differ.
    """
    if len(models) < 2:
        raise ValueError(f"models: need at least two plants, got {len(models)}")
    ref = check_statespace(models[0], "models[0]")
    dims = (ref.nstates, ref.ninputs, ref.noutputs)
    n = ref.nstates
    for p, sys in enumerate(models[1:], start=1):
        check_statespace(sys, f"models[{p}]")
        d = (sys.nstates, sys.ninputs, sys.noutputs)
        if d != dims:
            raise ValueError(
                f"models[{p}]: (states, inputs, outputs) = {d} differs from models[0] {dims}"
            )
        if sys.dt != ref.dt:
            raise ValueError(f"models[{p}]: dt = {sys.dt} differs from models[0] dt = {ref.dt}")
    S = np.stack([_pack(m) for m in models])
    zero0 = S[0] == 0.0
    for p in range(1, len(models)):
        diff = (S[p] == 0.0) != zero0
        if diff.any():
            r, c = (int(i) for i in np.argwhere(diff)[0])
            label = _entry_label(r, c, n)
            if zero0[r, c]:
                msg = f"models[{p}]: {label} is {S[p, r, c]:.3g} where models[0] has 0"
            else:
                msg = f"models[{p}]: {label} is zero where models[0] has {S[0, r, c]:.3g}"
            raise ValueError(msg + " (structural zero patterns must agree)")
    return S, zero0


def _ranges_to_affine(S0: np.ndarray, n: int, ranges) -> tuple[np.ndarray, list, list]:
    """``{(matrix, i, j): (lo, hi)}`` → (S0 with midpoints, rank-one basis, names)."""
    S0 = S0.copy()
    offsets = {"A": (0, 0), "B": (0, n), "C": (n, 0), "D": (n, n)}
    p, q = S0.shape
    shapes = {"A": (n, n), "B": (n, q - n), "C": (p - n, n), "D": (p - n, q - n)}
    basis, names, seen = [], [], set()
    if not isinstance(ranges, Mapping) or not ranges:
        raise ValueError("ranges: expected a non-empty mapping {(matrix, i, j): (lo, hi)}")
    for key, rng in ranges.items():
        if (
            not isinstance(key, tuple)
            or len(key) != 3
            or key[0] not in offsets
            or not all(isinstance(v, (int, np.integer)) for v in key[1:])
        ):
            raise ValueError(f"ranges: key {key!r} is not (matrix in 'ABCD', int, int)")
        mat, i, j = key[0], int(key[1]), int(key[2])
        if not (0 <= i < shapes[mat][0] and 0 <= j < shapes[mat][1]):
            raise ValueError(f"ranges: {mat}[{i}, {j}] is outside {mat} of shape {shapes[mat]}")
        if (mat, i, j) in seen:
            raise ValueError(f"ranges: {mat}[{i}, {j}] listed twice")
        seen.add((mat, i, j))
        lohi = as_finite_array(rng, f"ranges[{key!r}]", ndim=1)
        if lohi.size != 2 or not lohi[0] < lohi[1]:
            raise ValueError(f"ranges[{key!r}]: expected (lo, hi) with lo < hi, got {rng!r}")
        lo, hi = float(lohi[0]), float(lohi[1])
        r, c = offsets[mat][0] + i, offsets[mat][1] + j
        if not lo <= S0[r, c] <= hi:
            raise ValueError(
                f"ranges[{key!r}]: nominal value {S0[r, c]:.6g} lies outside [{lo}, {hi}]"
            )
        # eq. 36 for one parameter: q = (hi + lo)/2 + (hi - lo)/2 δ
        S0[r, c] = 0.5 * (hi + lo)
        Si = np.zeros_like(S0)
        Si[r, c] = 0.5 * (hi - lo)
        basis.append(Si)
        names.append(f"{mat}_{i}_{j}")
    return S0, basis, names


def _fit_affine(S0: np.ndarray, basis: np.ndarray, S: np.ndarray, n: int):
    """Least-squares δ of ``S0 + Σ δ_i basis[i] ≈ S`` with per-entry scaling.

    Entries are divided by ``max(|S0|, Σ_i |S_i|)`` (structural zeros by the largest
    scale of their matrix A, B, C or D); returns (δ, largest scaled residual).
    """
    scale = np.maximum(np.abs(S0), np.abs(basis).sum(axis=0))
    for rows in (slice(0, n), slice(n, None)):
        for cols in (slice(0, n), slice(n, None)):
            block = scale[rows, cols]
            block[block == 0] = block.max() if block.size and block.max() > 0 else 1.0
    target = ((S - S0) / scale).ravel()
    k = basis.shape[0]
    design = (basis / scale).reshape(k, -1).T
    delta = np.linalg.lstsq(design, target, rcond=None)[0] if k else np.zeros(0)
    resid = target - design @ delta
    return delta, float(np.max(np.abs(resid))) if resid.size else 0.0
