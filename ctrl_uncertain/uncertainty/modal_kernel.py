"""Compiled kernel for the frequency responses of many modal realisations (numba).

The numpy path of :func:`~ctrl_uncertain.uncertainty.sampling.batch_frequency_response`
makes several passes over per-chunk basis arrays; this kernel makes one: per sample
it walks the frequencies once per block, keeps the sums for every channel in two
rows of length L that stay in the L1 cache, and writes each complex output once.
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

import os

import numpy as np

__all__ = ["available", "modal_response"]

try:  # optional accelerator
    import numba
except ImportError:  # pragma: no cover - exercised where numba is not installed
    numba = None

_kernel = None


def available() -> bool:
    """Whether the compiled kernel can run here.

    Returns
    -------
    bool
        True when numba imports and ``CTRL_UNCERTAIN_NUMBA`` is not ``"0"``.
    """
    return numba is not None and os.environ.get("CTRL_UNCERTAIN_NUMBA", "1") != "0"


def _compile():
    @numba.njit(parallel=True, cache=True, fastmath={"nsz", "contract"})
    def kernel(alpha, beta, gamma, q, p, d, omega, out, hit):  # pragma: no cover - compiled
        n_samples, n_blocks = alpha.shape
        n_channels = q.shape[1]
        n_freq = omega.size
        for s in numba.prange(n_samples):
            re = np.empty((n_channels, n_freq))
            im = np.empty((n_channels, n_freq))
            xr = np.empty(n_freq)
            yr = np.empty(n_freq)
            for c in range(n_channels):
                for i in range(n_freq):
                    re[c, i] = d[s, c]
                    im[c, i] = 0.0
            for k in range(n_blocks):
                a, b, g = alpha[s, k], beta[s, k], gamma[k]
                for i in range(n_freq):
                    w = omega[i]
                    x = a + g * w * w
                    y = b * w
                    den = x * x + y * y
                    if den == 0.0:
                        hit[s] = True
                        den = 1.0
                    r = 1.0 / den
                    xr[i] = x * r
                    yr[i] = y * r
                for c in range(n_channels):
                    qk, pk = q[s, c, k], p[s, c, k]
                    if pk == 0.0:  # canonical modal form: C picks position, P_k = C_k B_k = 0
                        for i in range(n_freq):
                            re[c, i] += qk * xr[i]
                            im[c, i] += qk * yr[i]
                    else:
                        for i in range(n_freq):
                            wp = omega[i] * pk
                            re[c, i] += qk * xr[i] - wp * yr[i]
                            im[c, i] += qk * yr[i] + wp * xr[i]
            for c in range(n_channels):
                for i in range(n_freq):
                    out[s, c, i] = complex(re[c, i], im[c, i])

    return kernel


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
    hit = np.zeros(alpha.shape[0], dtype=np.bool_)
    args = [np.ascontiguousarray(v, dtype=float) for v in (alpha, beta, gamma, Q, P, D, omega)]
    _kernel(*args, out, hit)
    if hit.any():
        raise ValueError("omega: a frequency hits an undamped pole of a sample")
