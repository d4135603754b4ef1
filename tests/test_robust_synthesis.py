"""Robust H2 synthesis: nominal h2syn on the scaled plant, worst-case design."""

import os

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.reduction.h2 import h2_norm
from ctrl_uncertain.robust import (
    nominal_h2syn,
    robust_h2syn,
    track_following_problem,
)
from ctrl_uncertain.robust._scenarios import _bfgs
from ctrl_uncertain.robust.discrete import _DiscreteScenarios
from ctrl_uncertain.robust.synthesis import _PlantScaling, _Scenarios
from ctrl_uncertain.uncertainty import UncertainStateSpace


def _toy():
    g = control.ss(
        [[0.0, 1.0], [-4.0, -0.2]],
        [[0.0, 0.0, 0.0], [1.0, 0.0, 1.0]],
        [[1.0, 0.0], [0.0, 0.0], [1.0, 0.0]],
        [[0.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.3, 0.0]],
    )
    S1 = np.zeros((5, 5))
    S1[1, 0] = -1.0  # ωn² in [3, 5]
    S2 = np.zeros((5, 5))
    S2[1, 4] = 0.4  # control gain ±40 %
    return UncertainStateSpace(g, [S1, S2]), 1, 1


def test_nominal_h2syn_matches_control_h2syn_on_a_well_scaled_plant():
    P, nm, nc = _toy()
    K = nominal_h2syn(P, nm, nc)
    K_ref = control.h2syn(P.nominal, nm, nc)
    h = [
        h2_norm(control.ss(c.A, c.B, c.C, 0 * c.D))
        for c in (P.nominal.lft(K), P.nominal.lft(K_ref))
    ]
    assert h[0] == pytest.approx(h[1], rel=1e-8)


def test_gradient_matches_finite_differences():
    P, nm, nc = _toy()
    K = nominal_h2syn(P, nm, nc)
    n = P.shape[0]
    sc = _PlantScaling.of(P.nominal.A)
    scen = _Scenarios(sc.plant(P.matrices([[0.5, -0.3]]), n), n, 2, 2)
    Ak, Bk, Ck = K.A / sc.w0, K.B / sc.w0, np.asarray(K.C)
    J, (gA, gB, gC) = scen.cost(Ak, Bk, Ck, grad=True)
    rng = np.random.default_rng(0)
    dA, dB, dC = (rng.standard_normal(m.shape) for m in (Ak, Bk, Ck))
    h = 1e-6
    Jp, _ = scen.cost(Ak + h * dA, Bk + h * dB, Ck + h * dC, grad=False)
    Jm, _ = scen.cost(Ak - h * dA, Bk - h * dB, Ck - h * dC, grad=False)
    fd = (Jp[0] - Jm[0]) / (2 * h)
    an = np.sum(gA[0] * dA) + np.sum(gB[0] * dB) + np.sum(gC[0] * dC)
    assert an == pytest.approx(fd, rel=1e-5)


@pytest.mark.parametrize("discrete", [False, True])
def test_lazy_gradients_are_the_eager_ones(discrete):
    P, nm, nc = _toy()
    n = P.shape[0]
    S = P.matrices([[0.5, -0.3], [-0.2, 0.4]])
    if discrete:  # an exactly sampled copy of the same plants
        Pd = [control.c2d(control.ss(*_blocks4(Si, n)), 0.1) for Si in S]
        S = np.stack([np.block([[p.A, p.B], [p.C, p.D]]) for p in Pd])
        K = nominal_h2syn(Pd[0], nm, nc)
        scen = _DiscreteScenarios(S, n, 2, 2)
        args = (np.asarray(K.A), np.asarray(K.B), np.asarray(K.C))
        eager = scen.cost(*args, grad=True, Dk=np.zeros((1, 1)))
        J, lazy = scen.cost(*args, grad="lazy", Dk=np.zeros((1, 1)))
    else:
        K = nominal_h2syn(P, nm, nc)
        scen = _Scenarios(S, n, 2, 2)
        args = (np.asarray(K.A), np.asarray(K.B), np.asarray(K.C))
        eager = scen.cost(*args, grad=True)
        J, lazy = scen.cost(*args, grad="lazy")
    assert callable(lazy)
    np.testing.assert_array_equal(J, eager[0])
    for g_lazy, g_eager in zip(lazy(), eager[1], strict=True):
        np.testing.assert_array_equal(g_lazy, g_eager)


