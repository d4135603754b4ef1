"""Sampling the uncertain model: random δ, box vertices, batched frequency responses.

Batched frequency response
--------------------------
:func:`batch_frequency_response` evaluates ``C (sI − A)⁻¹ B + D`` for thousands of
sampled realisations at once.  When ``A`` is block diagonal with 1×1 and 2×2 blocks in
every sample (the canonical modal form; the structural pattern of the nominal and of
every basis term is checked) each block's resolvent is closed form.  In continuous
time it is evaluated in real arithmetic: per block one reciprocal ``r = 1/|det(jωI −
A_k)|²`` and one product ``x r`` per sample and frequency (outer products by BLAS),
then one batched ``matmul`` of the numerator coefficients with the basis
``[r; x r; 1]`` gives ``Re G`` and ``Im G / ω`` directly (derivation in
:func:`_frf_modal`); blocks whose ``A_k`` is certain are evaluated once.  Chunks of
samples sized to a core's L2 cache run on threads (numpy releases the GIL), so the
memory is bounded by the chunk size times the number of threads, plus the output.
With numba installed, large batches go through one compiled pass per sample
instead (:mod:`.modal_kernel`, the same expression; about 2.5x less CPU).
In discrete time the same blocks are evaluated on the unit circle ``z = e^{jω dt}``
in complex arithmetic (``1/det(zI − A_k)`` and one ``matmul`` per numerator part);
other structures use batched :func:`numpy.linalg.solve` in bounded chunks, also on
threads.

Methods of ``UncertainStateSpace``
----------------------------------
``sample_delta``, ``sample``, ``vertices`` and ``frequency_response`` are defined
here on the model (their first argument) and bound in :mod:`.uss` as methods.
"""

from __future__ import annotations

import contextlib
import os
from concurrent.futures import ThreadPoolExecutor

import control
import numpy as np
from scipy.linalg.blas import dger
from threadpoolctl import threadpool_limits

from .._validation import as_finite_array, check_frequencies, check_positive_int
from . import modal_kernel
from ._structure import _corner_deltas

__all__ = ["batch_frequency_response"]

_CHUNK = 16  # discrete modal path: samples per chunk (findings.md, "Sampling Bodes fast")
#: continuous modal path: doubles in one chunk's basis array (~0.7 MB, inside a 2 MB L2)
_CACHE_DOUBLES = 90_000
_MAX_THREADS = 8
#: responses (samples x channels x frequencies) from which BLAS is held to one thread
_MIN_LIMITED = 200_000
_MAX_VERTEX_PARAMS = 16
#: responses from which the compiled kernel (numba, when installed) takes the modal path
_MIN_COMPILED = 200_000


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
    """Per-sample, per-block ``α, β, γ`` and numerators ``Q, P`` of shape (N, ny nu, K).

    ``det(sI − A_k) = −γ s² − β s + α`` (2×2: ``α = det A_k``, ``β = tr A_k``,
    ``γ = −1``; 1×1: ``α = −a``, ``β = −1``, ``γ = 0``) and
    ``C_k adj(sI − A_k) B_k = Q_k + s P_k`` (``P_k = 0`` for 1×1 blocks).
    """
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
    alpha = np.concatenate([-A[:, i1, i1], a * d - b * cc], axis=1)
    beta = np.concatenate([-np.ones((N, i1.size)), tr], axis=1)
    gamma = np.concatenate([np.zeros(i1.size), -np.ones(i2.shape[0])])
    K = alpha.shape[1]
    Q = np.concatenate([Q1, Q2], axis=1).reshape(N, K, ny * nu).transpose(0, 2, 1)
    P = np.concatenate([np.zeros_like(Q1), P2], axis=1).reshape(N, K, ny * nu)
    return alpha, beta, gamma, Q, P.transpose(0, 2, 1), D


