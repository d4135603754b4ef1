"""The numba-compiled kernel of :mod:`.modal_kernel` (imported only when numba is used).

Module-level functions so that numba's on-disk cache (``cache=True``) holds them
between processes.
"""

import numba
import numpy as np

FAST = {"nsz", "contract"}


@numba.njit(inline="always", cache=True, fastmath=FAST)
def _accumulate(re, im, xr, yr, qk, pk, omega):
    """``re + j im += (Q_k + jω P_k)(x_k + j y_k) r_k`` for one channel and block."""
    if pk == 0.0:  # canonical modal form: C picks position, P_k = C_k B_k = 0
        for i in range(omega.size):
            re[i] += qk * xr[i]
            im[i] += qk * yr[i]
    else:
        for i in range(omega.size):
            wp = omega[i] * pk
            re[i] += qk * xr[i] - wp * yr[i]
            im[i] += qk * yr[i] + wp * xr[i]


@numba.njit(parallel=True, cache=True, fastmath=FAST)
def kernel(alpha, beta, gamma, fixed, fixed_xr, fixed_yr, q, p, d, omega, out):
    """Fill ``out[s, c, :]``; arguments as :func:`.modal_kernel.modal_response` plus the
    certain blocks' rows ``fixed_xr = x r``, ``fixed_yr = y r`` where ``fixed`` is True."""
    n_samples, n_blocks = alpha.shape
    n_channels = q.shape[1]
    n_freq = omega.size
    w2 = omega * omega
    for s in numba.prange(n_samples):
        re = np.empty((n_channels, n_freq))
        im = np.empty((n_channels, n_freq))
        xr = np.empty(n_freq)
        yr = np.empty(n_freq)
        for c in range(n_channels):
            dc = d[s, c]
            for i in range(n_freq):
                re[c, i] = dc
                im[c, i] = 0.0
        for k in range(n_blocks):
            if fixed[k]:  # A_k certain (e.g. the rigid body): rows computed once, outside
                for c in range(n_channels):
                    _accumulate(
                        re[c], im[c], fixed_xr[k], fixed_yr[k], q[s, c, k], p[s, c, k], omega
                    )
                continue
            a, b, g = alpha[s, k], beta[s, k], gamma[k]
            for i in range(n_freq):
                x = a + g * w2[i]
                y = b * omega[i]
                r = 1.0 / (x * x + y * y)
                xr[i] = x * r
                yr[i] = y * r
            for c in range(n_channels):
                _accumulate(re[c], im[c], xr, yr, q[s, c, k], p[s, c, k], omega)
        for c in range(n_channels):
            for i in range(n_freq):
                out[s, c, i] = complex(re[c, i], im[c, i])


@numba.njit(parallel=True, cache=True, fastmath=FAST)
def affine_kernel(
    delta, S0, basis, n, one, two, alpha, beta, fixed, fixed_xr, fixed_yr, omega, out
):
    """Fill ``out[s]`` for ``[A B; C D] = S₀ + Σ δ_i S_i`` sample by sample (no stacked S):
    per sample the realisation, the numerators ``Q, P`` of its blocks (1×1 blocks ``one``,
    2×2 blocks ``two``, in the order of ``alpha``/``beta``), then the frequency loops."""
    n_samples, k = delta.shape
    rows, cols = S0.shape
    ny, nu = rows - n, cols - n
    n_one = one.size
    n_blocks = alpha.shape[1]
    n_freq = omega.size
    w2 = omega * omega
    for s in numba.prange(n_samples):
        S = S0.copy()
        for i in range(k):
            di = delta[s, i]
            if di != 0.0:
                for r in range(rows):
                    for c in range(cols):
                        S[r, c] += di * basis[i, r, c]
        re = np.empty((ny * nu, n_freq))
        im = np.empty((ny * nu, n_freq))
        xr = np.empty(n_freq)
        yr = np.empty(n_freq)
        for o in range(ny):
            for j in range(nu):
                dc = S[n + o, n + j]
                for i in range(n_freq):
                    re[o * nu + j, i] = dc
                    im[o * nu + j, i] = 0.0
        for kk in range(n_blocks):
            if fixed[kk]:
                xk, yk = fixed_xr[kk], fixed_yr[kk]
            else:
                a, b, g = alpha[s, kk], beta[s, kk], (0.0 if kk < n_one else -1.0)
                for i in range(n_freq):
                    x = a + g * w2[i]
                    y = b * omega[i]
                    r = 1.0 / (x * x + y * y)
                    xr[i] = x * r
                    yr[i] = y * r
                xk, yk = xr, yr
            for o in range(ny):
                for j in range(nu):
                    if kk < n_one:  # 1×1 block: Q = c b, P = 0
                        q0 = one[kk]
                        qk = S[n + o, q0] * S[q0, n + j]
                        pk = 0.0
                    else:  # 2×2 block: P = C_k B_k, Q = C_k [[−d, b], [c, −a]] B_k
                        i0, i1 = two[kk - n_one, 0], two[kk - n_one, 1]
                        a_, b_, c_, d_ = S[i0, i0], S[i0, i1], S[i1, i0], S[i1, i1]
                        c0, c1 = S[n + o, i0], S[n + o, i1]
                        b0, b1 = S[i0, n + j], S[i1, n + j]
                        pk = c0 * b0 + c1 * b1
                        qk = c0 * (b_ * b1 - d_ * b0) + c1 * (c_ * b0 - a_ * b1)
                    _accumulate(re[o * nu + j], im[o * nu + j], xk, yk, qk, pk, omega)
        for c in range(ny * nu):
            for i in range(n_freq):
                out[s, c, i] = complex(re[c, i], im[c, i])