def _blocks4(S, n):
    return S[:n, :n], S[:n, n:], S[n:, :n], S[n:, n:]


def _counted_parabola(infeasible_below=-np.inf):
    # f = 10⁴ x² (inf below ``infeasible_below``), its gradient a function (lazy)
    calls = {"f": 0, "g": 0, "inf": 0}

    def fun(x):
        calls["f"] += 1
        if x[0] < infeasible_below:
            calls["inf"] += 1
            return np.inf, None

        def grad():
            calls["g"] += 1
            return 2e4 * x

        return float(1e4 * x[0] ** 2), grad

    return fun, calls


def test_bfgs_backtracks_to_the_parabola_minimiser_without_rejected_gradients():
    # from x = 0.3 the first trial (unit step) is x = −0.7, f = 4900 > f(0.3) = 900;
    # the parabola through f(0.3), f'(0.3)·p = −6000 and f(−0.7) has its minimum at
    # t = 6000 / (2 (4900 − 900 + 6000)) = 0.3: x = 0 exactly, the second trial
    fun, calls = _counted_parabola()
    history = []
    x = _bfgs(fun, np.array([0.3]), 1, lambda th: True, history)
    assert x[0] == pytest.approx(0.0, abs=1e-15)
    assert history == [pytest.approx(0.0, abs=1e-25)]
    assert calls == {"f": 3, "g": 2, "inf": 0}  # no gradient for the rejected trial


def test_bfgs_halves_destabilising_steps_and_converges():
    # f = inf below −0.5: the unit trial −0.7 is rejected, halved to −0.2 (accepted)
    fun, calls = _counted_parabola(infeasible_below=-0.5)
    history = []
    x = _bfgs(fun, np.array([0.3]), 50, lambda th: True, history, tol=1e-14)
    assert x[0] == pytest.approx(0.0, abs=1e-6)
    assert history[0] == pytest.approx(1e4 * 0.2**2)
    assert calls["inf"] >= 1
    assert calls["g"] == len(history) + 1  # the start and every accepted step


def test_bfgs_backtracks_past_30_halvings_on_a_badly_scaled_start():
    # f = ½ 1e20 (x − 1)², finite only within 2e-11 of the start x₀ = 1 + 1e-11: the
    # unit step along −g/|g| needs 2^-k ≤ 3e-11, k ≥ 35 halvings of destabilising
    # trials (no parabola without a value); 30 trials used to end the search there
    def fun(x):
        if abs(x[0] - (1.0 + 1e-11)) > 2e-11:
            return np.inf, None
        return 0.5e20 * (x[0] - 1.0) ** 2, 1e20 * (x - 1.0)

    history = []
    x = _bfgs(fun, np.array([1.0 + 1e-11]), 20, lambda th: True, history, tol=1e-14)
    assert history and history[-1] < 1e-6 * 0.5e20 * 1e-22
    assert abs(x[0] - 1.0) < 1e-13
    # a step below 1e-13 |θ| is not tried: from a minimum the search gives up
    calls = []
    x0 = np.array([1.0])
    _bfgs(lambda x: (calls.append(1) or 0.5 * (x[0] - 1.0) ** 2 + 1.0, x - 1.0 + 1e-3),
          x0, 5, lambda th: True, [])  # fmt: skip
    assert len(calls) <= 1 + 60


