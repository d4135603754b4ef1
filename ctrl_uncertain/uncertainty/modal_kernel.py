"""Compiled kernel for the frequency responses of many modal realisations (numba).

The numpy path of :func:`~ctrl_uncertain.uncertainty.sampling.batch_frequency_response`
makes several passes over per-chunk basis arrays; this kernel makes one: per sample
it walks the frequencies once per varying block and pair of channels (``1/(x² + y²)``
computed once for both), keeps the sums for every channel in two rows of length L
that stay in the L1 cache, and writes each complex output once, in the pass of the
last varying block.
It computes the same expression term by term (eq. 6 per block, continuous time)

    G(jω) = Σ_k (Q_k + jω P_k)(x_k + j y_k) r_k + D,
    x_k = α_k + γ_k ω²,  y_k = β_k ω,  r_k = 1 / (x_k² + y_k²),

with ``det(jωI − A_k) = x_k − j y_k`` (coefficients from
:func:`~ctrl_uncertain.uncertainty.sampling._modal_coefficients`), so both paths
agree to rounding (about 1e-14 relative). Samples run in parallel on numba's threads.

numba is optional (``pip install "ctrl_uncertain[fast]"``): without it, or with the
environment variable ``CTRL_UNCERTAIN_NUMBA=0``, :func:`available` is False and the
numpy path runs. The compiled code is cached on disk (numba's ``cache=True``) after
the first call, which compiles for a few seconds.
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np

__all__ = ["affine_modal_response", "available", "modal_response"]

_kernel = None


def available() -> bool:
    """Whether the compiled kernel can run here.

    Returns
    -------
    bool
        True when numba is installed and ``CTRL_UNCERTAIN_NUMBA`` is not ``"0"``.
    """
    if os.environ.get("CTRL_UNCERTAIN_NUMBA", "1") == "0":
        return False
    return importlib.util.find_spec("numba") is not None


def _compile():
    # numba is optional and takes ~0.5 s to import: only on the first large batch
    from . import _modal_kernel_numba

    return _modal_kernel_numba


def modal_response(alpha, beta, gamma, Q, P, D, omega, out) -> None:
    """Fill ``out`` with the modal frequency responses (see the module docstring).

    Parameters
    ----------
    alpha, beta : ndarray, shape (N, K)
        ``det A_k`` and ``tr A_k`` per sample and block (1×1 blocks: ``−a`` and −1).
    gamma : ndarray, shape (K,)
        −1 for 2×2 blocks, 0 for 1×1 blocks.
    Q, P : ndarray, shape (N, p, K)
        Numerator coefficients per sample, channel (``ny·nu``) and block.
    D : ndarray, shape (N, p)
        Feedthrough per sample and channel.
    omega : ndarray, shape (L,)
        Frequencies, rad/s.
    out : ndarray, complex, shape (N, p, L)
        Written in place (C-contiguous).

    Raises
    ------
    RuntimeError
        If numba is not available (check :func:`available` first).
    ValueError
        If a frequency hits an undamped pole of a sample.
    """
    global _kernel
    if not available():
        raise RuntimeError("the compiled kernel needs numba (pip install numba)")
    if _kernel is None:
        _kernel = _compile()
    alpha, beta, gamma, Q, P, D, omega = (
        _kernel_array(v) for v in (alpha, beta, gamma, Q, P, D, omega)
    )
    _check_no_pole_on_grid(alpha, beta, gamma, omega)
    fixed, fixed_xr, fixed_yr = _fixed_rows(alpha, beta, gamma, omega)
    paired = _pairs_safe(alpha, beta, gamma, fixed, omega)
    _kernel.kernel(
        alpha, beta, gamma, fixed, fixed_xr, fixed_yr, Q, P, D, omega, out, bool(paired)
    )


def _kernel_array(v) -> np.ndarray:
    """``v`` as a C-contiguous, writable float array: one type signature per kernel.

    numba types a read-only array apart from a writable one. With both signatures of
    ``affine_kernel`` in its on-disk cache (a read-only and a writable ω), 16 of 55
    runs of ``tests/test_sampling_fast.py`` ended in a segmentation fault inside the
    kernel; with the cache rebuilt holding the one signature this gives, 0 of 10.
    """
    a = np.ascontiguousarray(v, dtype=float)
    return a if a.flags.writeable else a.copy()


def _check_no_pole_on_grid(alpha, beta, gamma, omega) -> None:
    # a pole on the grid: x = α + γω² = 0 and y = βω = 0 exactly, i.e. an undamped block
    # (β = 0) of a sample with α = ω² for a grid point (2×2, γ = −1; α − ω² is an exact
    # zero only then), or α = 0 (1×1, γ = 0)
    hits = np.isin(alpha, omega * omega) & (gamma == -1.0) | (alpha == 0.0) & (gamma == 0.0)
    if np.any((beta == 0.0) & hits):
        raise ValueError("omega: a frequency hits an undamped pole of a sample")


def _fixed_rows(alpha, beta, gamma, omega):
    """Blocks whose ``A_k`` is the same in every sample, and their rows ``x r``, ``y r``."""
    fixed = (np.ptp(alpha, axis=0) == 0) & (np.ptp(beta, axis=0) == 0)
    x = alpha[0, :, None] + gamma[:, None] * omega**2
    y = beta[0, :, None] * omega
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(fixed[:, None], 1.0 / (x * x + y * y), 0.0)
    return fixed, x * r, y * r


def _pairs_safe(alpha, beta, gamma, fixed, omega) -> bool:
    """Whether two varying blocks may share one division, ``t = 1/(d₁ d₂)``.

    ``d = x² + y²`` lies in ``[(β ω_min)², (|α| + |γ| ω_max²)² + (β ω_max)²]`` (``y = βω``,
    ``x = α + γω²``), so ``d₁ d₂`` neither overflows nor underflows when every block's
    bounds lie within ``1e∓150``; an undamped varying block (``β = 0``) is never paired.
    """
    vary = ~fixed
    if not np.any(vary):
        return False
    a, b = np.abs(alpha[:, vary]), np.abs(beta[:, vary])
    w_lo, w_hi = np.min(omega), np.max(omega)
    upper = (a + np.abs(gamma[vary]) * w_hi * w_hi) ** 2 + (b * w_hi) ** 2
    lower = (b * w_lo) ** 2
    return bool(np.max(upper) < 1e150 and np.min(lower) > 1e-150)


def affine_modal_response(delta, S0, basis, n: int, blocks, omega, out) -> None:
    """Fill ``out`` with the responses of ``[A B; C D] = S₀ + Σ δ_i S_i``, modal ``A``.

    The same sums as :func:`modal_response`, but the kernel forms each sample's
    realisation and its block numerators itself, so no stacked ``(N, n + ny, n + nu)``
    array or coefficient arrays are built in numpy (about a third of the time of a
    large batch otherwise).

    Parameters
    ----------
    delta : ndarray, shape (N, k)
        Perturbations.
    S0 : ndarray, shape (n + ny, n + nu)
        Nominal ``[A B; C D]``.
    basis : ndarray, shape (k, n + ny, n + nu)
        ``S_i``; with ``S0`` it keeps ``A`` block diagonal with the blocks ``blocks``.
    n : int
        Number of states.
    blocks : tuple of list
        1×1 and 2×2 state blocks (from ``sampling._modal_blocks``).
    omega : ndarray, shape (L,)
        Frequencies, rad/s.
    out : ndarray, complex, shape (N, ny nu, L)
        Written in place (C-contiguous).

    Raises
    ------
    RuntimeError
        If numba is not available (check :func:`available` first).
    ValueError
        If a frequency hits an undamped pole of a sample.
    """
    global _kernel
    if not available():
        raise RuntimeError("the compiled kernel needs numba (pip install numba)")
    if _kernel is None:
        _kernel = _compile()
    one = np.array([g[0] for g in blocks[0]], dtype=np.int64)
    two = np.array(blocks[1], dtype=np.int64).reshape(-1, 2)
    delta, S0, basis, omega = (_kernel_array(v) for v in (delta, S0, basis, omega))
    # det(sI − A_k) = −γ s² − β s + α per block, from the A entries only (affine in δ)
    entry = lambda i, j: S0[i, j] + delta @ basis[:, i, j]  # noqa: E731
    alpha = np.empty((delta.shape[0], one.size + two.shape[0]))
    beta = np.empty_like(alpha)
    for kk, j in enumerate(one):
        alpha[:, kk], beta[:, kk] = -entry(j, j), -1.0
    for kk, (i0, i1) in enumerate(two, start=one.size):
        a, d = entry(i0, i0), entry(i1, i1)
        alpha[:, kk] = a * d - entry(i0, i1) * entry(i1, i0)
        beta[:, kk] = a + d
    gamma = np.concatenate([np.zeros(one.size), -np.ones(two.shape[0])])
    _check_no_pole_on_grid(alpha, beta, gamma, omega)
    fixed, fixed_xr, fixed_yr = _fixed_rows(alpha, beta, gamma, omega)
    paired = _pairs_safe(alpha, beta, gamma, fixed, omega)
    _kernel.affine_kernel(
        delta, S0, basis, int(n), one, two, alpha, beta, fixed, fixed_xr, fixed_yr, omega, out,
        bool(paired),
    )  # fmt: skip
