"""The numba-compiled kernel of :mod:`.modal_kernel` (imported only when numba is used).

Module-level functions so that numba's on-disk cache (``cache=True``) holds them
between processes.
"""

import numba
import numpy as np

FAST = {"nsz", "contract"}
#: samples per task of the parallel loop (its buffers are allocated once per task)
_CHUNK = 64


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


@numba.njit(inline="always", cache=True, fastmath=FAST)
def _varying_pair(re, im, c, a, b, g, q0, p0, q1, p1, omega, w2):
    """Channels ``c`` and ``c + 1`` += their terms of one block whose ``A_k`` varies,
    ``x = α + γω²``, ``y = βω``, ``r = 1/(x² + y²)`` computed once for both channels in
    the same pass (no rows of ``x r``, ``y r`` stored and read back per channel)."""
    if p0 == 0.0 and p1 == 0.0:  # canonical modal form: P_k = C_k B_k = 0
        for i in range(omega.size):
            x = a + g * w2[i]
            y = b * omega[i]
            r = 1.0 / (x * x + y * y)
            xr, yr = x * r, y * r
            re[c, i] += q0 * xr
            im[c, i] += q0 * yr
            re[c + 1, i] += q1 * xr
            im[c + 1, i] += q1 * yr
    else:
        for i in range(omega.size):
            x = a + g * w2[i]
            y = b * omega[i]
            r = 1.0 / (x * x + y * y)
            xr, yr = x * r, y * r
            wp0, wp1 = omega[i] * p0, omega[i] * p1
            re[c, i] += q0 * xr - wp0 * yr
            im[c, i] += q0 * yr + wp0 * xr
            re[c + 1, i] += q1 * xr - wp1 * yr
            im[c + 1, i] += q1 * yr + wp1 * xr


@numba.njit(inline="always", cache=True, fastmath=FAST)
def _varying_last(re, im, out, a, b, g, qk, pk, omega, w2):
    """``out = re + j im`` + one channel's term of the last varying block: the sums
    are written out in the pass that adds their last term (no separate copy pass)."""
    for i in range(omega.size):
        x = a + g * w2[i]
        y = b * omega[i]
        r = 1.0 / (x * x + y * y)
        xr, yr = x * r, y * r
        wp = omega[i] * pk
        out[i] = complex(re[i] + (qk * xr - wp * yr), im[i] + (qk * yr + wp * xr))


@numba.njit(inline="always", cache=True, fastmath=FAST)
def _last_pair(re, im, out, c, a, b, g, q0, p0, q1, p1, omega, w2):
    """``out[c], out[c + 1] = re + j im`` + their terms of the last varying block."""
    for i in range(omega.size):
        x = a + g * w2[i]
        y = b * omega[i]
        r = 1.0 / (x * x + y * y)
        xr, yr = x * r, y * r
        wp0, wp1 = omega[i] * p0, omega[i] * p1
        out[c, i] = complex(re[c, i] + (q0 * xr - wp0 * yr), im[c, i] + (q0 * yr + wp0 * xr))
        out[c + 1, i] = complex(
            re[c + 1, i] + (q1 * xr - wp1 * yr), im[c + 1, i] + (q1 * yr + wp1 * xr)
        )