def test_bfgs_scales_its_first_inverse_hessian_by_the_measured_curvature():
    # f = ½ θᵀ diag(d) θ, curvatures 1e2 … 1e4 over 40 parameters: with H₀ = I/|g| kept
    # through the updates, 30 iterations leave 7e-4 of f₀; with H₀ = (sᵀy/yᵀy) I before
    # the first update (Nocedal & Wright eq. 6.20) they leave 3e-5
    d = np.geomspace(1e2, 1e4, 40)
    history = []
    _bfgs(lambda th: (0.5 * th @ (d * th), d * th), np.ones(40), 30, lambda th: True,
          history, tol=0.0)  # fmt: skip
    assert len(history) == 30
    assert history[-1] < 1e-4 * 0.5 * d.sum()


@pytest.mark.filterwarnings("ignore:guaranteed_h2_bound")
def test_robust_design_not_worse_than_nominal_and_stabilises_the_box():
    P, nm, nc = _toy()
    res = robust_h2syn(
        P, nm, nc, max_iter=40, n_samples=50, analysis_samples=300, seed=1, bound=True
    )
    assert np.all(np.asarray(res.K.D) == 0)
    assert res.analysis.robustly_stable
    assert res.worst_h2 <= res.analysis_nominal.worst * (1 + 1e-9)
    assert res.bound >= res.worst_h2 - 1e-9
    # the reported worst vertex agrees with an independent control closed loop
    hv, dv = res.analysis.worst_vertex
    cl = P(dv).lft(res.K)
    assert hv == pytest.approx(h2_norm(control.ss(cl.A, cl.B, cl.C, 0 * cl.D)), rel=1e-6)
    # reduced order
    red = robust_h2syn(
        P, nm, nc, order=1, max_iter=20, n_samples=20, analysis_samples=50, bound=False
    )
    assert red.K.nstates == 1 and red.analysis.robustly_stable


def test_errors():
    P, nm, nc = _toy()
    with pytest.raises(ValueError, match="order"):
        robust_h2syn(P, nm, nc, order=5)
    with pytest.raises(ValueError, match="nmeas"):
        nominal_h2syn(P, 3, 1)
    bad = UncertainStateSpace(
        control.ss(-1.0, [[1.0, 1.0]], [[1.0], [1.0]], [[1.0, 0.0], [0.0, 0.0]]), []
    )
    with pytest.raises(ValueError, match="D11"):
        nominal_h2syn(bad, 1, 1)


@pytest.mark.slow
def test_hdd_robust_design_from_saved_json(tmp_path):
    """Identified-like batch -> saved JSON -> robust design stabilises everything."""
    _, truth = cu.datasets.dual_stage_hdd(n_plants=15, seed=0)
    models = [p.statespace(listed_only=True) for p in truth.plants]
    path = os.path.join(tmp_path, "u.json")
    cu.UncertainStateSpace.from_models(models, n_params=3).save(path)
    uss = cu.UncertainStateSpace.load(path)
    P, nm, nc = track_following_problem(uss)
    res = robust_h2syn(P, nm, nc, max_iter=30, n_samples=100, analysis_samples=1000, bound=False)
    assert res.analysis.robustly_stable
    assert res.worst_h2 <= res.analysis_nominal.worst
    for g in models:  # every plant of the batch
        Pg, _, _ = track_following_problem(g)
        cl = Pg.nominal.lft(res.K)
        assert np.max(cl.poles().real) < 0


def _rescaled(P, nmeas, ncon, spread, seed=1):
    """``P`` in other state coordinates and control/measurement units (same H2 problem).

    States ``x = T x̃`` with ``T = diag(10^U(−s, s))``, ``u = S_u ũ`` and ``y = S_y ỹ``
    with factors ``10^U(−s/2, s/2)``; a controller ``K`` of ``P`` is ``S_u⁻¹ K S_y`` here.
    """
    n, ny, nu = P.shape
    rng = np.random.default_rng(seed)
    t = 10.0 ** rng.uniform(-spread, spread, n)
    su = 10.0 ** rng.uniform(-spread / 2, spread / 2, ncon)
    sy = 10.0 ** rng.uniform(-spread / 2, spread / 2, nmeas)
    L = np.diag(np.concatenate([1 / t, np.ones(ny - nmeas), 1 / sy]))
    R = np.diag(np.concatenate([t, np.ones(nu - ncon), su]))
    S0 = L @ np.block([[P.nominal.A, P.nominal.B], [P.nominal.C, P.nominal.D]]) @ R
    g = control.ss(S0[:n, :n], S0[:n, n:], S0[n:, :n], S0[n:, n:], P.nominal.dt)
    return UncertainStateSpace(g, [L @ b @ R for b in P.basis])


