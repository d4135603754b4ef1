"""Robust H2 analysis: point values against control, bound never below samples."""

import concurrent.futures as cf
import warnings

import control
import numpy as np
import pytest
import scipy.integrate as si

import ctrl_uncertain as cu
from ctrl_uncertain.reduction.h2 import h2_norm
from ctrl_uncertain.robust import (
    closed_loop,
    closed_loop_h2,
    guaranteed_h2_bound,
    nominal_h2syn,
    robust_h2_analysis,
    track_following_problem,
)
from ctrl_uncertain.uncertainty import UncertainStateSpace


def _small_problem():
    """Lightly damped mode + integrator-like plant with 2 uncertain parameters."""
    A = np.array([[0.0, 1.0, 0.0], [-9.0, -0.6, 0.0], [0.0, 0.0, -0.5]])
    B1 = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    B2 = np.array([[0.0], [1.0], [0.5]])
    C1 = np.array([[1.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    C2 = np.array([[1.0, 0.0, 1.0]])
    D = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.3], [0.0, 0.2, 0.0]])
    P = control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]), D)
    S1 = np.zeros((6, 6))
    S1[1, 0] = -1.5  # ωn² ± 1.5
    S2 = np.zeros((6, 6))
    S2[1, 5], S2[2, 5] = 0.2, 0.1  # control gains
    return UncertainStateSpace(P, [S1, S2]), 1, 1


def _freq_h2(sys):
    """H2 norm by the frequency-domain integral (1/π) ∫₀^∞ ‖G(jω)‖_F² dω."""

    def f(w):
        return float(np.sum(np.abs(sys(1j * w)) ** 2))

    val = sum(si.quad(f, a, b, limit=400)[0] for a, b in [(0, 2), (2, 5), (5, 50), (50, np.inf)])
    return np.sqrt(val / np.pi)


def test_point_values_agree_with_independent_control_closed_loops():
    P, nm, nc = _small_problem()
    K = nominal_h2syn(P, nm, nc)
    res = robust_h2_analysis(P, K, n_samples=5, seed=3, bound=False)
    for delta, h in [
        (np.zeros(2), res.nominal),
        *zip(res.sample_deltas, res.sample_h2, strict=True),
    ]:
        cl = P(delta).lft(K)  # python-control's own LFT
        ref = _freq_h2(cl)
        assert h == pytest.approx(ref, rel=1e-6)
    for delta, h in zip(res.vertex_deltas, res.vertex_h2, strict=True):
        # F_l(P, K) = P11 + P12 K (I - P22 K)^-1 P21 through control's own algebra
        Pd = P(delta)
        P11, P12 = Pd[0:2, 0:2], Pd[0:2, 2:3]
        P21, P22 = Pd[2:3, 0:2], Pd[2:3, 2:3]
        cl = P11 + P12 * control.feedback(K, P22, sign=1) * P21
        cl = control.ss(cl.A, cl.B, cl.C, 0 * cl.D)
        assert h == pytest.approx(h2_norm(cl), rel=1e-7)


def test_hdd_point_values_agree_with_h2_norm():
    _, truth = cu.datasets.dual_stage_hdd(n_plants=6, seed=0)
    uss = cu.UncertainStateSpace.from_models(
        [p.statespace(listed_only=True) for p in truth.plants], n_params=2
    )
    P, nm, nc = track_following_problem(uss)
    K = nominal_h2syn(P, nm, nc)
    res = robust_h2_analysis(P, K, n_samples=4, seed=1, bound=False)
    for delta, h in zip(res.sample_deltas, res.sample_h2, strict=True):
        if not np.isfinite(h):
            continue
        cl = P(delta).lft(K)
        assert h == pytest.approx(h2_norm(control.ss(cl.A, cl.B, cl.C, 0 * cl.D)), rel=1e-6)
    cl = P.nominal.lft(K)
    assert res.nominal == pytest.approx(h2_norm(control.ss(cl.A, cl.B, cl.C, 0 * cl.D)), rel=1e-6)


