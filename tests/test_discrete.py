"""Discrete-time models downstream: H2 norm, gramians, modal form, truncation, refinement,
uncertain models (issue 9 item 3)."""

import control
import numpy as np
import pytest
import scipy.linalg as sla
from test_truncation import modal_model, unfused_model

import ctrl_uncertain as cu
from ctrl_uncertain.reduction import h2_cost, refine_h2, refine_pointwise
from ctrl_uncertain.reduction.h2 import controllability_gramian, h2_norm, observability_gramian
from ctrl_uncertain.reduction.truncation import (
    balanced_truncation,
    hankel_singular_values,
    modal_form,
)

TS = np.pi / 1.26e5


def _zoh(sys):
    return control.c2d(sys, TS, "zoh")


def _stable_d():
    """A stable discrete 3-mode model (ZOH image), with D."""
    blocks = [(3.3e4, 0.02, [-4e8, 1e9]), (5.6e4, 0.015, [6e8, 2e9]), (9.4e4, 0.03, [2e9, -3e9])]
    g = _zoh(modal_model(blocks))
    return control.ss(g.A, g.B, g.C, [[0.1, -0.2]], TS)


def _impulse_energy(sys, n=40000):
    """Σ_k ‖h_k‖_F² by simulation: h_0 = D, h_k = C A^{k-1} B (independent of Lyapunov)."""
    a, b, c, d = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    total, x = float(np.sum(d**2)), b.copy()
    for _ in range(n):
        y = c @ x
        total += float(np.sum(y**2))
        x = a @ x
    return total


def test_discrete_h2_norm_is_impulse_energy():
    g = _stable_d()
    np.testing.assert_allclose(h2_norm(g) ** 2, _impulse_energy(g), rtol=1e-9)
    # frequency-domain check: (1/2π) ∫ ‖G(e^{jθ})‖² dθ (trapezoid on a fine periodic grid)
    z = np.exp(1j * np.linspace(-np.pi, np.pi, 20001)[:-1])
    resp = g.C @ np.linalg.solve(z[:, None, None] * np.eye(g.nstates) - g.A, g.B) + g.D
    energy = np.mean(np.sum(np.abs(resp) ** 2, axis=(1, 2)))
    np.testing.assert_allclose(energy, h2_norm(g) ** 2, rtol=1e-8)
    # gramians solve the Stein equations
    q, p = observability_gramian(g), controllability_gramian(g)
    a, b, c = g.A, g.B, g.C
    np.testing.assert_allclose(a.T @ q @ a - q + c.T @ c, 0, atol=1e-9 * np.abs(c.T @ c).max())
    np.testing.assert_allclose(a @ p @ a.T - p + b @ b.T, 0, atol=1e-9 * np.abs(b @ b.T).max())
    with pytest.raises(ValueError, match="sys: discrete-time system is not asymptotically"):
        h2_norm(_zoh(modal_model([(0.0, 0.0, [1e9])])))


def test_discrete_modal_form_round_trip_and_order():
    full = unfused_model()
    canon = modal_form(full)
    g = _zoh(canon)
    rng = np.random.default_rng(1)
    # a well-scaled random similarity (state scale from B, as the ZOH rows differ by ~1/T)
    scale = np.abs(g.B).max(axis=1)
    t = np.diag(scale) @ (rng.standard_normal((g.nstates, g.nstates)) * 0.3 + np.eye(g.nstates))
    mixed = control.ss(np.linalg.solve(t, g.A @ t), np.linalg.solve(t, g.B), g.C @ t, g.D, TS)
    m = modal_form(mixed)
    assert m.dt == TS
    # rigid block first: double pole at z = 1 as [[0, 1], [-1, 2]]; C picks position
    np.testing.assert_allclose(m.A[:2, :2], [[0, 1], [-1, 2]], atol=1e-12)
    np.testing.assert_allclose(m.C[0, ::2], 1.0)
    np.testing.assert_allclose(m.C[0, 1::2], 0.0)
    # blocks sorted by the mapped continuous frequency |ln p|/T, matching the continuous order
    poles = np.linalg.eigvals(g.A)
    poles = poles[(poles.imag > 0) & (np.abs(poles - 1) > 1e-6)]
    # mapped frequency |ln p|/T: ωn itself below Nyquist, its alias above (1.45e5 rad/s)
    wn_c = np.sort(np.abs(np.log(poles)) / TS)
    for k, wn in enumerate(wn_c):
        blk = m.A[2 + 2 * k : 4 + 2 * k, 2 + 2 * k : 4 + 2 * k]
        p = np.linalg.eigvals(blk)
        np.testing.assert_allclose(np.abs(np.log(p[0])) / TS, wn, rtol=1e-9)
        np.testing.assert_allclose(blk[0], [0, 1])
    # same transfer function
    z = np.exp(1j * np.linspace(0.01, 3.0, 50))
    ref = mixed(z)
    assert np.max(np.abs(m(z) - ref)) < 1e-9 * np.abs(ref).max()
    # unique: the modal form of the modal form is itself, and of the ZOH image of the
    # continuous canonical form is the same as of a scrambled realization
    for other in (modal_form(m), modal_form(g)):
        for x in "ABC":
            x0, x1 = np.asarray(getattr(other, x)), np.asarray(getattr(m, x))
            tol = 1e-8 * np.abs(x1).max(axis=0, keepdims=True)
            assert np.all(np.abs(x0 - x1) <= tol), x


