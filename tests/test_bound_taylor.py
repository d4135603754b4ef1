"""Piecewise Taylor certificates: rigorous over the box, tight, and verified independently."""

import warnings

import control
import numpy as np
import pytest
import scipy.linalg as sla

from ctrl_uncertain.robust import guaranteed_h2_bound
from ctrl_uncertain.robust._bound_taylor import (
    build_cell,
    local_stacks,
    residual_majorant,
    verify_cell,
)
from ctrl_uncertain.uncertainty import UncertainStateSpace


def _h2(A, B, C) -> float:
    """H2 norm by scipy's Lyapunov solver on the raw matrices (inf if unstable)."""
    if np.max(np.linalg.eigvals(A).real) >= 0:
        return np.inf
    P = sla.solve_continuous_lyapunov(A, -B @ B.T)
    return float(np.sqrt(np.trace(C @ P @ C.T)))


def _dense(cl, k, n_random=3000, grid=9, seed=0):
    """Brute-force maximum over vertices, a tensor grid and random points of the box."""
    axes = np.linspace(-1.0, 1.0, grid)
    pts = np.stack(np.meshgrid(*[axes] * k, indexing="ij"), axis=-1).reshape(-1, k)
    pts = np.vstack([pts, np.random.default_rng(seed).uniform(-1, 1, (n_random, k))])
    return max(_h2(s.A, s.B, s.C) for s in map(cl, pts))


def _random_loop(seed, n_modes=3, k=2):
    """Lightly damped modes mixed by a random similarity, uncertain in A, B and C.

    The perturbation size is halved until every point of a 9^k grid is stable with
    a margin of half the smallest decay rate.
    """
    rng = np.random.default_rng(seed)
    w = rng.uniform(1.0, 5.0, n_modes)
    zeta = rng.uniform(0.02, 0.2, n_modes)
    A0 = sla.block_diag(
        *[np.array([[-z * x, x], [-x, -z * x]]) for x, z in zip(w, zeta, strict=True)]
    )
    n = 2 * n_modes
    T = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    A0 = np.linalg.solve(T, A0 @ T)
    B0, C0 = rng.standard_normal((n, 2)), rng.standard_normal((2, n))
    decay = np.min(zeta * w)
    gamma = 2.0 * decay
    for _ in range(30):
        basis = []
        for _ in range(k):
            S = np.zeros((n + 2, n + 2))
            u, v = rng.standard_normal((n, 1)), rng.standard_normal((1, n))
            S[:n, :n] = gamma * (u @ v) / np.linalg.norm(u @ v, 2)
            S[:n, n:] = 0.1 * rng.standard_normal((n, 2))
            S[n:, :n] = 0.1 * rng.standard_normal((2, n))
            basis.append(S)
        cl = UncertainStateSpace(control.ss(A0, B0, C0, np.zeros((2, 2))), basis)
        axes = np.linspace(-1, 1, 9)
        pts = np.stack(np.meshgrid(*[axes] * k, indexing="ij"), axis=-1).reshape(-1, k)
        if max(np.max(np.linalg.eigvals(cl(p).A).real) for p in pts) < -0.5 * decay:
            return cl
        gamma *= 0.5
    raise RuntimeError("no robustly stable perturbation found")


@pytest.mark.parametrize("seed", range(6))
def test_bound_never_below_dense_sampling_and_tight(seed):
    k = 2 + seed % 2
    cl = _random_loop(seed, n_modes=2 + seed % 3, k=k)
    worst = _dense(cl, k, n_random=1500, grid=7 if k == 3 else 15, seed=seed)
    b = guaranteed_h2_bound(cl, method="taylor", rtol=1e-3)
    assert b.certified and b.method == "taylor"
    assert b.bound >= worst
    # converged: within rtol of the largest norm met, which is at most the true maximum
    assert b.status.startswith("converged")
    assert b.bound <= (1 + 1e-3) * worst * (1 + 2e-3)  # the dense max misses a little
    # the certificate, in the loop's own units, holds at random points of the box
    for delta in np.random.default_rng(seed + 100).uniform(-1, 1, (40, k)):
        S, X = cl(delta), b.lyapunov_matrix(delta)
        assert np.linalg.eigvalsh(X)[0] > 0
        L = S.A @ X + X @ S.A.T + S.B @ S.B.T
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] < 0
        assert np.trace(S.C @ X @ S.C.T) <= b.bound**2 * (1 + 1e-12)


