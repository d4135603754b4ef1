"""Robust H2 at the sample rate: discrete norms, DARE controller, sampled problem, Tustin."""

import itertools
import warnings

import control
import numpy as np
import pytest
import scipy.linalg as sla

from ctrl_uncertain.reduction.h2 import h2_norm
from ctrl_uncertain.robust import (
    TrackFollowingWeights,
    closed_loop,
    closed_loop_h2,
    closed_loop_points,
    nominal_h2syn,
    points_h2,
    robust_h2_analysis,
    robust_h2syn,
    sampled_h2_analysis,
    sampled_problem,
    series,
    track_following_problem,
)
from ctrl_uncertain.robust._scenarios import _schur
from ctrl_uncertain.robust._stein import _spectral_radius, _stein_pair
from ctrl_uncertain.robust.discrete import _dare_controller, _DiscreteScenarios
from ctrl_uncertain.uncertainty import UncertainStateSpace, c2d_delay, c2d_uncertain


def _dual_stage(scale=1e7):
    """Rigid body (VCM) and a 1.5 kHz resonance on both inputs; ±10 % on ωn², PZT gain."""
    wn, z = 2 * np.pi * 1500.0, 0.02
    A = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, -(wn**2), -2 * z * wn]])
    B = np.array([[0, 0], [1, 0], [0, 0], [0.3, 4]]) * scale
    g = control.ss(A, B, [[1.0, 0, 1, 0]], [[0.0, 0.0]], inputs=["vcm", "pzt"], outputs=["y"])
    ranges = {("A", 3, 2): (-1.1 * wn**2, -0.9 * wn**2), ("B", 3, 1): (3.4 * scale, 4.6 * scale)}
    return UncertainStateSpace.from_ranges(g, ranges)


def _toy_discrete(dt=0.1):
    """Lightly damped discrete plant: z = [C1 x; 0.5 u], y = C2 x + 0.3 v, w = [w_x, v]."""
    A = np.array([[1.2, 0.3], [-0.4, 0.7]])
    B = np.array([[0.5, 0.0, 0.0], [1.0, 0.0, 1.0]])
    C = np.array([[1.0, 0.5], [0.0, 0.0], [1.0, 0.0]])
    D = np.array([[0, 0, 0], [0, 0, 0.5], [0, 0.3, 0]])
    return control.ss(A, B, C, D, dt)


def _impulse_h2(Ssys, n, N=4000):
    A, B, C, D = Ssys[:n, :n], Ssys[:n, n:], Ssys[n:, :n], Ssys[n:, n:]
    tot, Ak = float(np.sum(D**2)), np.eye(n)
    for _ in range(N):
        tot += float(np.sum((C @ Ak @ B) ** 2))
        Ak = A @ Ak
    return np.sqrt(tot)


def test_discrete_point_norms_against_impulse_responses():
    g = control.ss([[0.5, 0.2], [-0.3, 0.8]], [[1.0], [0.5]], [[1.0, -1.0]], [[0.4]], 0.01)
    S1 = np.zeros((3, 3))
    S1[1, 1] = 0.1
    cl = UncertainStateSpace(g, [S1])
    deltas = np.array([[0.0], [1.0], [-1.0], [2.5]])
    h, a = closed_loop_h2(cl, deltas)
    for d, hv, av in zip(deltas, h, a, strict=True):
        S = cl.matrices(d[None])[0]
        rho = np.max(np.abs(np.linalg.eigvals(S[:2, :2])))
        assert av == pytest.approx(np.log(rho) / 0.01)
        if rho < 1:
            assert hv == pytest.approx(_impulse_h2(S, 2), rel=1e-9)
            assert hv == pytest.approx(h2_norm(cl(d, allow_outside=True)), rel=1e-9)
        else:
            assert hv == np.inf
    h2, _ = points_h2(cl.matrices(deltas), 2, 0.01)
    np.testing.assert_array_equal(h2, h)


def test_discrete_track_following_channels():
    u = _dual_stage()
    Ts, tau = 1e-4, 5e-5
    w = TrackFollowingWeights()
    ud = c2d_uncertain(u, Ts, tau)
    P, nm, nc = track_following_problem(ud, w)
    assert P.dt == Ts and (nm, nc) == (1, 2)
    wr, wf = 2 * np.pi * w.runout_corner_hz, 2 * np.pi * w.windage_corner_hz
    Wr = control.c2d(control.tf([w.runout_gain * wr**2], [1, np.sqrt(2) * wr, wr**2]), Ts)
    Wf = control.c2d(control.tf([w.windage_gain * wf], [1, wf]), Ts)
    gd = c2d_delay(u.nominal, Ts, tau)
    root = np.sqrt(Ts)
    for om in (300.0, 5e3, 2.5e4):
        z = np.exp(1j * om * Ts)
        F, g = P.nominal(z), gd(z)
        np.testing.assert_allclose(F[-1, 3:], g[0], rtol=1e-9)
        np.testing.assert_allclose(F[-1, 0], Wr(z) / root, rtol=1e-9)
        np.testing.assert_allclose(F[-1, 1], g[0, 0] * Wf(z) / root, rtol=1e-9)
        np.testing.assert_allclose(F[-1, 2], w.noise / root)
        np.testing.assert_allclose(F[3, 4], w.stroke * g[0, 1], rtol=1e-9)
    D = np.concatenate([P.nominal.D[None], P.basis[:, P.shape[0] :, P.shape[0] :]])
    assert not np.any(D[:, :4, :3])  # D11 = 0
    with pytest.raises(ValueError, match="plant"):
        track_following_problem(control.ss(ud.nominal.A, ud.nominal.B, ud.nominal.C, 0, True))