@numba.njit(inline="always", cache=True, fastmath=FAST)
def _two_blocks(re, im, c, k1, k2, alpha, beta, gamma, qs, ps, omega, w2):
    """Channels ``c``, ``c + 1`` += the terms of two varying blocks with one division:
    ``r₁ = d₂ t``, ``r₂ = d₁ t``, ``t = 1/(d₁ d₂)``, ``d = x² + y²`` (a few ulp; the
    caller has checked that ``d₁ d₂`` neither overflows nor underflows)."""
    a1, b1, g1, a2, b2, g2 = alpha[k1], beta[k1], gamma[k1], alpha[k2], beta[k2], gamma[k2]
    q10, q11, q20, q21 = qs[k1, c], qs[k1, c + 1], qs[k2, c], qs[k2, c + 1]
    p10, p11, p20, p21 = ps[k1, c], ps[k1, c + 1], ps[k2, c], ps[k2, c + 1]
    if p10 == 0.0 and p11 == 0.0 and p20 == 0.0 and p21 == 0.0:  # canonical modal form
        for i in range(omega.size):
            x1, x2 = a1 + g1 * w2[i], a2 + g2 * w2[i]
            y1, y2 = b1 * omega[i], b2 * omega[i]
            d1, d2 = x1 * x1 + y1 * y1, x2 * x2 + y2 * y2
            t = 1.0 / (d1 * d2)
            r1, r2 = d2 * t, d1 * t
            x1, y1, x2, y2 = x1 * r1, y1 * r1, x2 * r2, y2 * r2
            re[c, i] += q10 * x1 + q20 * x2
            im[c, i] += q10 * y1 + q20 * y2
            re[c + 1, i] += q11 * x1 + q21 * x2
            im[c + 1, i] += q11 * y1 + q21 * y2
    else:
        for i in range(omega.size):
            w = omega[i]
            x1, x2 = a1 + g1 * w2[i], a2 + g2 * w2[i]
            y1, y2 = b1 * w, b2 * w
            d1, d2 = x1 * x1 + y1 * y1, x2 * x2 + y2 * y2
            t = 1.0 / (d1 * d2)
            r1, r2 = d2 * t, d1 * t
            x1, y1, x2, y2 = x1 * r1, y1 * r1, x2 * r2, y2 * r2
            re[c, i] += q10 * x1 - w * p10 * y1 + q20 * x2 - w * p20 * y2
            im[c, i] += q10 * y1 + w * p10 * x1 + q20 * y2 + w * p20 * x2
            re[c + 1, i] += q11 * x1 - w * p11 * y1 + q21 * x2 - w * p21 * y2
            im[c + 1, i] += q11 * y1 + w * p11 * x1 + q21 * y2 + w * p21 * x2


@numba.njit(inline="always", cache=True, fastmath=FAST)
def _sample(
    out, re, im, alpha, beta, gamma, fixed, varying, fixed_xr, fixed_yr, qs, ps, omega, w2, paired
):
    """One sample: ``out[c] = Σ_k (Q_k + jω P_k)(x_k + j y_k) r_k`` + the ``re``, ``im``
    it starts from (the feedthrough), ``qs``/``ps`` of shape ``(K, channels + pad)``.

    Certain blocks first (their rows ``x r``, ``y r`` precomputed), then the varying
    ones two channels per pass (and two blocks per pass if ``paired``); the last
    varying block writes ``out``."""
    n_ch = out.shape[0]
    nv = varying.size
    for kk in range(alpha.size):
        if fixed[kk]:
            for c in range(n_ch):
                _accumulate(re[c], im[c], fixed_xr[kk], fixed_yr[kk], qs[kk, c], ps[kk, c], omega)
    if nv == 0:
        for c in range(n_ch):
            for i in range(omega.size):
                out[c, i] = complex(re[c, i], im[c, i])
    else:
        _varying_blocks(out, re, im, alpha, beta, gamma, varying, qs, ps, omega, w2, paired)


@numba.njit(inline="always", cache=True, fastmath=FAST)
def _varying_blocks(out, re, im, alpha, beta, gamma, varying, qs, ps, omega, w2, paired):
    """The varying blocks of one sample (at least one), the last one writing ``out``."""
    n_ch = out.shape[0]
    n_pad = qs.shape[1]
    nv = varying.size
    m = 0
    if paired:
        while m + 2 < nv:  # pairs of blocks, the last block kept for the write
            k1, k2 = varying[m], varying[m + 1]
            for c in range(0, n_pad, 2):
                _two_blocks(re, im, c, k1, k2, alpha, beta, gamma, qs, ps, omega, w2)
            m += 2
    while m + 1 < nv:
        kk = varying[m]
        a, b, g = alpha[kk], beta[kk], gamma[kk]
        for c in range(0, n_pad, 2):
            q0, p0, q1, p1 = qs[kk, c], ps[kk, c], qs[kk, c + 1], ps[kk, c + 1]
            _varying_pair(re, im, c, a, b, g, q0, p0, q1, p1, omega, w2)
        m += 1
    last = varying[nv - 1]
    a, b, g = alpha[last], beta[last], gamma[last]
    for c in range(0, n_ch - 1, 2):
        q0, p0, q1, p1 = qs[last, c], ps[last, c], qs[last, c + 1], ps[last, c + 1]
        _last_pair(re, im, out, c, a, b, g, q0, p0, q1, p1, omega, w2)
    if n_ch % 2:
        c = n_ch - 1
        _varying_last(re[c], im[c], out[c], a, b, g, qs[last, c], ps[last, c], omega, w2)