def _chunk_size(rows: int, L: int) -> int:
    """Samples per chunk so that the (chunk, rows, L) basis stays in a core's L2 cache."""
    return max(1, min(64, _CACHE_DOUBLES // max(1, rows * L)))


def _n_threads(n_chunks: int) -> int:
    """Worker threads: the cores this process may use, at most one per two chunks."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(cores, _MAX_THREADS, n_chunks // 2))


def _run_chunks(work, N: int, chunk: int) -> None:
    """``work(lo, hi)`` over contiguous ranges of samples, one range per thread.

    numpy releases the GIL in its ufunc loops and in 2-D ``matmul``, so the threads
    run on separate cores (BLAS is held to one thread by the caller, see
    :func:`_single_threaded_blas`).
    """
    threads = _n_threads(-(-N // chunk))
    if threads == 1:
        work(0, N)
        return
    edges = np.linspace(0, N, threads + 1).astype(int)
    with ThreadPoolExecutor(threads) as pool:
        futures = [pool.submit(work, lo, hi) for lo, hi in zip(edges[:-1], edges[1:], strict=True)]
        for f in futures:
            f.result()


def _single_threaded_blas(size: int):
    """BLAS held to one thread for a large batch.

    Its matrices are small, so threaded BLAS only adds synchronisation, and its
    spinning threads take the cores from ours; the limit itself costs about half a
    millisecond, so small batches go without.
    """
    if size < _MIN_LIMITED:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _frf_modal(S, n, omega, blocks, out) -> None:
    """Continuous-time modal blocks in real arithmetic (see :func:`batch_frequency_response`)."""
    alpha, beta, gamma, Q, P, D = _modal_coefficients(S, n, blocks)
    N, K = alpha.shape
    p, L = Q.shape[1], omega.size
    if out.size >= _MIN_COMPILED and modal_kernel.available():
        # one fused pass per sample (same expression term by term; see modal_kernel)
        modal_kernel.modal_response(
            alpha, beta, gamma, Q, P, D.reshape(N, p), omega, out.reshape(N, p, L)
        )
        return
    # blocks whose A_k is the same in every sample (e.g. the rigid-body mode) go last:
    # their basis rows are computed once per thread, not once per chunk
    varies = np.ptp(alpha, axis=0) + np.ptp(beta, axis=0) > 0
    order = np.concatenate([np.flatnonzero(varies), np.flatnonzero(~varies)])
    alpha, beta, gamma, Q, P = (
        alpha[:, order],
        beta[:, order],
        gamma[order],
        Q[..., order],
        P[..., order],
    )
    kv = int(np.count_nonzero(varies))
    # G(jω) = Σ_k (Q_k + jωP_k)(x_k + jy_k) r_k + D, x = α + γω², y = βω, r = 1/(x² + y²):
    #   Re G = Σ_k (Q_k + β_k P_k)(x_k r_k) − α_k β_k P_k r_k + D    (ω² = α − x when γ = −1;
    #   Im G = ω Σ_k P_k (x_k r_k) + β_k Q_k r_k                       P_k = 0 when γ = 0)
    # so both parts are one matmul of coefficients with the basis [r; x r; 1], without
    # cancellation between large terms (x is formed first); Im needs one product with ω.
    # The canonical modal form (C picks position, B drives velocity) has P = C_k B_k = 0:
    # then Re uses only [x r; 1] and Im only r, and the matmul halves.
    sparse = not np.any(P)
    if sparse:
        c_re = np.concatenate([Q, D.reshape(N, p, 1)], axis=2)  # on [x r; 1]
        c_im = beta[:, None] * Q  # on r
    else:
        coef = np.zeros((N, p, 2, 2 * K + 1))  # [sample, channel, (Re, Im / ω), basis row]
        coef[:, :, 0, :K] = -(alpha * beta)[:, None] * P
        coef[:, :, 0, K : 2 * K] = Q + beta[:, None] * P
        coef[:, :, 0, 2 * K] = D.reshape(N, p)
        coef[:, :, 1, :K] = beta[:, None] * Q
        coef[:, :, 1, K : 2 * K] = P
        coef = coef.reshape(N, 2 * p, 2 * K + 1)
    # x = α + γω² and β²ω² are outer products: BLAS (dgemm, dger) forms them at the speed of
    # a contiguous pass, where numpy's broadcasting loops are 3-4x slower
    ag = np.ascontiguousarray(np.stack([alpha, np.broadcast_to(gamma, alpha.shape)], axis=-1))
    b2 = np.ascontiguousarray(beta**2)
    w12 = np.stack([np.ones(L), omega**2])  # (2, L)
    w2 = np.ascontiguousarray(omega**2)
    chunk = _chunk_size(2 * K + 1, L)
    flat = out.view(float).reshape(N, p, L, 2)  # out is C-contiguous complex: (Re, Im) pairs

    def basis(F, x, v, ag_, b2_):
        """Rows ``r`` (F[:, :k]) and ``x r`` (F[:, K:K + k]) of k blocks of m samples."""
        m, k = ag_.shape[:2]
        xs, vs = x[:m, :k], v[:m, :k]  # contiguous (m, k, L)
        np.matmul(ag_.reshape(m * k, 2), w12, out=xs.reshape(m * k, L))  # x = α + γω²
        np.multiply(xs, xs, out=vs)
        # vᵀ += ω² (β²)ᵀ in place (vᵀ is Fortran-contiguous): |det(jωI − A_k)|² = x² + β²ω²
        dger(1.0, w2, b2_.reshape(m * k), a=vs.reshape(m * k, L).T, overwrite_a=True)
        rs = F[:m, :k]
        with np.errstate(divide="raise", invalid="raise"):
            try:
                np.divide(1.0, vs, out=rs)
            except FloatingPointError as exc:
                raise ValueError("omega: a frequency hits an undamped pole of a sample") from exc
        np.multiply(xs, rs, out=F[:m, K : K + k])  # x r

    def work(lo, hi):
        m0 = min(chunk, hi - lo)
        F = np.empty((m0, 2 * K + 1, L))
        x, v = np.empty((m0, max(kv, K - kv), L)), np.empty((m0, max(kv, K - kv), L))
        M = np.empty((m0, 2 * p, L))
        F[:, 2 * K] = 1.0
        if kv < K:  # certain blocks: the same rows for every chunk
            fixed = np.empty((1, 2 * K + 1, L))
            basis(fixed[:, kv:], x, v, ag[:1, kv:], b2[:1, kv:])
            F[:, kv:K] = fixed[:, kv:K]
            F[:, K + kv : 2 * K] = fixed[:, K + kv : 2 * K]
        agv, b2v = np.ascontiguousarray(ag[:, :kv]), np.ascontiguousarray(b2[:, :kv])
        for s0 in range(lo, hi, chunk):
            m = min(chunk, hi - s0)
            sl = slice(s0, s0 + m)
            if kv:
                basis(F, x, v, agv[sl], b2v[sl])
            if sparse:
                re, im = M[:m, :p], M[:m, p:]
                np.matmul(c_re[sl], F[:m, K:], out=re)  # (m, p, K + 1) @ (m, K + 1, L)
                np.matmul(c_im[sl], F[:m, :K], out=im)  # (m, p, K) @ (m, K, L): Im / ω
            else:
                parts = M[:m].reshape(m, p, 2, L)
                np.matmul(coef[sl], F[:m], out=M[:m])  # (m, 2p, J) @ (m, J, L)
                re, im = parts[:, :, 0], parts[:, :, 1]
            np.copyto(flat[sl, :, :, 0], re)
            np.multiply(im, omega, out=flat[sl, :, :, 1])

    _run_chunks(work, N, chunk)


def _frf_modal_discrete(S, n, omega, dt, blocks, out) -> None:
    """Modal blocks on the unit circle: Σ_k (Q_k + z P_k) / (−γ_k z² − β_k z + α_k) + D."""
    alpha, beta, gamma, Q, P, D = _modal_coefficients(S, n, blocks)
    N, K = alpha.shape
    p = out.shape[1] * out.shape[2]
    z = np.exp(1j * omega * (1.0 if dt is True else float(dt)))
    z2 = -gamma[:, None] * z**2  # (K, L): z² for 2x2 blocks, 0 for 1x1
    c = min(_CHUNK, N)
    for s0 in range(0, N, c):
        sl = slice(s0, min(s0 + c, N))
        den = z2 - beta[sl, :, None] * z + alpha[sl, :, None]  # det(zI − A_k), (m, K, L)
        with np.errstate(divide="raise", invalid="raise"):
            try:
                inv = 1.0 / den
            except FloatingPointError as exc:
                raise ValueError("omega: a frequency hits a pole of a sample") from exc
        g = Q[sl] @ inv + (P[sl] @ inv) * z + D[sl].reshape(-1, p, 1)
        out[sl] = g.reshape(out[sl].shape)


def _frf_general(S, n, omega, dt, out) -> None:
    """Any structure: batched ``numpy.linalg.solve`` of ``(sI − A) X = B``, threads over chunks."""
    N, ny, nu, L = S.shape[0], S.shape[1] - n, S.shape[2] - n, omega.size
    if dt == 0:
        s = 1j * omega
    else:
        s = np.exp(1j * omega * (1.0 if dt is True else float(dt)))
    # chunk so the (c, L, n, n) complex work array stays below ~16 MB per thread
    chunk = max(1, int(16e6 // max(1, L * n * (n + nu) * 16)))
    eye = np.eye(n)

    def work(lo, hi):
        for s0 in range(lo, hi, chunk):
            Sc = S[s0 : min(s0 + chunk, hi)]
            A, B, C, D = Sc[:, :n, :n], Sc[:, :n, n:], Sc[:, n:, :n], Sc[:, n:, n:]
            if n:
                lhs = s[None, :, None, None] * eye - A[:, None]
                rhs = np.broadcast_to(B[:, None], lhs.shape[:2] + (n, nu))
                try:
                    X = np.linalg.solve(lhs, rhs)
                except np.linalg.LinAlgError as exc:
                    raise ValueError(
                        f"omega: a frequency hits a pole of a sample ({exc})"
                    ) from exc
                G = C[:, None] @ X + D[:, None]
            else:
                G = np.broadcast_to(D[:, None], (Sc.shape[0], L, ny, nu))
            out[s0 : s0 + Sc.shape[0]] = np.moveaxis(G, 1, 3)

    _run_chunks(work, N, chunk)


def batch_frequency_response(S, n: int, omega, dt=0, pattern=None) -> np.ndarray:
    """Frequency responses ``C (sI − A)⁻¹ B + D`` of many realisations at once.

    When ``A`` is block diagonal with 1×1 and 2×2 blocks (the canonical modal
    form; detected from the structural pattern) each block's resolvent is closed
    form: ``adj(sI − A_k) = sI + A_k − tr(A_k) I``, so
    ``C_k (sI − A_k)⁻¹ B_k = (Q_k + s P_k) / (s² − tr(A_k) s + det A_k)`` with
    ``P_k = C_k B_k``, ``Q_k = C_k (A_k − tr(A_k) I) B_k`` (eq. 6 per mode).  In
    continuous time, with ``det(jωI − A_k) = x − jy``, ``x = det A_k − ω²``,
    ``y = ω tr A_k`` and ``r = 1/(x² + y²)``,

        Re G = Σ_k (Q_k + β_k P_k) x_k r_k − α_k β_k P_k r_k + D,
        Im G = ω Σ_k P_k x_k r_k + β_k Q_k r_k          (α = det A_k, β = tr A_k),

    one batched ``matmul`` of per-sample coefficients with the basis
    ``[r; x r; 1]`` (half of it when every ``P_k = 0``, as in the canonical modal
    form), in chunks that fit a core's L2 cache, on threads.  Cost per sample and
    frequency: one division and a few products per uncertain block, plus
    ``2 ny nu (2K + 1)`` multiply-adds.  Discrete time uses the same blocks at
    ``z = e^{jω dt}`` (complex arithmetic).  Other structures use batched
    :func:`numpy.linalg.solve` in bounded chunks.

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
    blocks = _modal_blocks(pattern)
    with _single_threaded_blas(out.size):
        if blocks is not None and dt == 0:
            _frf_modal(S, n, omega, blocks, out)
        elif blocks is not None:
            _frf_modal_discrete(S, n, omega, dt, blocks, out)
        else:
            _frf_general(S, n, omega, dt, out)
    return out


# --------------------------------------------------------------------------------------
# sampling methods of UncertainStateSpace (bound in uss.py)
# --------------------------------------------------------------------------------------


def _sample_delta(uss, n: int, seed=0) -> np.ndarray:
    """Draw δ uniformly in the box ``[−1, 1]^k``.

    Parameters
    ----------
    uss : UncertainStateSpace
        The model (``self`` when called as a method).
    n : int
        Number of samples.
    seed : int, numpy.random.Generator or None, optional
        Seed for :func:`numpy.random.default_rng`.

    Returns
    -------
    numpy.ndarray, shape (n, k)
        The draws; the same as those behind ``sample(n, seed)`` and
        ``frequency_response(omega, n, seed=seed)``.

    Raises
    ------
    ValueError
        If ``n`` is not a positive integer or ``seed`` is not a valid seed.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
    >>> u.sample_delta(3, seed=1).shape
    (3, 1)
    """
    n = check_positive_int(n, "n")
    try:
        rng = np.random.default_rng(seed)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"seed: expected an int, a numpy Generator or None ({exc})") from exc
    return rng.uniform(-1.0, 1.0, size=(n, uss.n_params))


def _sample(uss, n: int, seed=0) -> list[control.StateSpace]:
    """Random plants, δ uniform in the box (see :meth:`sample_delta`).

    Parameters
    ----------
    uss : UncertainStateSpace
        The model (``self`` when called as a method).
    n : int
        Number of samples.
    seed : int, numpy.random.Generator or None, optional
        Seed for :func:`numpy.random.default_rng`.

    Returns
    -------
    list of control.StateSpace
        ``n`` plants.

    Raises
    ------
    ValueError
        If ``n`` is not a positive integer.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
    >>> len(u.sample(4))
    4
    """
    return [uss._make(S) for S in uss.matrices(uss.sample_delta(n, seed))]


def _vertices(uss) -> list[control.StateSpace]:
    """The ``2^k`` plants at the corners of the box.

    Parameters
    ----------
    uss : UncertainStateSpace
        The model (``self`` when called as a method).

    Returns
    -------
    list of control.StateSpace
        In :func:`itertools.product` order of ``(-1, +1)`` per parameter (the
        last parameter varies fastest).

    Raises
    ------
    ValueError
        If ``k > 16`` (more than 65,536 vertices).

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2), np.ones((2, 2))])
    >>> len(u.vertices())
    4
    """
    k = uss.n_params
    if k > _MAX_VERTEX_PARAMS:
        raise ValueError(
            f"vertices: {k} parameters give 2**{k} vertices; refused above "
            f"{_MAX_VERTEX_PARAMS} parameters (use sample() or fewer n_params)"
        )
    return [uss._make(S) for S in uss.matrices(_corner_deltas(k))]


def _frequency_response(uss, omega, n: int | None = None, delta=None, seed=0) -> np.ndarray:
    """Frequency responses of many samples at once, shape (N, ny, nu, L).

    Vectorised over samples and frequencies by
    :func:`batch_frequency_response`: closed-form
    2×2 resolvents of the modal blocks in real arithmetic when the nominal and
    every basis term keep ``A`` block diagonal, one batched ``matmul`` per chunk of
    samples, chunks on threads (batched :func:`numpy.linalg.solve` for other
    structures).

    Parameters
    ----------
    uss : UncertainStateSpace
        The model (``self`` when called as a method).
    omega : array_like, shape (L,)
        Frequencies in rad/s, positive and increasing.
    n : int, optional
        Number of random samples (δ from :meth:`sample_delta` with ``seed``).
    delta : array_like, shape (N, k), optional
        Explicit perturbations (any magnitude); excludes ``n``.  If neither
        ``n`` nor ``delta`` is given, the nominal response, N = 1.
    seed : int, numpy.random.Generator or None, optional
        Seed for the random samples.

    Returns
    -------
    numpy.ndarray, complex, shape (N, ny, nu, L)
        ``frf[s, i, j, l]`` as in python-control's ``frdata`` with a sample axis.

    Raises
    ------
    ValueError
        If ``omega`` is invalid, both ``n`` and ``delta`` are given, ``delta``
        has the wrong shape, or a frequency hits a pole.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
    >>> u.frequency_response([1.0, 10.0], n=5).shape
    (5, 1, 1, 2)
    """
    omega = check_frequencies(omega, "omega")
    if n is not None and delta is not None:
        raise ValueError("n, delta: give either a number of samples or explicit delta")
    if delta is not None:
        delta = uss._check_delta(delta, "delta", allow_outside=True, batch=True)
    elif n is not None:
        delta = uss.sample_delta(n, seed)
    else:
        delta = np.zeros((1, uss.n_params))
    n, ny, nu = uss.shape
    pattern = (uss._S0[:n, :n] != 0) | np.any(uss.basis[:, :n, :n] != 0, axis=0)
    blocks = _modal_blocks(pattern)
    size = delta.shape[0] * ny * nu * omega.size
    if uss.dt == 0 and blocks is not None and size >= _MIN_COMPILED and modal_kernel.available():
        # compiled: each sample's realisation formed inside the kernel, no stacked S
        out = np.empty((delta.shape[0], ny, nu, omega.size), dtype=complex)
        modal_kernel.affine_modal_response(
            delta, uss._S0, uss.basis, n, blocks, omega, out.reshape(delta.shape[0], ny * nu, -1)
        )
        return out
    return batch_frequency_response(uss.matrices(delta), n, omega, uss.dt, pattern)