@pytest.mark.parametrize("method", ["pdlf", "vertex", "scaling"])
def test_bound_never_below_sampled_values(method):
    P, nm, nc = _small_problem()
    K = nominal_h2syn(P, nm, nc)
    res = robust_h2_analysis(P, K, n_samples=400, seed=0, method=method)
    assert res.certified and res.robustly_stable
    assert np.all(np.isfinite(res.vertex_h2))
    assert res.bound.bound >= res.worst - 1e-9
    assert res.bound.bound >= res.worst_vertex[0]
    # the certificate: A X + X Aᵀ + B Bᵀ ⪯ 0 at sampled points, in original units
    for delta in res.sample_deltas[:50]:
        S = res.closed_loop(delta)
        X = res.bound.lyapunov_matrix(delta)
        assert np.linalg.eigvalsh(X)[0] > 0
        L = S.A @ X + X @ S.A.T + S.B @ S.B.T
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] <= 1e-8 * np.abs(L).max()


def test_vertex_bound_is_tighter_than_scaling_bound():
    P, nm, nc = _small_problem()
    cl = closed_loop(P, nominal_h2syn(P, nm, nc))
    bv = guaranteed_h2_bound(cl, method="vertex")
    bs = guaranteed_h2_bound(cl, method="scaling")
    h, _ = closed_loop_h2(cl, np.array([[1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]]))
    assert h.max() <= bv.bound <= bs.bound * (1 + 1e-6)
    # nominal certain loop: the bound is the H2 norm itself
    cl0 = UncertainStateSpace(cl.nominal, [])
    b0 = guaranteed_h2_bound(cl0)
    h0, _ = closed_loop_h2(cl0, np.zeros((1, 0)))
    assert b0.bound == pytest.approx(h0[0], rel=1e-3)


@pytest.mark.parametrize("grow", [1.0, 3.0])
def test_parameter_dependent_certificate_is_tighter_and_reaches_further(grow):
    """Common X fails on a 3x box that the affine parameter-dependent X certifies."""
    P, nm, nc = _small_problem()
    cl1 = closed_loop(P, nominal_h2syn(P, nm, nc))
    cl = UncertainStateSpace(cl1.nominal, [grow * b for b in cl1.basis])
    h, _ = closed_loop_h2(cl, np.random.default_rng(1).uniform(-1, 1, (3000, 2)))
    hv, _ = closed_loop_h2(cl, np.array([[1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]]))
    worst = max(h.max(), hv.max())
    bp = guaranteed_h2_bound(cl, method="pdlf")
    assert bp.certified and bp.X.shape == (3, 3 + 3, 3 + 3)
    assert worst <= bp.bound <= 1.03 * worst  # within 3 % of the worst point found
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        bv = guaranteed_h2_bound(cl, method="vertex")
    if grow == 1.0:
        assert bv.certified and bp.bound < bv.bound  # pdlf includes the common-X test
    else:
        assert not bv.certified and bv.bound == np.inf
    # the certificate holds off the vertices: (P1) holds with X(δ) at random points
    for delta in np.random.default_rng(2).uniform(-1, 1, (30, 2)):
        S, X = cl(delta), bp.lyapunov_matrix(delta)
        L = S.A @ X + X @ S.A.T + S.B @ S.B.T
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] <= 1e-9 * np.abs(L).max()
        assert np.trace(S.C @ X @ S.C.T) <= bp.bound**2 * (1 + 1e-9)


def test_unstable_points_skip_the_sdp_and_errors():
    P, nm, nc = _small_problem()
    K = nominal_h2syn(P, nm, nc)
    big = UncertainStateSpace(P.nominal, [60 * P.basis[0], P.basis[1]])  # ωn² may go negative
    res = robust_h2_analysis(big, K, n_samples=50)
    assert not res.robustly_stable
    assert not res.bound.certified and res.bound.bound == np.inf
    assert np.any(~np.isfinite(res.vertex_h2))
    with pytest.raises(ValueError, match="K"):
        robust_h2_analysis(P, control.ss([], [], [], [[1.0]]))  # feedthrough
    with pytest.raises(ValueError, match="method"):
        guaranteed_h2_bound(closed_loop(P, K), method="nope")