def test_auto_is_taylor_and_tighter_than_the_common_x_vertex_bound():
    cl = _random_loop(11, n_modes=3, k=2)
    b = guaranteed_h2_bound(cl)
    assert b.method == "taylor" and b.certified
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        bv = guaranteed_h2_bound(cl, method="vertex")
    assert not bv.certified or b.bound <= bv.bound
    # pieces cover the box: their sub-boxes' volumes add up to the box's
    assert np.prod(2 * b.half_widths, axis=1).sum() == pytest.approx(4.0)
    assert len(b.pieces) == len(b.centres) and b.pieces[0].X.shape == (3, 6, 6)


def test_majorant_dominates_the_residual_polynomial():
    """S of (V1) is above A(δ)X(δ) + X(δ)A(δ)ᵀ + B(δ)B(δ)ᵀ, computed directly, at random δ."""
    cl = _random_loop(3, n_modes=3, k=3)
    n, k = 6, 3
    As = np.concatenate([cl.nominal.A[None], cl.basis[:, :n, :n]])
    Bs = np.concatenate([cl.nominal.B[None], cl.basis[:, :n, n:]])
    Cs = np.concatenate([cl.nominal.C[None], cl.basis[:, n:, :n]])
    rng = np.random.default_rng(0)
    A, B, C = local_stacks(As, Bs, Cs, np.array([0.2, -0.1, 0.3]), np.array([0.3, 0.2, 0.4]))
    X = rng.standard_normal((k + 1, n, n))
    X = X + X.transpose(0, 2, 1) + np.array([8 * np.eye(n)] + [np.zeros((n, n))] * k)
    # the Taylor expansion of the gramian (scipy): zero linear residual, so only the
    # second-order part of S can dominate the quadratic terms
    P0 = sla.solve_continuous_lyapunov(A[0], -B[0] @ B[0].T)
    Pi = [
        sla.solve_continuous_lyapunov(
            A[0], -(A[i] @ P0 + P0 @ A[i].T + B[i] @ B[0].T + B[0] @ B[i].T)
        )
        for i in range(1, k + 1)
    ]
    taylor = np.array([P0, *Pi])
    deltas = np.vstack([rng.uniform(-1, 1, (200, k)), rng.choice([-1.0, 1.0], (20, k))])
    for Xs in (X, 0.5 * (taylor + taylor.transpose(0, 2, 1))):
        S = residual_majorant(A, B, Xs)[0]
        for d in deltas:
            Ad = A[0] + np.tensordot(d, A[1:], 1)
            Bd = B[0] + np.tensordot(d, B[1:], 1)
            Xd = Xs[0] + np.tensordot(d, Xs[1:], 1)
            R = Ad @ Xd + Xd @ Ad.T + Bd @ Bd.T
            assert np.linalg.eigvalsh(S - R)[0] >= -1e-10 * np.abs(S).max()


def test_verification_rejects_a_certificate_that_is_too_small():
    cl = _random_loop(4, n_modes=2, k=2)
    n = 4
    As = np.concatenate([cl.nominal.A[None], cl.basis[:, :n, :n]])
    Bs = np.concatenate([cl.nominal.B[None], cl.basis[:, :n, n:]])
    Cs = np.concatenate([cl.nominal.C[None], cl.basis[:, n:, :n]])
    A, B, C = local_stacks(As, Bs, Cs, np.zeros(2), np.full(2, 0.05))
    X, h2c, _ = build_cell(A, B, C)
    b2 = verify_cell(A, B, C, X)
    assert X is not None and b2 is not None
    assert h2c == pytest.approx(_h2(cl.nominal.A, cl.nominal.B, cl.nominal.C) ** 2, rel=1e-9)
    assert b2 >= h2c
    assert verify_cell(A, B, C, 0.9 * X) is None  # below the gramian somewhere: (V1) fails
    bad = X.copy()
    bad[0] = X[0] - 2 * np.linalg.eigvalsh(X[0])[-1] * np.eye(n)  # indefinite X₀
    assert verify_cell(A, B, C, bad) is None