def test_discrete_balanced_truncation_bound_and_marginal_part():
    g = _zoh(unfused_model())
    hsv = hankel_singular_values(g)
    red = balanced_truncation(g, 10)
    assert red.nstates == 10 and red.dt == TS
    # the rigid body survives exactly (double pole at z = 1)
    np.testing.assert_allclose(red.A[:2, :2], [[0, 1], [-1, 2]], atol=1e-12)
    # error bound on the unit circle: ‖G − Ĝ‖∞ ≤ 2 Σ truncated σ (discrete BT, same as continuous)
    z = np.exp(1j * np.linspace(1e-3, np.pi, 3000))
    err = np.max(np.abs(g(z) - red(z)).max(axis=(0, 1)))
    bound = 2 * np.sum(hsv[8:])
    assert err <= bound * (1 + 1e-6)
    assert err > 1e-3 * bound  # not trivially satisfied
    # H2 refinement does not increase the discrete cost, and h2_cost is that of the error
    res = refine_h2(g, red, max_iter=20)
    assert res.cost[-1] <= res.cost[0] * (1 + 1e-9)
    assert res.sys.dt == TS
    j = h2_cost(g, red)
    np.testing.assert_allclose(j, res.cost[0], rtol=1e-10)
    # independent check of J_mr on the stable parts: impulse energy of the error
    err_sys = control.ss(
        sla.block_diag(g.A[2:, 2:], red.A[2:, 2:]),
        np.vstack([g.B[2:], red.B[2:]]),
        np.hstack([g.C[:, 2:], -red.C[:, 2:]]),
        0,
        TS,
    )
    # rigid blocks identical in both (same canonical realization) so they cancel
    np.testing.assert_allclose(red.B[:2], modal_form(g).B[:2], rtol=1e-9)
    np.testing.assert_allclose(j, _impulse_energy(err_sys, 20000), rtol=1e-6)


def test_mixing_timebases_is_an_error():
    full = modal_form(unfused_model())
    gd = _zoh(full)
    with pytest.raises(ValueError, match="reduced: is discrete.*full is continuous"):
        h2_cost(full, gd)
    with pytest.raises(ValueError, match="reduced: is discrete"):
        refine_h2(control.c2d(full, 2 * TS, "zoh"), gd)
    w = control.tf([1.0], [1.0, 1e4])
    with pytest.raises(ValueError, match="weights: is continuous"):
        h2_cost(gd, gd, weights=w)


def test_pointwise_refinement_of_discrete_model():
    true = _stable_d()
    omega = np.linspace(2e3, 1.2e5, 400)
    frd = control.frd(true(np.exp(1j * omega * TS)), omega)
    start = control.ss(true.A, true.B * 1.2, true.C, true.D, TS)
    res = refine_pointwise(start, frd)
    assert res.sys.dt == TS
    assert res.cost[-1] < 1e-10 * res.cost[0]
    batch = cu.FRFBatch(omega, true(np.exp(1j * omega * TS)))
    bad = cu.FRFBatch(omega, batch.frf, measurement=cu.Measurement(2 * TS))
    with pytest.raises(ValueError, match="sys: dt"):
        refine_pointwise(start, bad)
    with pytest.raises(ValueError, match="Nyquist"):
        refine_pointwise(start, control.frd(np.ones((1, 2, 3)), [1e3, 1e4, 1.3e5]))