def test_bernstein_bound_is_rigorous_and_tight_on_random_cubics():
    from ctrl_uncertain.robust._bound_sdp import cubic_box_max

    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(*[np.linspace(-1, 1, 401)] * 2), axis=-1).reshape(-1, 2)
    for _ in range(6):
        c = rng.normal(size=(4, 4))

        def f(x, c=c):
            pw = [np.stack([x[:, i] ** p for p in range(4)], axis=1) for i in range(2)]
            return np.einsum("ij,ni,nj->n", c, pw[0], pw[1])

        ub = cubic_box_max(f, 2)
        assert f(grid).max() <= ub <= f(grid).max() + 1e-4 * abs(f(grid).max()) + 1e-3


def test_certificate_errors():
    P, nm, nc = _small_problem()
    cl = closed_loop(P, nominal_h2syn(P, nm, nc))
    with pytest.raises(ValueError, match="rank"):
        guaranteed_h2_bound(cl, method="pdlf", rank=0)
    b = guaranteed_h2_bound(cl, method="pdlf", rank=2)  # X(δ) varies in 2 directions only
    assert b.certified and b.bound >= guaranteed_h2_bound(cl, method="pdlf").bound - 1e-9
    with pytest.raises(ValueError, match="delta"):
        b.lyapunov_matrix([0.0])


def test_piecewise_certificate_covers_a_box_a_single_common_x_cannot():
    P, nm, nc = _small_problem()
    cl1 = closed_loop(P, nominal_h2syn(P, nm, nc))
    cl = UncertainStateSpace(cl1.nominal, [2.0 * b for b in cl1.basis])
    h, _ = closed_loop_h2(cl, np.random.default_rng(3).uniform(-1, 1, (2000, 2)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        assert not guaranteed_h2_bound(cl, method="vertex").certified
    b = guaranteed_h2_bound(cl, method="vertex", split=2)
    assert b.certified and len(b.pieces) == 4 and b.centres.shape == (4, 2)
    assert h.max() <= b.bound <= 1.5 * h.max()
    for delta in np.random.default_rng(4).uniform(-1, 1, (20, 2)):
        S, X = cl(delta), b.lyapunov_matrix(delta)  # the piece holding δ
        L = S.A @ X + X @ S.A.T + S.B @ S.B.T
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] <= 1e-9 * np.abs(L).max()
    with cf.ProcessPoolExecutor(2) as pool:  # sub-boxes in parallel: the same result
        bp = guaranteed_h2_bound(cl, method="vertex", split=2, executor=pool)
    assert bp.bound == b.bound
    with pytest.raises(ValueError, match="split"):
        guaranteed_h2_bound(cl, split=0)
    with pytest.raises(ValueError, match="delta"):
        b.lyapunov_matrix([0.0])


def test_discrete_time_bound_scalar_closed_form_and_sampled_loop():
    # x⁺ = (0.5 + 0.2 δ) x + w, z = x: ‖T‖₂² = 1 / (1 − a²), largest at a = 0.7
    cl = UncertainStateSpace(
        control.ss(0.5, 1.0, 1.0, 0.0, 0.1), [np.array([[0.2, 0.0], [0.0, 0.0]])]
    )
    b = guaranteed_h2_bound(cl)
    assert b.certified and b.method == "vertex"
    assert b.bound == pytest.approx(1 / np.sqrt(1 - 0.49), rel=1e-4)
    with pytest.raises(ValueError, match="method"):
        guaranteed_h2_bound(cl, method="pdlf")
    # a sampled loop: ZOH of the small continuous closed loop, affine in δ
    P, nm, nc = _small_problem()
    ccl = closed_loop(P, nominal_h2syn(P, nm, nc))
    dcl = cu.c2d_uncertain(ccl, 0.05)
    h, _ = closed_loop_h2(dcl, np.random.default_rng(5).uniform(-1, 1, (1000, 2)))
    bd = guaranteed_h2_bound(dcl)
    assert bd.certified and h.max() <= bd.bound <= 1.2 * h.max()
    X = bd.lyapunov_matrix([0.0, 0.0])
    for delta in np.random.default_rng(6).uniform(-1, 1, (20, 2)):
        S = dcl(delta)
        L = S.A @ X @ S.A.T - X + S.B @ S.B.T  # Stein inequality, original units
        assert np.linalg.eigvalsh(0.5 * (L + L.T))[-1] <= 1e-9 * np.abs(X).max()
