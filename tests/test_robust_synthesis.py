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