def test_nominal_discrete_h2_controller_against_lqg_and_cost_formulas():
    P = _toy_discrete()
    n = 2
    K = nominal_h2syn(P, 1, 1)
    assert K.dt == P.dt and np.all(np.asarray(K.D) == 0)
    S = np.block([[P.A, P.B], [P.C, P.D]])
    cl = closed_loop_points(S[None], n, K, 1, 1)
    h, _ = points_h2(cl, 4, P.dt)
    # independent: python-control's dlqr and dlqe (predictor Kalman filter) -> LQG
    Klqr, _, _ = control.dlqr(P.A, P.B[:, 2:], np.outer([1.0, 0.5], [1.0, 0.5]), [[0.25]])
    L, _, _ = control.dlqe(P.A, P.B[:, :1], P.C[2:], [[1.0]], [[0.09]])
    A2, B2, C2 = P.A, P.B[:, 2:], P.C[2:]
    K_ref = control.ss(A2 - B2 @ Klqr - L @ C2, L, -Klqr, 0, P.dt)
    h_ref, _ = points_h2(closed_loop_points(S[None], n, K_ref, 1, 1), 4, P.dt)
    assert h[0] == pytest.approx(h_ref[0], rel=1e-9)
    assert h[0] ** 2 == pytest.approx(_dare_controller(S, n, 2, 2, False)[-1], rel=1e-9)
    # with feedthrough: the cost formula (JF), better than strictly proper
    Kf = nominal_h2syn(P, 1, 1, feedthrough=True)
    hf, _ = points_h2(closed_loop_points(S[None], n, Kf, 1, 1), 4, P.dt)
    assert hf[0] ** 2 == pytest.approx(_dare_controller(S, n, 2, 2, True)[-1], rel=1e-9)
    assert hf[0] < h[0]
    # optimality (a direct check): the exact gradient vanishes, perturbations cost more
    sc = _DiscreteScenarios(S[None], n, 2, 2)
    args = [np.asarray(Kf.A), np.asarray(Kf.B), np.asarray(Kf.C)]
    J, grads = sc.cost(*args, grad=True, Dk=np.asarray(Kf.D))
    scale = max(np.abs(g).max() for g in grads) / J[0]
    assert scale < 1e-6
    rng = np.random.default_rng(0)
    for _ in range(5):
        pert = [a + 1e-3 * rng.standard_normal(a.shape) for a in args]
        Jp, _ = sc.cost(
            *pert, grad=False, Dk=np.asarray(Kf.D) + 1e-3 * rng.standard_normal((1, 1))
        )
        assert Jp[0] > J[0]


@pytest.mark.parametrize("feedthrough", [False, True])
def test_discrete_gradient_matches_finite_differences(feedthrough):
    P = _toy_discrete()
    Sd = np.block([[P.A, P.B], [P.C, P.D]])
    if not feedthrough:
        Sd[-1, -1] = 0.2  # D22 != 0 enters A_K + B_K D22 C_K
    K = nominal_h2syn(control.ss(Sd[:2, :2], Sd[:2, 2:], Sd[2:, :2], Sd[2:, 2:], 0.1), 1, 1)
    sc = _DiscreteScenarios(Sd[None], 2, 2, 2)
    rng = np.random.default_rng(1)
    Ak, Bk, Ck = (np.asarray(m) + 0.05 * rng.standard_normal(np.shape(m)) for m in (K.A, K.B, K.C))
    Dk = np.array([[0.1]]) if feedthrough else None
    J, grads = sc.cost(Ak, Bk, Ck, grad=True, Dk=Dk)
    dirs = [rng.standard_normal(m.shape) for m in (Ak, Bk, Ck)]
    dD = rng.standard_normal((1, 1)) if feedthrough else None
    h = 1e-6

    def at(t):
        d = None if Dk is None else Dk + t * dD
        return sc.cost(*(m + t * e for m, e in zip((Ak, Bk, Ck), dirs, strict=True)), False, d)[0]

    fd = (at(h)[0] - at(-h)[0]) / (2 * h)
    an = sum(np.sum(g[0] * e) for g, e in zip(grads[:3], dirs, strict=True))
    if feedthrough:
        an += np.sum(grads[3][0] * dD)
    assert an == pytest.approx(fd, rel=1e-6)