@pytest.mark.parametrize("discrete", [False, True])
def test_badly_scaled_plant_gives_the_design_of_the_well_scaled_one(discrete):
    """States 1e±12 apart and controls/measurements in units 1e±6 off: same problem.

    Balancing ``A`` alone does not see the units of ``u`` and ``y`` (``SB10HD`` found
    ``D12`` rank deficient); the joint scaling of ``[A B; C D]`` does.
    """
    from ctrl_uncertain.robust import sampled_problem

    u = _toy_dual_stage()
    if discrete:
        sp = sampled_problem(u, 1e-4, 5e-5)
        P, kw = sp.P, {"feedthrough": True}
    else:
        P, kw = track_following_problem(u)[0], {}
    Pb = _rescaled(P, 1, 2, spread=12)
    K, Kb = nominal_h2syn(P, 1, 2, **kw), nominal_h2syn(Pb, 1, 2, **kw)
    h, hb = h2_norm(P.nominal.lft(K)), h2_norm(Pb.nominal.lft(Kb))
    assert hb == pytest.approx(h, rel=1e-6)
    opts = {"max_iter": 20, "n_samples": 30, "analysis_samples": 50, "bound": False}
    r = robust_h2syn(P, 1, 2, progress=False, **opts, **kw)
    rb = robust_h2syn(Pb, 1, 2, progress=False, **opts, **kw)
    assert len(rb.history["cost"]) > 0 and rb.analysis.robustly_stable
    # the scalings are powers of 2: the two scaled problems differ by factors within
    # [1/√2, √2], and so do the BFGS paths (2.5e-3 apart in the discrete case since
    # BFGS scales its first inverse Hessian by the measured curvature; 5e-4 before)
    assert rb.worst_h2 == pytest.approx(r.worst_h2, rel=4e-3)
    assert rb.worst_h2 < rb.analysis_nominal.worst


def _toy_dual_stage(scale=1e7):
    """Rigid body (VCM) and a 1.5 kHz resonance on both inputs; ±10 % on ωn², PZT gain."""
    wn, z = 2 * np.pi * 1500.0, 0.02
    A = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, -(wn**2), -2 * z * wn]])
    B = np.array([[0, 0], [1, 0], [0, 0], [0.3, 4]]) * scale
    g = control.ss(A, B, [[1.0, 0, 1, 0]], [[0.0, 0.0]], inputs=["vcm", "pzt"], outputs=["y"])
    ranges = {("A", 3, 2): (-1.1 * wn**2, -0.9 * wn**2), ("B", 3, 1): (3.4 * scale, 4.6 * scale)}
    return UncertainStateSpace.from_ranges(g, ranges)


def test_robust_design_warns_when_the_stages_stall():
    """A control gain b = 1 + 2δ vanishes at δ = −1/2: no K stabilises the whole box.

    ``ẋ = x + b u + w``: unstable and uncontrollable at b = 0, so the box never grows past
    1/2; the design must say so rather than return quietly.
    """
    g = control.ss(1.0, [[1.0, 0.0, 1.0]], [[1.0], [0.0], [1.0]],
                   [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])  # fmt: skip
    S1 = np.zeros((4, 4))
    S1[0, 3] = 2.0
    P = UncertainStateSpace(g, [S1])
    opts = {"max_iter": 15, "n_samples": 20, "analysis_samples": 50, "bound": False}
    with pytest.warns(UserWarning, match="stages stalled.*box reached size"):
        res = robust_h2syn(P, 1, 1, max_stages=4, progress=False, **opts)
    assert 0 < max(res.history["stage_alpha"]) < 0.5
    # the vertex δ = −1 is unstable for the returned controller (python-control)
    assert np.max(P([-1.0]).lft(res.K).poles().real) > 0
