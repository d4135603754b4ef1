"""H2 machinery at HDD scale, checked against independent frequency-domain integrals."""

import control
import numpy as np
import pytest
import scipy.integrate as si
import scipy.linalg as sla

from ctrl_uncertain.linalg import balance_states, time_scale
from ctrl_uncertain.reduction.h2 import (
    controllability_gramian,
    h2_norm,
    marginal_split,
    observability_gramian,
)

# HDD-scale modes: wn (rad/s), zeta, modal constants for (vcm, pzt)
WN = np.array([3.3e4, 5.6e4, 9.4e4, 1.45e5, 1.0e4, 1.6e5])
ZETA = np.array([0.02, 0.015, 0.03, 0.01, 0.005, 0.04])
RES = np.array([[-4e8, 0.0], [6e8, 2e9], [-1.5e9, -5e9], [2e9, 8e9], [1e7, 0.0], [0.0, 1e10]])


def modal_model(wn, zeta, res, rigid=None):
    """Canonical modal realization; ``rigid`` = modal constants of b0/s² (or None)."""
    blocks = [(0.0, 0.0, rigid)] if rigid is not None else []
    blocks += list(zip(wn, zeta, res, strict=True))
    n, nu = 2 * len(blocks), len(res[0])
    a, b, c = np.zeros((n, n)), np.zeros((n, nu)), np.zeros((1, n))
    for k, (w, z, r) in enumerate(blocks):
        i = 2 * k
        a[i : i + 2, i : i + 2] = [[0, 1], [-(w**2), -2 * z * w]]
        b[i + 1] = r
        c[0, i] = 1.0
    return control.ss(a, b, c, np.zeros((1, nu)))


def modal_response(w, wn, zeta, res):
    """Independent evaluation of sum_k R_k / (s² + 2ζωn s + ωn²) at s = jw, (1, nu, L)."""
    s = 1j * np.asarray(w)
    den = s[None, :] ** 2 + 2 * (zeta * wn)[:, None] * s[None, :] + (wn**2)[:, None]
    return np.einsum("kj,kl->jl", res, 1.0 / den)[None]


def h2sq_integral(fun, peaks):
    """(1/π) ∫_0^∞ fun(ω) dω, adaptive quadrature split at the resonance peaks."""
    edges = np.concatenate([[0.0], np.sort(peaks), [10 * np.max(peaks)]])
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        total += si.quad(fun, lo, hi, limit=400, epsrel=1e-10, epsabs=0)[0]
    total += si.quad(lambda t: fun(1.0 / t) / t**2, 0.0, 1.0 / edges[-1], limit=200)[0]
    return total / np.pi


def test_h2_norm_matches_frequency_integral_hdd_scale():
    g = modal_model(WN, ZETA, RES)

    def fun(w):
        return float(np.sum(np.abs(modal_response([w], WN, ZETA, RES)) ** 2))

    ref = np.sqrt(h2sq_integral(fun, WN))
    val = h2_norm(g)
    assert val == pytest.approx(ref, rel=1e-6)  # measured: 1e-9


def test_gramians_match_integral_and_lyapunov():
    g = modal_model(WN, ZETA, RES)
    q = observability_gramian(g)
    p = controllability_gramian(g)
    ref = h2_norm(g) ** 2
    # tr(Bᵀ Q B) = tr(C P Cᵀ) = ‖G‖² (eq. 29)
    assert np.trace(g.B.T @ q @ g.B) == pytest.approx(ref, rel=1e-8)
    assert np.trace(g.C @ p @ g.C.T) == pytest.approx(ref, rel=1e-8)
    # the gramian of each channel, against its own integral
    for j in range(2):

        def fun(w, j=j):
            return float(np.abs(modal_response([w], WN, ZETA, RES)[0, j, 0]) ** 2)

        bj = g.B[:, j]
        assert bj @ q @ bj == pytest.approx(h2sq_integral(fun, WN), rel=1e-6)
    # Lyapunov residuals, relative to the size of the terms, in balanced coordinates
    d = balance_states(g.A / time_scale(g.A))
    qb = q * np.outer(d, d)
    ab = g.A / d[:, None] * d[None, :]
    cb = g.C * d[None, :]
    resid = ab.T @ qb + qb @ ab + cb.T @ cb
    assert np.max(np.abs(resid)) <= 1e-9 * np.max(np.abs(ab.T @ qb))
    assert np.min(np.linalg.eigvalsh(qb)) > -1e-12 * np.max(np.abs(qb))