def test_certain_loop_unstable_box_and_errors():
    cl = _random_loop(5, n_modes=2, k=2)
    h0 = _h2(cl.nominal.A, cl.nominal.B, cl.nominal.C)
    b0 = guaranteed_h2_bound(UncertainStateSpace(cl.nominal, []), method="taylor")
    assert b0.certified and b0.bound == pytest.approx(h0, rel=1e-6) and b0.bound >= h0
    big = UncertainStateSpace(cl.nominal, [40 * s for s in cl.basis])
    with pytest.warns(UserWarning, match="unstable"):
        bb = guaranteed_h2_bound(big, method="taylor")
    assert not bb.certified and bb.bound == np.inf
    with pytest.raises(ValueError, match="rtol"):
        guaranteed_h2_bound(cl, rtol=0.0)
    with pytest.raises(ValueError, match="max_cells"):
        guaranteed_h2_bound(cl, max_cells=0)
    many = UncertainStateSpace(cl.nominal, [0.01 * cl.basis[0]] * 9)
    with pytest.raises(ValueError, match="at most 8"):
        guaranteed_h2_bound(many, method="taylor")
    d = UncertainStateSpace(control.ss(0.5, 1.0, 1.0, 0.0, 0.1), [np.zeros((2, 2))])
    with pytest.raises(ValueError, match="discrete"):
        guaranteed_h2_bound(d, method="taylor")
    fed = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.5), [np.zeros((2, 2))])
    with pytest.raises(ValueError, match="feedthrough"):
        guaranteed_h2_bound(fed)


def test_cell_budget_keeps_a_rigorous_bound():
    cl = _random_loop(2, n_modes=3, k=2)
    worst = _dense(cl, 2, n_random=1000, grid=11)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        b = guaranteed_h2_bound(cl, method="taylor", rtol=1e-9, max_cells=6)
    assert not b.certified or b.bound >= worst
    if b.certified:
        assert b.status.startswith("max_cells")


@pytest.mark.slow
def test_hdd_robust_loop_whole_box_bound_within_one_percent_of_dense_sampling():
    """The 38-state HDD loop of benchmarks/robust_h2.py (k = 3), whole box."""
    import ctrl_uncertain as cu
    from ctrl_uncertain.robust import closed_loop_h2, robust_h2syn, track_following_problem

    batch, _ = cu.datasets.dual_stage_hdd(n_plants=15, seed=0)
    fit = cu.fit_modal(batch, cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE))
    uss = cu.UncertainStateSpace.from_models(fit.statespaces(), n_params=3)
    P, nm, nc = track_following_problem(uss)
    res = robust_h2syn(P, nm, nc, max_iter=30, n_samples=100, analysis_samples=200, bound=False)
    cl = res.analysis.closed_loop
    b = guaranteed_h2_bound(cl)
    assert b.method == "taylor" and b.certified
    axes = np.linspace(-1.0, 1.0, 13)
    pts = np.stack(np.meshgrid(axes, axes, axes, indexing="ij"), axis=-1).reshape(-1, 3)
    pts = np.vstack([pts, np.random.default_rng(0).uniform(-1, 1, (3000, 3))])
    h, _ = closed_loop_h2(cl, pts)
    assert np.all(np.isfinite(h))
    assert h.max() <= b.bound <= 1.01 * h.max()
    for delta in pts[np.random.default_rng(1).choice(len(pts), 30, replace=False)]:
        S, X = cl(delta), b.lyapunov_matrix(delta)
        L = S.A @ X + X @ S.A.T + S.B @ S.B.T
        # raw HDD units (entries up to 1e10): rounding of the product, not of the certificate
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] <= 1e-12 * np.abs(L).max()
        assert np.trace(S.C @ X @ S.C.T) <= b.bound**2 * (1 + 1e-12)