@numba.njit(parallel=True, cache=True, fastmath=FAST)
def kernel(alpha, beta, gamma, fixed, fixed_xr, fixed_yr, q, p, d, omega, out, paired):
    """Fill ``out[s, c, :]``; arguments as :func:`.modal_kernel.modal_response` plus the
    certain blocks' rows ``fixed_xr = x r``, ``fixed_yr = y r`` where ``fixed`` is True."""
    n_samples, n_blocks = alpha.shape
    n_channels = q.shape[1]
    n_pad = n_channels + n_channels % 2  # channels in pairs; a padded row of zeros
    n_freq = omega.size
    w2 = omega * omega
    varying = np.flatnonzero(~fixed)
    n_chunks = (n_samples + _CHUNK - 1) // _CHUNK
    for chunk in numba.prange(n_chunks):  # buffers once per chunk of samples
        re = np.zeros((n_pad, n_freq))
        im = np.zeros((n_pad, n_freq))
        qs = np.zeros((n_blocks, n_pad))
        ps = np.zeros((n_blocks, n_pad))
        for s in range(chunk * _CHUNK, min(n_samples, (chunk + 1) * _CHUNK)):
            for c in range(n_channels):
                dc = d[s, c]
                for i in range(n_freq):
                    re[c, i] = dc
                    im[c, i] = 0.0
                for kk in range(n_blocks):
                    qs[kk, c], ps[kk, c] = q[s, c, kk], p[s, c, kk]
            _sample(
                out[s],
                re,
                im,
                alpha[s],
                beta[s],
                gamma,
                fixed,
                varying,
                fixed_xr,
                fixed_yr,
                qs,
                ps,
                omega,
                w2,
                paired,
            )


@numba.njit(parallel=True, cache=True, fastmath=FAST)
def affine_kernel(
    delta, S0, basis, n, one, two, alpha, beta, fixed, fixed_xr, fixed_yr, omega, out, paired
):
    """Fill ``out[s]`` for ``[A B; C D] = S₀ + Σ δ_i S_i`` sample by sample (no stacked S):
    per sample the realisation, the numerators ``Q, P`` of its blocks (1×1 blocks ``one``,
    2×2 blocks ``two``, in the order of ``alpha``/``beta``), then the frequency loops."""
    n_samples, k = delta.shape
    rows, cols = S0.shape
    ny, nu = rows - n, cols - n
    n_pad = ny * nu + (ny * nu) % 2  # channels in pairs; a padded row of zeros
    n_one = one.size
    n_blocks = alpha.shape[1]
    n_freq = omega.size
    w2 = omega * omega
    gamma = np.full(n_blocks, -1.0)
    gamma[:n_one] = 0.0
    varying = np.flatnonzero(~fixed)
    n_chunks = (n_samples + _CHUNK - 1) // _CHUNK
    for chunk in numba.prange(n_chunks):  # buffers once per chunk of samples
        S = np.empty_like(S0)
        re = np.zeros((n_pad, n_freq))
        im = np.zeros((n_pad, n_freq))
        qs = np.zeros((n_blocks, n_pad))
        ps = np.zeros((n_blocks, n_pad))
        for s in range(chunk * _CHUNK, min(n_samples, (chunk + 1) * _CHUNK)):
            S[:] = S0
            for i in range(k):
                di = delta[s, i]
                if di != 0.0:
                    for r in range(rows):
                        for c in range(cols):
                            S[r, c] += di * basis[i, r, c]
            for o in range(ny):
                for j in range(nu):
                    ch = o * nu + j
                    dc = S[n + o, n + j]
                    for i in range(n_freq):
                        re[ch, i] = dc
                        im[ch, i] = 0.0
                    for kk in range(n_blocks):
                        if kk < n_one:  # 1×1 block: Q = c b, P = 0
                            q0 = one[kk]
                            qs[kk, ch] = S[n + o, q0] * S[q0, n + j]
                        else:  # 2×2 block: P = C_k B_k, Q = C_k [[−d, b], [c, −a]] B_k
                            i0, i1 = two[kk - n_one, 0], two[kk - n_one, 1]
                            a_, b_, c_, d_ = S[i0, i0], S[i0, i1], S[i1, i0], S[i1, i1]
                            c0, c1 = S[n + o, i0], S[n + o, i1]
                            b0, b1 = S[i0, n + j], S[i1, n + j]
                            ps[kk, ch] = c0 * b0 + c1 * b1
                            qs[kk, ch] = c0 * (b_ * b1 - d_ * b0) + c1 * (c_ * b0 - a_ * b1)
            _sample(
                out[s],
                re,
                im,
                alpha[s],
                beta[s],
                gamma,
                fixed,
                varying,
                fixed_xr,
                fixed_yr,
                qs,
                ps,
                omega,
                w2,
                paired,
            )