def test_h2_norm_invariant_under_similarity():
    g = modal_model(WN, ZETA, RES)
    rng = np.random.default_rng(3)
    sc = np.ones(g.nstates)
    sc[1::2] = WN
    t = np.diag(sc) @ (np.eye(g.nstates) + 0.2 * rng.standard_normal((g.nstates,) * 2))
    ti = np.linalg.inv(t)
    g2 = control.ss(ti @ g.A @ t, ti @ g.B, g.C @ t, g.D)
    assert h2_norm(g2) == pytest.approx(h2_norm(g), rel=1e-7)


def test_h2_norm_simple_exact():
    # ‖1/(s+a)‖² = 1/(2a); ‖ωn²/(s²+2ζωn s+ωn²)‖² = ωn/(4ζ)
    assert h2_norm(control.ss(control.tf([1], [1, 3.0]))) == pytest.approx(np.sqrt(1 / 6))
    wn, z = 1.2e5, 0.005
    g = control.ss(control.tf([wn**2], [1, 2 * z * wn, wn**2]))
    assert h2_norm(g) == pytest.approx(np.sqrt(wn / (4 * z)), rel=1e-9)


def test_h2_norm_rejects_bad_input():
    with pytest.raises(ValueError, match="not asymptotically stable"):
        h2_norm(modal_model(WN[:2], ZETA[:2], RES[:2], rigid=[2e9, 0.0]))
    with pytest.raises(ValueError, match="feedthrough"):
        h2_norm(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.5]]))
    with pytest.raises(ValueError, match="non-finite"):
        h2_norm(control.ss([[np.nan]], [[1.0]], [[1.0]], [[0.0]]))
    with pytest.raises(ValueError, match="not asymptotically stable"):
        observability_gramian(control.ss([[1.0]], [[1.0]], [[1.0]], [[0.0]]))


def test_marginal_split_decoupled_and_coupled():
    g = modal_model(WN[:3], ZETA[:3], RES[:3], rigid=[2e9, 0.0])
    s = marginal_split(g.A)
    assert s.permutation and s.n_marginal == 2
    marg, stab = s.parts(g)
    assert np.array_equal(marg.A, [[0, 1], [0, 0]])
    assert np.array_equal(marg.B, [[0, 0], [2e9, 0]])
    # coupled realization: random similarity; parts must reproduce both transfer functions
    rng = np.random.default_rng(0)
    sc = np.ones(g.nstates)
    sc[1::2] = np.concatenate([[1e4], WN[:3]])
    t = np.diag(sc) @ (np.eye(g.nstates) + 0.3 * rng.standard_normal((g.nstates,) * 2))
    ti = np.linalg.inv(t)
    g2 = control.ss(ti @ g.A @ t, ti @ g.B, g.C @ t, g.D)
    s2 = marginal_split(g2.A)
    assert not s2.permutation and s2.n_marginal == 2
    m2, st2 = s2.parts(g2)
    a2 = s2.tinv @ g2.A @ s2.t
    assert np.max(np.abs(a2[:2, 2:])) < 1e-9 * np.max(np.abs(a2))
    w = np.geomspace(1e3, 1e6, 200)
    rigid = 2e9 / (1j * w) ** 2
    assert np.max(np.abs(m2(1j * w)[0, 0] - rigid) / np.abs(rigid)) < 1e-7
    flex = modal_response(w, WN[:3], ZETA[:3], RES[:3])
    err = np.abs(st2(1j * w) - flex) / np.max(np.abs(flex), axis=-1, keepdims=True)
    assert np.max(err) < 1e-7
    assert np.max(sla.eigvals(st2.A).real) < 0
