"""Exact LFT of the affine uncertain model.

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

The batched frequency-response kernel formerly here lives in :mod:`.sampling`;
:func:`batch_frequency_response` is still importable from this module.
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np

from .._validation import as_finite_array, check_positive_int, check_statespace
from .sampling import batch_frequency_response

# batch_frequency_response: re-exported from .sampling for compatibility
__all__ = ["batch_frequency_response", "factor_basis", "lft", "uss_to_lft"]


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