def test_sampled_problem_is_the_problem_of_the_exactly_sampled_plant():
    u = _dual_stage()
    Ts, tau = 1e-4, 1.3e-4  # one sample and a fraction
    sp = sampled_problem(u, Ts, tau)
    deltas = np.array([[0.0, 0.0], [1.0, -1.0], [0.3, 0.8]])
    S = sp.matrices(deltas)
    for d, Sx in zip(deltas, S, strict=True):
        Pd, _, _ = track_following_problem(c2d_delay(u(d), Ts, tau))
        ref = np.block([[Pd.nominal.A, Pd.nominal.B], [Pd.nominal.C, Pd.nominal.D]])
        np.testing.assert_allclose(Sx, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    np.testing.assert_allclose(sp.plant_matrices([u(deltas[2])])[0], S[2], rtol=1e-12, atol=1e-3)
    # the affine model is first-order accurate
    err = np.abs(sp.P.matrices(deltas) - S).max(axis=(1, 2))
    assert err[0] < 1e-9 * np.abs(S[0]).max() and err[1] < 1e-2 * np.abs(S[1]).max()
    with pytest.raises(ValueError, match=r"models\[0\]"):
        sp.plant_matrices([control.c2d(u.nominal, Ts)])


def test_pointwise_analysis_agrees_with_the_affine_closed_loop():
    u = _dual_stage()
    sp = sampled_problem(u, 1e-4, 5e-5)
    for ft in (False, True):  # certain C2, D = 0: affine even with a feedthrough
        K = nominal_h2syn(sp.P, 1, 2, feedthrough=ft)
        an = robust_h2_analysis(sp.P, K, n_samples=20, seed=2, bound=False)
        assert an.closed_loop is not None
        S = closed_loop_points(sp.P.matrices(an.sample_deltas), sp.P.shape[0], K, 1, 2)
        h, a = points_h2(S, S.shape[1] - 4, 1e-4)
        np.testing.assert_allclose(h, an.sample_h2, rtol=1e-9)
        np.testing.assert_allclose(a, an.sample_abscissa, rtol=1e-9)
    # an uncertain plant feedthrough makes B2 D_K C2 quadratic: closed point by point
    sp2 = sampled_problem(_with_d(u), 1e-4, 5e-5)
    Kf = nominal_h2syn(sp2.P, 1, 2, feedthrough=True)
    anf = robust_h2_analysis(sp2.P, Kf, n_samples=20, seed=2, bound=True)
    assert anf.closed_loop is None and not anf.certified
    S = closed_loop_points(sp2.P.matrices(anf.vertex_deltas[:2]), sp2.P.shape[0], Kf, 1, 2)
    for Sv, hv in zip(S, anf.vertex_h2[:2], strict=True):
        assert hv == pytest.approx(_impulse_h2(Sv, S.shape[1] - 4, N=20000), rel=1e-6)


def test_discrete_design_beats_tustin_on_exactly_sampled_plants():
    """Issue 9 done-when: stabilises every sampled vertex and plant, worst H2 <= Tustin's."""
    u = _dual_stage()
    Ts, tau = 1e-4, 5e-5
    sp = sampled_problem(u, Ts, tau)
    plants = [u(d) for d in u.sample_delta(4, seed=3)]  # stand-ins for identified plants
    Pc, nm, nc = track_following_problem(u)
    kw = {"max_iter": 20, "n_samples": 30, "analysis_samples": 50, "bound": False, "seed": 0}
    cont = robust_h2syn(Pc, nm, nc, **kw)
    tustin = control.c2d(cont.K, Ts, method="tustin")
    disc = robust_h2syn(sp.P, nm, nc, feedthrough=True, scenarios=sp.matrices, **kw)
    at = sampled_h2_analysis(sp, tustin, n_samples=100, seed=5, models=plants)
    ad = sampled_h2_analysis(sp, disc.K, n_samples=100, seed=5, models=plants)
    assert ad.stable
    assert np.all(np.isfinite(ad.vertex_h2)) and np.all(np.isfinite(ad.model_h2))
    assert ad.worst_vertex <= at.worst_vertex
    assert ad.worst_sample <= at.worst_sample
    assert ad.worst_model <= at.worst_model
    assert ad.worst <= 0.97 * at.worst
    # the point values agree with python-control closing the loop on one sampled plant
    Pd, _, _ = track_following_problem(c2d_delay(plants[0], Ts, tau))
    cl = Pd.nominal.lft(disc.K)
    assert ad.model_h2[0] == pytest.approx(h2_norm(cl), rel=1e-8)


def test_time_base_errors():
    u = _dual_stage()
    sp = sampled_problem(u, 1e-4, 5e-5)
    Pc, nm, nc = track_following_problem(u)
    Kc = nominal_h2syn(Pc, nm, nc)
    Kd = nominal_h2syn(sp.P, nm, nc)
    with pytest.raises(ValueError, match="^K:"):
        closed_loop(sp.P, Kc)
    with pytest.raises(ValueError, match="^K:"):
        robust_h2_analysis(Pc, Kd, n_samples=0, bound=False)
    with pytest.raises(ValueError, match="^K:"):
        sampled_h2_analysis(sp, Kc)
    with pytest.raises(ValueError, match="^K:"):
        sampled_h2_analysis(sp, control.c2d(Kc, 2e-4, "tustin"))
    with pytest.raises(ValueError, match="^feedthrough:"):
        nominal_h2syn(Pc, nm, nc, feedthrough=True)
    with pytest.raises(ValueError, match="^feedthrough:"):  # D22 != 0 without a delay
        nominal_h2syn(track_following_problem(c2d_uncertain(_with_d(u), 1e-4))[0], nm, nc, True)
    with pytest.raises(ValueError, match="time bases"):
        series(sp.plant_d, control.ss(-1.0, 1.0, 1.0, 0.0))
    with pytest.raises(ValueError, match="^problem:"):
        sampled_h2_analysis(sp.P, Kd)
    with pytest.raises(ValueError, match="^scenarios:"):
        robust_h2syn(sp.P, nm, nc, scenarios=lambda d: np.zeros((1, 2, 2)), max_iter=1)


def _with_d(u):
    S1 = np.zeros(u.basis.shape[1:])
    S1[-1, -1] = 0.01  # an uncertain PZT feedthrough
    return UncertainStateSpace(u.nominal, [*u.basis, S1])


def test_discrete_robust_design_of_reduced_order_with_feedthrough():
    P = _toy_discrete()
    S1 = np.zeros((5, 5))
    S1[0, 0] = 0.05  # uncertain pole
    u = UncertainStateSpace(P, [S1])
    res = robust_h2syn(
        u,
        1,
        1,
        order=1,
        feedthrough=True,
        max_iter=15,
        n_samples=10,
        analysis_samples=20,
        bound=False,
    )
    assert res.K.nstates == 1 and res.K.dt == P.dt and np.any(np.asarray(res.K.D) != 0)
    assert res.analysis.robustly_stable
    assert res.worst_h2 <= res.analysis_nominal.worst * (1 + 1e-9)


def test_sampled_problem_keeps_its_disturbances_and_stroke_limit_in_exact_plants():
    """The exact sampled problems use the same disturbances and stroke limit as ``P``."""
    from ctrl_uncertain.robust import Disturbance, default_disturbances

    u = _dual_stage()
    Ts, tau = 1e-4, 5e-5
    rv = Disturbance("rv", "vcm", control.ss(control.tf([3e3], [1.0, 2e2])))
    dists = [*default_disturbances(), rv]
    sp = sampled_problem(u, Ts, tau, disturbances=dists, stroke_limit=2.0)
    d = np.array([[0.4, -0.7]])
    Pd, _, _ = track_following_problem(
        c2d_delay(u(d[0]), Ts, tau), disturbances=dists, stroke_limit=2.0
    )
    ref = np.block([[Pd.nominal.A, Pd.nominal.B], [Pd.nominal.C, Pd.nominal.D]])
    S = sp.matrices(d)[0]
    assert S.shape == ref.shape == (sp.P.shape[0] + 5, sp.P.shape[0] + 6)
    np.testing.assert_allclose(S, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    # the stroke output row is 3 / stroke_limit times the PZT stroke states
    np.testing.assert_allclose(sp.P.nominal.C[3], Pd.nominal.C[3], atol=1e-15)


def _dual_stage_two_modes(scale=1e7):
    """:func:`_dual_stage` plus an 8 kHz mode: at 12 kHz its controller poles have Re z < 0."""
    wn, z, w2, z2 = 2 * np.pi * 1500.0, 0.02, 2 * np.pi * 8000.0, 0.01
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[3, 2:4] = -(wn**2), -2 * z * wn
    A[5, 4:6] = -(w2**2), -2 * z2 * w2
    B = np.array([[0, 0], [1, 0], [0, 0], [0.3, 4], [0, 0], [0.5, 3]]) * scale
    C = [[1.0, 0, 1, 0, 1, 0]]
    g = control.ss(A, B, C, [[0.0, 0.0]], inputs=["vcm", "pzt"], outputs=["y"])
    ranges = {("A", 3, 2): (-1.1 * wn**2, -0.9 * wn**2), ("B", 3, 1): (3.4 * scale, 4.6 * scale)}
    return UncertainStateSpace.from_ranges(g, ranges)


def _discrete_hsv(K):
    """Hankel singular values from the discrete gramians (scipy, independent of slycot)."""
    import scipy.linalg as sla

    A, B, C = (np.asarray(m, float) for m in (K.A, K.B, K.C))
    Wc = sla.solve_discrete_lyapunov(A, B @ B.T)
    Wo = sla.solve_discrete_lyapunov(A.T, C.T @ C)
    return np.sort(np.sqrt(np.abs(np.linalg.eigvals(Wc @ Wo))))[::-1]


@pytest.mark.parametrize("feedthrough", [False, True])
def test_discrete_order_reduction_is_discrete_balanced_truncation(feedthrough):
    """``order=`` in discrete time: discrete balanced truncation of the nominal controller.

    Continuous-time reduction (``control.balred``) counts every controller pole with
    Re z > 0 as "unstable" and cannot go below their number (9 of 13 here).
    """
    u = _dual_stage_two_modes()
    Ts = 1 / 12000
    sp = sampled_problem(u, Ts, 0.0 if not feedthrough else 2e-5)
    nom = sp.P.nominal
    K0 = nominal_h2syn(sp.P, 1, 2, feedthrough=feedthrough)
    assert np.max(np.abs(K0.poles())) < 1  # a stable controller: all of it is balanced
    kw = {"max_iter": 0, "n_samples": 0, "max_stages": 1, "analysis_samples": 0, "progress": False}
    res = robust_h2syn(sp.P, 1, 2, order=6, feedthrough=feedthrough, bound=False, **kw)
    K = res.K
    assert K.nstates == 6 and K.dt == Ts
    assert np.max(np.abs(nom.lft(K).poles())) < 1
    h_full, h_red = h2_norm(nom.lft(K0)), h2_norm(nom.lft(K))
    assert h_red == pytest.approx(h_full, rel=1e-2)
    assert res.analysis.nominal == pytest.approx(h_red, rel=1e-8)
    # the discrete balanced-truncation error bound ‖K0 − K‖∞ ≤ 2 Σ_{i>r} σ_i on the circle
    hsv = _discrete_hsv(K0)
    w = np.linspace(0.0, np.pi / Ts, 4001)
    err = np.abs(K0(np.exp(1j * w * Ts)) - K(np.exp(1j * w * Ts)))
    assert np.max(err) <= 2 * np.sum(hsv[6:]) * (1 + 1e-6)
    assert np.max(err) >= 0.5 * hsv[6]  # and not far from the first discarded value


def test_robust_design_on_exact_scenarios_is_analysed_on_them():
    """``scenarios=``: the final analyses use the exact sampled plants, not the affine ``P``.

    With ±30 % on ωn² at T = 0.2 ms the affine model is unstable at every vertex for this
    design (worst H2 was inf) though every exactly sampled vertex is stable.
    """
    wn = 2 * np.pi * 1500.0
    u0 = _dual_stage()
    ranges = {("A", 3, 2): (-1.3 * wn**2, -0.7 * wn**2), ("B", 3, 1): (3.4e7, 4.6e7)}
    u = UncertainStateSpace.from_ranges(u0.nominal, ranges)
    Ts, tau = 2e-4, 1e-4
    sp = sampled_problem(u, Ts, tau)
    kw = {"max_iter": 10, "n_samples": 20, "analysis_samples": 20, "bound": True, "seed": 0}
    res = robust_h2syn(sp.P, 1, 2, feedthrough=True, scenarios=sp.matrices, progress=False, **kw)
    an = res.analysis
    assert np.isfinite(res.worst_h2) and an.robustly_stable and an.closed_loop is None
    assert an.bound.method == "skipped (exact scenarios)" and not an.certified
    # every value against python-control closing the loop on the exactly sampled plant
    for d, h in zip(
        [*an.vertex_deltas, *an.sample_deltas[:3]], [*an.vertex_h2, *an.sample_h2[:3]], strict=True
    ):
        Pd, _, _ = track_following_problem(c2d_delay(u(d), Ts, tau))
        assert h == pytest.approx(h2_norm(Pd.nominal.lft(res.K)), rel=1e-8)
    ex = sampled_h2_analysis(sp, res.K, n_samples=0)
    np.testing.assert_allclose(an.vertex_h2, ex.vertex_h2, rtol=1e-10)
    # the affine model alone calls the same design unstable: the case of the issue
    aff = robust_h2_analysis(sp.P, res.K, n_samples=0, bound=False)
    assert not np.all(np.isfinite(aff.vertex_h2))
    with pytest.raises(ValueError, match="^scenarios:"):
        robust_h2_analysis(sp.P, res.K, n_samples=0, bound=False, scenarios=1.0)


def _with_stiffness(wn_s=2 * np.pi * 400e3, gain=0.02, zeta=0.02):
    """:func:`_dual_stage` with a PZT feedthrough ``D`` and the stiff mode it stands for.

    Returns the design model (listed modes + ``D``) and the true, strictly proper plant
    (listed modes + a mode at ``wn_s`` of static gain ``D``).
    """
    u = _dual_stage()
    g = u.nominal
    D = np.array([[0.0, gain]])
    model = UncertainStateSpace(
        control.ss(g.A, g.B, g.C, D, inputs=["vcm", "pzt"], outputs=["y"]), list(u.basis)
    )
    stiff = control.ss(
        [[0.0, 1.0], [-(wn_s**2), -2 * zeta * wn_s]], [[0.0, 0.0], [0.0, gain * wn_s**2]],
        [[1.0, 0.0]], [[0.0, 0.0]],
    )  # fmt: skip
    true = control.parallel(control.ss(g.A, g.B, g.C, g.D), stiff)
    return model, true


def test_out_of_band_stiffness_is_sampled_one_sample_later_at_zero_delay():
    """D z⁻¹ at delay 0: the exact sampled true plant agrees; feedthrough designs work."""
    model, true = _with_stiffness()
    Ts = 1e-4
    sp = sampled_problem(model, Ts)  # delay 0: delayed feedthrough by default
    assert sp.delayed_feedthrough and np.all(sp.P.nominal.D[-1, -2:] == 0)
    # the model against the exactly sampled strictly proper plant (python-control ZOH)
    z = np.exp(1j * np.linspace(0.01, 0.99, 300) * np.pi)
    ref = control.c2d(true, Ts, "zoh")(z)
    late = c2d_delay(model.nominal, Ts, delayed_feedthrough=True)(z)
    now = c2d_delay(model.nominal, Ts)(z)
    err_late, err_now = np.max(np.abs(late - ref)), np.max(np.abs(now - ref))
    # what is left is the stiff mode's ringing after one sample, about e^{−ζ ωs T}
    assert err_now == pytest.approx(2 * 0.02, rel=0.05)  # |D (1 − z⁻¹)| near Nyquist
    assert err_late < 1.5 * np.exp(-0.02 * 2 * np.pi * 400e3 * Ts) * err_now
    # affine model, exact points and plant_matrices agree on the same state order
    d = np.array([[0.0, 0.0], [0.5, -0.5]])
    S = sp.matrices(d)
    np.testing.assert_allclose(sp.P.matrices(d[:1])[0], S[0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(sp.plant_matrices([model(d[1])])[0], S[1], rtol=1e-12, atol=1e-3)
    K = nominal_h2syn(sp.P, 1, 2, feedthrough=True)  # refused with an instantaneous D
    assert np.any(np.asarray(K.D) != 0)
    Pd, _, _ = track_following_problem(control.c2d(true, Ts, "zoh"))
    assert np.max(np.abs(Pd.nominal.lft(K).poles())) < 1  # stable on the true plant
    with pytest.raises(ValueError, match="^feedthrough:"):
        nominal_h2syn(sampled_problem(model, Ts, delayed_feedthrough=False).P, 1, 2, True)
    with pytest.raises(ValueError, match="^delayed_feedthrough:"):
        c2d_uncertain(model, Ts, delayed_feedthrough="yes")


def test_servo_design_at_the_servo_rate_by_default_tustin_on_request_warns():
    """5 kHz servo, 1.5 kHz resonance: Tustin of the continuous design is unstable there."""
    from ctrl_uncertain.data.measurement import Measurement
    from ctrl_uncertain.robust import servo_design

    u = _dual_stage()
    Ts = 2e-4
    kw = {"max_iter": 10, "n_samples": 20, "analysis_samples": 30, "bound": False}
    kw |= {"seed": 0, "progress": False}
    res = servo_design(u, Measurement(sample_time=Ts), **kw)  # the default route
    assert res.K.dt == Ts and res.analysis.robustly_stable
    with pytest.warns(UserWarning, match="unstable on the exactly sampled model"):
        tus = servo_design(u, Ts, route="tustin", **kw)
    assert tus.K.dt == Ts and not tus.analysis.robustly_stable
    # python-control on the exactly sampled plants at the vertices
    for d in itertools.product((-1.0, 1.0), repeat=2):
        Pd, _, _ = track_following_problem(c2d_delay(u(np.array(d)), Ts))
        assert np.max(np.abs(Pd.nominal.lft(res.K).poles())) < 1
    rho_t = [
        np.max(np.abs(track_following_problem(c2d_delay(u(np.array(d)), Ts))[0]
                      .nominal.lft(tus.K).poles()))
        for d in itertools.product((-1.0, 1.0), repeat=2)
    ]  # fmt: skip
    assert max(rho_t) > 1
    cont = servo_design(u, None, **kw)
    assert cont.K.dt == 0
    with pytest.raises(ValueError, match="^route:"):
        servo_design(u, None, route="tustin", **kw)
    with pytest.raises(ValueError, match="^route:"):
        servo_design(u, Ts, route="zoh", **kw)


def test_sampled_analysis_never_calls_stable_what_the_measured_frfs_contradict(tmp_path):
    """An unmodelled 2.5 kHz mode destabilises the design on the real plants; the model
    points are all stable.  Given the measured FRFs, the verdict follows the data."""
    import ctrl_uncertain as cu
    from ctrl_uncertain.data.measurement import Measurement

    u = _dual_stage()
    Ts, tau = 1e-4, 5e-5
    sp = sampled_problem(u, Ts, tau)
    K = nominal_h2syn(sp.P, 1, 2, feedthrough=True)
    wm = 2 * np.pi * 2500.0
    mode = control.ss([[0, 1], [-(wm**2), -2 * 0.01 * wm]], [[0, 0], [6e6, 3e7]],
                      [[1.0, 0]], [[0, 0]])  # fmt: skip
    g = u.nominal
    plants = [control.parallel(control.ss(g.A, g.B, g.C, g.D), k * mode) for k in (1.0, 1.1)]
    omega = 2 * np.pi * np.linspace(50.0, 4900.0, 800)
    z = np.exp(1j * omega * Ts)
    frf = np.stack([c2d_delay(p, Ts, tau)(z) for p in plants])
    data = cu.FRFBatch(omega, frf, ["vcm", "pzt"], ["y"], measurement=Measurement(Ts, delay=tau))
    # the truth: python-control on the exactly sampled plants
    rho = [np.max(np.abs(track_following_problem(c2d_delay(p, Ts, tau))[0]
                         .nominal.lft(K).poles())) for p in plants]  # fmt: skip
    assert min(rho) > 1
    model_only = sampled_h2_analysis(sp, K, n_samples=20)
    assert model_only.stable and model_only.data_stable is None  # what the issue saw
    with pytest.warns(UserWarning):  # frf_loop_checks: the measured loops are fragile
        an = sampled_h2_analysis(sp, K, n_samples=20, data=data)
    assert an.model_stable and an.data_stable is False and not an.stable
    assert np.all(an.data_checks.unstable_poles >= 1)
    assert "data contradict the model" in an.summary()
    an.save(tmp_path / "an.json")  # the checks are kept with the analysis
    back = type(an).load(tmp_path / "an.json")
    assert not back.stable and back.summary() == an.summary()
    # a loop the data confirm keeps the verdict
    good = cu.FRFBatch(omega, np.stack([c2d_delay(u(d), Ts, tau)(z) for d in ([0, 0], [1, -1])]),
                       ["vcm", "pzt"], ["y"], measurement=Measurement(Ts, delay=tau))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # margins may be below the thresholds
        ok = sampled_h2_analysis(sp, K, n_samples=20, data=good)
    assert ok.stable and ok.data_stable and "verdict: robustly stable" in ok.summary()
    with pytest.raises(ValueError, match="^data:"):
        sampled_h2_analysis(sp, K, data=data.frf)


def test_sign_convention_is_the_stated_one_and_contradictions_are_refused():
    """u = +K·pes, pes = +position: ``P.lft(K)`` and ``control.feedback(G, K.negative)``
    are the same stable loop; an explicit ``sign=`` contradicting a Controller raises."""
    import inspect

    import ctrl_uncertain as cu
    from ctrl_uncertain.data.measurement import Measurement
    from ctrl_uncertain.robust import (
        ClassicalDesign,
        RobustH2Result,
        classical_design,
        frf_loop_checks,
        sampled_pes,
        servo_design,
        tustin_controller,
    )

    u = _dual_stage()
    Ts, tau = 1e-4, 5e-5
    sp = sampled_problem(u, Ts, tau)
    K = nominal_h2syn(sp.P, 1, 2, feedthrough=True)
    Gd = c2d_delay(u.nominal, Ts, tau)
    neg = control.feedback(Gd, K.negative)  # python-control's negative feedback
    pos = control.feedback(Gd, K, sign=1)  # the same law written as positive feedback
    assert np.max(np.abs(neg.poles())) < 1
    np.testing.assert_allclose(np.sort_complex(neg.poles()), np.sort_complex(pos.poles()))
    assert np.max(np.abs(control.feedback(Gd, K).poles())) > 1  # the other sign is unstable
    # pes = +position (the plant's own output): with a positive rigid-body gain the VCM
    # path of K is negative at low frequency
    assert np.real(K(np.exp(1j * 2 * np.pi * 50.0 * Ts))[0, 0]) < 0
    omega = 2 * np.pi * np.linspace(50.0, 4900.0, 400)
    z = np.exp(1j * omega * Ts)
    data = cu.FRFBatch(omega, Gd(z)[None], ["vcm", "pzt"], ["y"],
                       measurement=Measurement(Ts, delay=tau))  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        a, b = frf_loop_checks(data, K), frf_loop_checks(data, K.negative)
    np.testing.assert_allclose(a.loop, b.loop, rtol=1e-12)
    assert a.stable.all()
    with pytest.raises(ValueError, match="^sign:"):
        frf_loop_checks(data, K.negative, 1)
    with pytest.raises(ValueError, match="^sign:"):
        sampled_pes(u.nominal, K, Ts, tau, sign=-1)
    # stated at every controller the package returns
    for obj in (nominal_h2syn, robust_h2syn, RobustH2Result, classical_design, ClassicalDesign,
                tustin_controller, servo_design, cu.robust.controller):  # fmt: skip
        doc = inspect.getdoc(obj)
        assert "u = +K" in doc and "+position" in doc, obj


def _mode_at_nyquist(scale=1e7):
    """:func:`_dual_stage` plus a PZT mode at 5 kHz, the Nyquist frequency at T = 0.1 ms."""
    wn, z, w2, z2 = 2 * np.pi * 1500.0, 0.02, 2 * np.pi * 5000.0, 0.005
    A = np.zeros((6, 6))
    A[0, 1] = A[2, 3] = A[4, 5] = 1.0
    A[3, 2:4] = -(wn**2), -2 * z * wn
    A[5, 4:6] = -(w2**2), -2 * z2 * w2
    B = np.array([[0, 0], [1, 0], [0, 0], [0.3, 4], [0, 0], [0.5, 3]]) * scale
    g = control.ss(A, B, [[1.0, 0, 1, 0, 1, 0]], [[0.0, 0.0]], inputs=["vcm", "pzt"])
    return UncertainStateSpace.from_ranges(g, {("A", 3, 2): (-1.1 * wn**2, -0.9 * wn**2)})


def test_intersample_criterion_sees_the_ringing_between_samples():
    """A design on the samples rings between them (+40 % mean square over time, exact
    :func:`sampled_pes`); the fine-grid criterion predicts the true mean square over
    time and its design removes the ringing."""
    from ctrl_uncertain.robust import sampled_pes

    u = _mode_at_nyquist()
    Ts, tau = 1e-4, 5e-5
    w = TrackFollowingWeights(pzt_effort=0.1, vcm_effort=0.1)
    sp0 = sampled_problem(u, Ts, tau, w)
    spf = sampled_problem(u, Ts, tau, w, intersample=8)
    assert spf.P.shape == (sp0.P.shape[0], sp0.P.shape[1] + 7, sp0.P.shape[2])
    K0 = nominal_h2syn(sp0.P, 1, 2, feedthrough=True)
    Kf = nominal_h2syn(spf.P, 1, 2, feedthrough=True)
    t0 = sampled_pes(u.nominal, K0, Ts, tau, stroke=False)
    tf = sampled_pes(u.nominal, Kf, Ts, tau, stroke=False)

    def total(v):
        return sum(v.values())

    # the truth (exact periodic covariance over the period): K0 rings, Kf does not
    assert total(t0.variance) > 1.3 * total(t0.variance_samples)
    assert total(tf.variance) < 0.8 * total(t0.variance)
    assert total(tf.variance) < 1.05 * total(tf.variance_samples)

    def pes_part(sp, K, rows):
        cl = sp.P.nominal.lft(K)
        return h2_norm(control.ss(cl.A, cl.B, cl.C[rows], cl.D[rows], cl.dt)) ** 2

    fine, samples = pes_part(spf, K0, list(range(8))), pes_part(sp0, K0, [0])
    truth = total(t0.variance)
    # the sample criterion misses the ringing; the fine grid finds it (rectangle rule)
    assert abs(fine - truth) < 0.05 * truth < abs(samples - truth)
    # exact points and the affine model carry the same rows (first order in δ)
    d = np.array([[0.0], [0.6]])
    S, Sa = spf.matrices(d), spf.P.matrices(d)
    np.testing.assert_allclose(Sa[0], S[0], rtol=1e-12, atol=1e-12 * np.abs(S[0]).max())
    assert np.abs(Sa[1] - S[1]).max() < 1e-2 * np.abs(S[1]).max()
    np.testing.assert_allclose(spf.plant_matrices([u(d[1])])[0], S[1], rtol=1e-9, atol=1e-6)
    with pytest.raises(ValueError, match="^intersample:"):
        sampled_problem(u, Ts, tau, w, intersample=1)


def test_vcm_disturbances_without_dc_power_are_continued_flat_below_their_band(monkeypatch):
    """A band-pass rotational vibration alone leaves the rigid body unexcited at DC: the
    H2 controller keeps a closed-loop pole at z = 1 (the benchmark's stalled design).
    The problem adds the spectrum continued flat below its lowest corner, and warns."""
    from ctrl_uncertain.robust import Disturbance, default_disturbances
    from ctrl_uncertain.robust.problem import _check_disturbances

    u = _dual_stage()
    w = 2 * np.pi
    # corners at 10 and 300 Hz (poles w*10, w*300)
    h = control.ss(control.tf([w * 3.0, 0.0], [1, w * 310, w * w * 3e3]))
    rv = Disturbance("rv", "vcm", h)
    runout, _, noise = default_disturbances()
    with pytest.warns(UserWarning, match="zero at s = 0.*added 'rv_dc'.*10 Hz"):
        dists = _check_disturbances([runout, rv, noise], None)
    dc = dists[-1]
    assert [d.name for d in dists] == ["runout", "rv", "noise", "rv_dc"]
    # flat at |H(j 2π 10 Hz)| below the corner, 3 dB down at it
    level = abs(h(1j * w * 10.0))
    assert abs(dc.filter(0.0)) == pytest.approx(level, rel=1e-12)
    assert abs(dc.filter(1j * w * 10.0)) == pytest.approx(level / np.sqrt(2), rel=1e-12)
    with pytest.warns(UserWarning, match="zero at s = 0"):
        sp = sampled_problem(u, 1e-4, 5e-5, disturbances=[runout, rv, noise])
    assert "w_rv_dc" in sp.P.nominal.input_labels
    K = nominal_h2syn(sp.P, 1, 2, feedthrough=True)
    # regular now: no closed-loop pole near z = 1 (the singular problem's was 1 − 8e-10)
    assert 1 - np.max(np.abs(np.linalg.eigvals(sp.P.nominal.lft(K).A))) > 1e-3
    with warnings.catch_warnings():  # said once: not again for every exact point
        warnings.simplefilter("error", UserWarning)
        sp.matrices(np.zeros((3, 2)))
    # the singular problem itself (no continuation): the pole the warning names
    import ctrl_uncertain.robust.problem as problem

    with monkeypatch.context() as mp:
        mp.setattr(problem, "_has_dc", lambda h: True)
        P1 = sampled_problem(u, 1e-4, 5e-5, disturbances=[runout, rv, noise]).P
    K1 = nominal_h2syn(P1, 1, 2, feedthrough=True)
    assert 1 - np.max(np.abs(np.linalg.eigvals(P1.nominal.lft(K1).A))) < 1e-8
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        sp = sampled_problem(u, 1e-4, 5e-5, disturbances=default_disturbances())
    K = nominal_h2syn(sp.P, 1, 2, feedthrough=True)
    assert 1 - np.max(np.abs(np.linalg.eigvals(sp.P.nominal.lft(K).A))) > 1e-3


@pytest.mark.parametrize("lam", [None, 0.9995, -0.9995, -1.0 + 1e-8])
def test_stein_pair_matches_scipy(lam):
    # one Schur form + the Cayley transform (discrete._stein_pair) against SciPy's
    # solver, with a closed-loop pole near z = 1, near z = −1, and at −1 + 1e-8
    # (the fallback)
    rng = np.random.default_rng(3)
    n = 40
    A = rng.standard_normal((n, n))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    if lam is not None:
        A[0, :], A[:, 0] = 0.0, 0.0
        A[0, 0] = lam
    B, C = rng.standard_normal((n, 3)), rng.standard_normal((4, n))
    P, Q = _stein_pair(A, B @ B.T, C.T @ C)
    P0 = sla.solve_discrete_lyapunov(A, B @ B.T)
    Q0 = sla.solve_discrete_lyapunov(A.T, C.T @ C)
    np.testing.assert_allclose(P, P0, atol=1e-11 * np.abs(P0).max())
    np.testing.assert_allclose(Q, Q0, atol=1e-11 * np.abs(Q0).max())
    assert _stein_pair(A, B @ B.T, None)[1] is None
    rho = np.max(np.abs(np.linalg.eigvals(A)))
    assert _spectral_radius(_schur(A)[0]) == pytest.approx(rho, rel=1e-12)
