"""Sampling the uncertain model: random δ, box vertices, batched frequency responses.

Batched frequency response
--------------------------
:func:`batch_frequency_response` evaluates ``C (sI − A)⁻¹ B + D`` for thousands of
sampled realisations at once.  In the canonical modal form each 1×1 or 2×2 block
of ``A`` has a closed-form resolvent, evaluated in real arithmetic with two
``matmul`` per chunk of 16 samples so that the work arrays stay in cache
(``notes/findings.md``, "Sampling Bodes fast"); in discrete time the same
blocks are evaluated on the unit circle ``z = e^{jω dt}`` in complex arithmetic
(``1/det(zI − A_k)`` and one ``matmul`` per numerator part); other structures use
batched :func:`numpy.linalg.solve` in bounded chunks.

Methods of ``UncertainStateSpace``
----------------------------------
``sample_delta``, ``sample``, ``vertices`` and ``frequency_response`` are defined
here on the model (their first argument) and bound in :mod:`.uss` as methods.
"""

from __future__ import annotations

import itertools

import control
import numpy as np

from .._validation import as_finite_array, check_frequencies, check_positive_int

__all__ = ["batch_frequency_response"]

_CHUNK = 16  # samples per chunk: keeps the (chunk, K, L) work arrays in cache (findings.md)
_MAX_VERTEX_PARAMS = 16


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


def _frf_modal_discrete(S, n, omega, dt, blocks, out) -> None:
    """Modal blocks on the unit circle: Σ_k (Q_k + z P_k) / (−γ_k z² − β_k z + α_k) + D."""
    alpha, beta, gamma, coef_r, _, D = _modal_coefficients(S, n, blocks)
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
        g = coef_r[sl, :p] @ inv + (coef_r[sl, p:] @ inv) * z + D[sl].reshape(-1, p, 1)
        out[sl] = g.reshape(out[sl].shape)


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
    (``notes/findings.md``, "Sampling Bodes fast").  Discrete time uses the same
    blocks at ``z = e^{jω dt}`` (complex arithmetic).  Other structures use
    batched :func:`numpy.linalg.solve` in bounded chunks.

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
    corners = np.array(list(itertools.product((-1.0, 1.0), repeat=k))).reshape(-1, k)
    return [uss._make(S) for S in uss.matrices(corners)]


def _frequency_response(uss, omega, n: int | None = None, delta=None, seed=0) -> np.ndarray:
    """Frequency responses of many samples at once, shape (N, ny, nu, L).

    Vectorised over samples and frequencies by
    :func:`batch_frequency_response`: closed-form
    2×2 resolvents of the modal blocks in real arithmetic, ``matmul`` in chunks
    of 16 samples (batched :func:`numpy.linalg.solve` for other structures).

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
    n = uss.shape[0]
    pattern = (uss._S0[:n, :n] != 0) | np.any(uss.basis[:, :n, :n] != 0, axis=0)
    return batch_frequency_response(uss.matrices(delta), n, omega, uss.dt, pattern)