def _discrete_modal(radius, angle, b):
    """Discrete canonical modal model: blocks [[0, 1], [-r², 2 r cos θ]], C = [1, 0]."""
    n = 2 * len(radius)
    a, bb, c = np.zeros((n, n)), np.zeros((n, b.shape[1])), np.zeros((1, n))
    for k, (r, t) in enumerate(zip(radius, angle, strict=True)):
        a[2 * k : 2 * k + 2, 2 * k : 2 * k + 2] = [[0, 1], [-(r**2), 2 * r * np.cos(t)]]
        bb[2 * k + 1] = b[k]
        c[0, 2 * k] = 1.0
    return control.ss(a, bb, c, np.zeros((1, b.shape[1])), TS)


def test_uncertain_discrete_models():
    b = np.array([[1.0, 0.0], [0.5, 2.0], [-1.0, 3.0]])
    models = [
        _discrete_modal(
            np.array([0.95, 0.97, 0.99]) - 0.002 * k,
            np.array([0.8, 1.4, 2.2]) * (1 + 0.01 * k),
            b * (1 + 0.03 * k) + np.where(b != 0, 0.01 * k**2, 0),
        )
        for k in range(4)
    ]
    assert modal_form(models[0]).A == pytest.approx(models[0].A, abs=1e-12)
    uss = cu.UncertainStateSpace.from_models(models, n_params=2)
    assert uss.dt == TS and uss.nominal.dt == TS
    omega = np.linspace(1e3, 1.2e5, 30)
    delta = np.array([[0.3, -0.5]])
    fr = uss.frequency_response(omega, delta=delta)
    ref = uss(delta[0])(np.exp(1j * omega * TS))
    np.testing.assert_allclose(fr[0], ref, rtol=1e-9)
    m, blocks = uss.lft()
    assert m.dt == TS
    assert all(v.dt == TS for v in uss.vertices())
    cont = control.ss(models[1].A, models[1].B, models[1].C, models[1].D)
    with pytest.raises(ValueError, match=r"models\[1\]: dt"):
        cu.UncertainStateSpace.from_models([models[0], cont], n_params=1)


def test_batch_frequency_response_discrete_modal_path_matches_general():
    from ctrl_uncertain.uncertainty import sampling

    rng = np.random.default_rng(3)
    b = rng.standard_normal((3, 2))
    sys = _discrete_modal(np.array([0.9, 0.95, 0.99]), np.array([0.5, 1.2, 2.5]), b)
    # a 1x1 block too
    a = sla.block_diag(sys.A, [[0.7]])
    bb = np.vstack([sys.B, [[0.3, -0.2]]])
    c = np.hstack([sys.C, [[1.0]]])
    base = np.block([[a, bb], [c, np.array([[0.1, 0.2]])]])
    S = base[None] * (1 + 0.01 * rng.standard_normal((5, 1, 1)) * (base != 0))
    omega = np.linspace(1e3, 1.2e5, 40)
    fast = sampling.batch_frequency_response(S, 7, omega, dt=TS)
    slow = np.empty_like(fast)
    sampling._frf_general(S, 7, omega, TS, slow)
    np.testing.assert_allclose(fast, slow, rtol=1e-11, atol=1e-13 * np.abs(slow).max())


def test_discrete_weighted_h2_cost_matches_series_norm():
    g = _stable_d()
    r = balanced_truncation(g, 4, modal=False)
    w = control.ss([[0.5]], [[1.0]], [[0.3]], [[1.0]], TS)  # stable, proper, discrete
    j = h2_cost(g, r, weights=w)
    ref = sum(h2_norm(control.series(g[0, k] - r[0, k], w)) ** 2 for k in range(g.ninputs))
    np.testing.assert_allclose(j, ref, rtol=1e-8)
    res = refine_h2(g, r, weights=w, max_iter=10)
    assert res.cost[-1] <= res.cost[0] * (1 + 1e-12)
