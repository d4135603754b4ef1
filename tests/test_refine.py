"""Pointwise (eqs. 11-21) and H2 (eqs. 22-31) refinement, against truth and independent solves."""

from types import SimpleNamespace

import control
import numpy as np
import pytest
import scipy.optimize as so

from ctrl_uncertain.reduction import h2_cost, refine_h2, refine_pointwise
from ctrl_uncertain.reduction.truncation import balanced_truncation

WV = np.array([3.3e4, 5.6e4, 9.4e4, 1.45e5])
ZV = np.array([0.02, 0.015, 0.03, 0.01])
RV = np.array([-4e8, 6e8, -1.5e9, 2e9])
RP = np.array([2e9, -5e9, 8e9])
B_RIGID = 2e9
OMEGA = np.linspace(2 * np.pi * 100, 2 * np.pi * 25e3, 4000)  # linear grid to 25 kHz


def modal_model(blocks, ny=1):
    """blocks: (wn, zeta, b (nu,)); wn = 0 is the rigid body b0/s²."""
    n, nu = 2 * len(blocks), len(blocks[0][2])
    a, b, c = np.zeros((n, n)), np.zeros((n, nu)), np.zeros((ny, n))
    for k, (w, z, r) in enumerate(blocks):
        i = 2 * k
        a[i : i + 2, i : i + 2] = [[0, 1], [-(w**2), -2 * z * w]]
        b[i + 1] = r
        c[:, i] = 1.0
    return control.ss(a, b, c, np.zeros((ny, nu)))


def fused_model():
    """10 states: rigid + 4 VCM modes, 3 of them also in the PZT response."""
    blocks = [(0.0, 0.0, [B_RIGID, 0.0]), (WV[0], ZV[0], [RV[0], 0.0])]
    blocks += [(w, z, [r, p]) for w, z, r, p in zip(WV[1:], ZV[1:], RV[1:], RP, strict=True)]
    return modal_model(blocks)


def unfused_model():
    """16 states: the shared modes identified twice (1 % apart in ωn, 30 % in ζ)."""
    blocks = [(0.0, 0.0, [B_RIGID, 0.0])]
    blocks += [(w, z, [r, 0.0]) for w, z, r in zip(WV, ZV, RV, strict=True)]
    blocks += [(w * 1.01, z * 1.3, [0.0, r]) for w, z, r in zip(WV[1:], ZV[1:], RP, strict=True)]
    return modal_model(blocks)


def resp(sys, w):
    """Frequency response (ny, nu, L) on a per-block balanced realization."""
    a = sys.A
    d = np.ones(a.shape[0])
    d[1::2] = np.maximum(np.sqrt(np.abs(np.diag(a, -1)[::2])), 1.0)
    ab, bb, cb = a / d[:, None] * d[None, :], sys.B / d[:, None], sys.C * d[None, :]
    x = np.linalg.solve(1j * w[:, None, None] * np.eye(a.shape[0]) - ab[None], bb[None])
    return np.moveaxis(cb[None] @ x, 0, -1) + sys.D[..., None]


def pointwise_cost(sys, w, frf, weight):
    """Eq. 13 with the trapezoidal α of eq. 12, computed independently."""
    dw = np.gradient(w) * 2.0
    dw[0], dw[-1] = w[1] - w[0], w[-1] - w[-2]
    return float(np.sum(dw / 2 * np.abs(weight * (resp(sys, w) - frf)) ** 2))


def noisy_frd(sys, noise, seed=0):
    f = resp(sys, OMEGA)
    rng = np.random.default_rng(seed)
    f = f * (1 + noise * (rng.standard_normal(f.shape) + 1j * rng.standard_normal(f.shape)))
    return control.frd(f, OMEGA)


def perturbed(sys, rel=0.2, seed=1, which="B"):
    rng = np.random.default_rng(seed)
    b, c = sys.B.copy(), sys.C.copy()
    if "B" in which:
        b = b * (1 + rel * rng.standard_normal(b.shape))
    if "C" in which:
        c = c * (1 + rel * rng.standard_normal(c.shape))
    return control.ss(sys.A, b, c, sys.D)


# ------------------------------------------------------------------ pointwise
def test_pointwise_recovers_truth_noise_free():
    true = fused_model()
    frd = noisy_frd(true, 0.0)
    res = refine_pointwise(perturbed(true), frd)
    assert res.converged
    assert res.cost[-1] < 1e-16 * res.cost[0]
    np.testing.assert_allclose(res.sys.B, true.B, rtol=1e-8, atol=1e-8 * np.abs(true.B).max())
    np.testing.assert_array_equal(res.sys.A, true.A)


def test_pointwise_noisy_lowers_cost_keeps_zeros():
    true = fused_model()
    frd = noisy_frd(true, 0.005)
    start = perturbed(true)
    res = refine_pointwise(start, frd)
    f = frd.frdata
    j_true = pointwise_cost(true, OMEGA, f, 1 / np.abs(f))
    j_start = pointwise_cost(start, OMEGA, f, 1 / np.abs(f))
    assert res.cost[0] == pytest.approx(j_start, rel=1e-9)
    assert res.cost[-1] == pytest.approx(
        pointwise_cost(res.sys, OMEGA, f, 1 / np.abs(f)), rel=1e-9
    )
    # the truth is feasible, so the least-squares optimum is at least as good
    assert res.cost[-1] <= j_true * (1 + 1e-9)
    assert res.cost[-1] < 1e-3 * res.cost[0]
    assert np.all(np.diff(res.cost) <= 1e-12 * res.cost[0])
    zero_b, zero_c = start.B == 0, start.C == 0
    assert np.all(res.sys.B[zero_b] == 0) and np.all(res.sys.C[zero_c] == 0)
    # with 0.5 % noise, the modal constants come back to well under 1 %
    rel = np.abs(res.sys.B - true.B)[~zero_b] / np.abs(true.B[~zero_b])
    assert np.max(rel) < 5e-3


def test_pointwise_mimo_c_step():
    blocks = [(w, z, [r, p]) for w, z, r, p in zip(WV[1:], ZV[1:], RV[1:], RP, strict=True)]
    true = modal_model(blocks, ny=2)
    c = true.C.copy()
    c[1, 0::2] = [0.5, -2.0, 1.5]
    true = control.ss(true.A, true.B, c, true.D)
    frd = noisy_frd(true, 0.0)
    res = refine_pointwise(perturbed(true, which="BC"), frd, weight=None, max_iter=200)
    err = np.abs(resp(res.sys, OMEGA) - frd.frdata) / np.abs(frd.frdata).max(axis=-1)[..., None]
    assert np.max(err) < 1e-6
    assert np.all(np.diff(res.cost) <= 1e-12 * res.cost[0])


def test_pointwise_adapter_weights_and_masks():
    true = fused_model()
    frd = noisy_frd(true, 0.005)
    start = perturbed(true)
    ref = refine_pointwise(start, frd)
    batch = SimpleNamespace(omega=OMEGA, frf=frd.frdata[None])
    via_batch = refine_pointwise(start, batch)
    np.testing.assert_allclose(via_batch.sys.B, ref.sys.B, rtol=1e-12)
    w = 1.0 / (1.0 + OMEGA / 1e5)
    a = refine_pointwise(start, frd, weight=w)
    b = refine_pointwise(start, frd, weight=lambda om: 1.0 / (1.0 + om / 1e5))
    np.testing.assert_allclose(a.sys.B, b.sys.B, rtol=1e-12)
    assert a.cost[-1] == pytest.approx(pointwise_cost(a.sys, OMEGA, frd.frdata, w), rel=1e-9)
    # hold the rigid-body constant (B[1, 0]) at its starting value
    fb, fc = start.B == 0, start.C == 0
    fb[1, 0] = True
    held = refine_pointwise(start, frd, fixed=(fb, fc))
    assert held.sys.B[1, 0] == start.B[1, 0]
    assert held.cost[-1] >= ref.cost[-1] * (1 - 1e-9)


def test_pointwise_bad_input():
    true = fused_model()
    frd = noisy_frd(true, 0.0)
    two = SimpleNamespace(omega=OMEGA, frf=np.stack([frd.frdata] * 2))
    with pytest.raises(ValueError, match="one plant"):
        refine_pointwise(true, two)
    with pytest.raises(ValueError, match="data: FRF has 1 outputs x 2 inputs"):
        refine_pointwise(true[:, 0], frd)
    bad = frd.frdata.copy()
    bad[0, 0, 5] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        refine_pointwise(true, SimpleNamespace(omega=OMEGA, frf=bad))
    with pytest.raises(ValueError, match="weight: expected shape"):
        refine_pointwise(true, frd, weight=np.ones(7))
    with pytest.raises(ValueError, match="weight: unknown option"):
        refine_pointwise(true, frd, weight="magnitude")
    with pytest.raises(ValueError, match="fixed: mask shapes"):
        refine_pointwise(true, frd, fixed=(np.zeros((2, 2), bool), np.zeros((1, 10), bool)))
    with pytest.raises(ValueError, match="max_iter"):
        refine_pointwise(true, frd, max_iter=0)
    with pytest.raises(TypeError, match="data"):
        refine_pointwise(true, np.ones((1, 2, 10)))


# ------------------------------------------------------------------------ H2
def dense_grid(poles):
    """Log grid plus fine grids across every resonance, with trapezoid weights."""
    parts = [np.geomspace(10.0, 1e9, 30000)]
    for p in poles:
        wn, sig = abs(p), max(-p.real, 1e-9)
        if p.imag > 0:
            parts.append(wn + sig * np.linspace(-40, 40, 1601))
    w = np.unique(np.concatenate(parts))
    w = w[w > 0]
    q = np.zeros_like(w)
    q[1:] += np.diff(w) / 2
    q[:-1] += np.diff(w) / 2
    return w, q


def flexible_response(w):
    """Stable part of the unfused model, evaluated from the modal parameters."""
    s = 1j * w
    out = np.zeros((1, 2, w.size), complex)
    for wn, z, r in zip(WV, ZV, RV, strict=True):
        out[0, 0] += r / (s**2 + 2 * z * wn * s + wn**2)
    for wn, z, r in zip(WV[1:] * 1.01, ZV[1:] * 1.3, RP, strict=True):
        out[0, 1] += r / (s**2 + 2 * z * wn * s + wn**2)
    return out


def dense_ls_optimum(full, reduced, weight_fun=None):
    """Independent optimum over B̂ (stable rows, free entries) by dense-grid least squares.

    With one output and C picking position in each block, B̂ alone spans every
    model of the given Â, so this convex problem is the optimum over (B̂, Ĉ).
    """
    poles = np.concatenate([np.linalg.eigvals(full.A), np.linalg.eigvals(reduced.A)])
    w, q = dense_grid(poles)
    wt = np.ones(w.size) if weight_fun is None else weight_fun(1j * w)
    g = flexible_response(w)
    a_s, c_s = reduced.A[2:, 2:], reduced.C[:, 2:]
    phi = (c_s[None] @ np.linalg.inv(1j * w[:, None, None] * np.eye(a_s.shape[0]) - a_s))[:, 0]
    b = reduced.B.copy()
    sq = np.sqrt(q / np.pi) * wt
    j_disc = 0.0
    for j in range(2):
        free = reduced.B[2:, j] != 0
        m = sq[:, None] * phi[:, free]
        y = sq * g[0, j]
        mr, yr = np.vstack([m.real, m.imag]), np.concatenate([y.real, y.imag])
        sc = np.linalg.norm(mr, axis=0)
        sol = np.linalg.lstsq(mr / sc, yr, rcond=None)[0] / sc
        b[2:, j][free] = sol
        j_disc += float(np.sum((mr @ sol - yr) ** 2))
    return control.ss(reduced.A, b, reduced.C, reduced.D), j_disc


def test_refine_h2_rigid_body_and_optimum():
    full = unfused_model()
    red = balanced_truncation(full, 10)
    res = refine_h2(full, red)
    j0 = h2_cost(full, red)
    assert np.isfinite(j0) and np.isfinite(res.cost).all()
    assert res.cost[0] == pytest.approx(j0, rel=1e-10)
    assert res.cost[-1] <= res.cost[0]
    assert np.all(np.diff(res.cost) <= 1e-12 * res.cost[0])
    # A unchanged (double pole at 0 kept) and the rigid-body block identical to full's
    np.testing.assert_array_equal(res.sys.A, red.A)
    np.testing.assert_allclose(res.sys.B[:2], full.B[:2], rtol=0, atol=1e-6 * B_RIGID)
    np.testing.assert_array_equal(res.sys.C[:, :2], full.C[:, :2])
    assert h2_cost(full, res.sys) == pytest.approx(res.cost[-1], rel=1e-9)
    # structural zeros of the reduced model stay zero
    assert np.all(res.sys.B[red.B == 0] == 0) and np.all(res.sys.C[red.C == 0] == 0)
    # independent optimum, dense-grid least squares: within 1 % both ways
    indep, j_disc = dense_ls_optimum(full, red)
    j_ind = h2_cost(full, indep)
    assert j_disc == pytest.approx(j_ind, rel=1e-3)  # the grid integrates the H2 cost
    assert res.cost[-1] <= 1.01 * j_ind
    assert j_ind <= 1.01 * res.cost[-1]


def test_refine_h2_weighted_against_integral_and_optimum():
    full = unfused_model()
    red = balanced_truncation(full, 10)
    wc = 2 * np.pi * 2000.0
    wt = control.tf([1.0, 0.0], [1.0, wc])  # high-pass, proper, D = 1

    def wfun(s):
        return s / (s + wc)

    res = refine_h2(full, red, weights=wt)
    assert np.all(np.diff(res.cost) <= 1e-12 * res.cost[0])
    # weighted J_mr (eq. 24) against the frequency integral of |W (G - Ĝ)|²
    poles = np.concatenate([np.linalg.eigvals(full.A), np.linalg.eigvals(red.A)])
    w, q = dense_grid(poles)
    for sys in (red, res.sys):
        e = flexible_response(w) - resp(control.ss(sys.A[2:, 2:], sys.B[2:], sys.C[:, 2:], 0), w)
        ref = float(np.sum(q * np.abs(wfun(1j * w) * e) ** 2) / np.pi)
        assert h2_cost(full, sys, weights=[[wt, wt]]) == pytest.approx(ref, rel=1e-2)
    indep, _ = dense_ls_optimum(full, red, weight_fun=wfun)
    j_ind = h2_cost(full, indep, weights=wt)
    assert res.cost[-1] <= 1.01 * j_ind and j_ind <= 1.01 * res.cost[-1]


def _mimo_case():
    rng = np.random.default_rng(5)
    blocks = [(w, z, rng.standard_normal(2)) for w, z in [(1.0, 0.05), (2.0, 0.04), (2.1, 0.06)]]
    full = modal_model(blocks, ny=2)
    c = full.C.copy()
    c[1, 0::2] = rng.standard_normal(3)
    full = control.ss(full.A, full.B, c, full.D)
    return full, balanced_truncation(full, 4, modal=False)


def _generic_optimum(full, red, weights):
    nb = red.B.size

    def fun(x):
        b, cc = x[:nb].reshape(red.B.shape), x[nb:].reshape(red.C.shape)
        return h2_cost(full, control.ss(red.A, b, cc, red.D), weights=weights)

    x0 = np.concatenate([red.B.ravel(), red.C.ravel()])
    return so.minimize(fun, x0, method="BFGS", options={"gtol": 1e-8, "maxiter": 2000}).fun


def test_refine_h2_mimo_alternating_matches_generic_optimizer():
    full, red = _mimo_case()
    res = refine_h2(full, red, fixed=None, max_iter=500, tol=1e-13)
    assert np.all(np.diff(res.cost) <= 1e-12 * res.cost[0])
    assert res.cost[-1] < 0.97 * res.cost[0]  # the C steps matter here
    j_opt = _generic_optimum(full, red, None)
    assert res.cost[-1] <= 1.01 * j_opt
    assert j_opt <= 1.01 * res.cost[-1]


@pytest.mark.slow
def test_refine_h2_mimo_weighted_per_channel():
    full, red = _mimo_case()
    lp, hp = control.tf([1.0], [0.5, 1.0]), control.tf([1.0, 0.0], [1.0, 1.5])
    weights = [[lp, hp], [hp, control.tf([2.0], [1.0])]]
    res = refine_h2(full, red, weights=weights, fixed=None, max_iter=500, tol=1e-13)
    assert np.all(np.diff(res.cost) <= 1e-12 * res.cost[0])
    j_opt = _generic_optimum(full, red, weights)
    assert res.cost[-1] <= 1.01 * j_opt
    assert j_opt <= 1.01 * res.cost[-1]


def test_refine_h2_bad_input():
    full = unfused_model()
    red = balanced_truncation(full, 10)
    with pytest.raises(ValueError, match="weight is not stable"):
        refine_h2(full, red, weights=control.tf([1.0], [1.0, -1.0]))
    with pytest.raises(ValueError, match="improper"):
        refine_h2(full, red, weights=control.tf([1.0, 0.0, 0.0], [1.0, 1.0]))
    with pytest.raises(ValueError, match=r"weights: expected None, one SISO LTI or a \(1, 2\)"):
        h2_cost(full, red, weights=[[control.tf([1], [1, 1])]])
    with pytest.raises(ValueError, match="reduced: has 1x1 channels"):
        h2_cost(full, red[:, 0])
    b = red.B.copy()
    b[1, 0] *= 1.01  # rigid-body constant no longer matches
    with pytest.raises(ValueError, match="marginal"):
        h2_cost(full, control.ss(red.A, b, red.C, red.D))
    stable_only = control.ss(red.A[2:, 2:], red.B[2:], red.C[:, 2:], red.D)
    with pytest.raises(ValueError, match="marginal"):
        refine_h2(full, stable_only)
    with pytest.raises(ValueError, match="feedthrough"):
        h2_cost(full, control.ss(red.A, red.B, red.C, red.D + 1.0))
    with pytest.raises(ValueError, match="non-finite"):
        refine_h2(full, control.ss(red.A, red.B * np.nan, red.C, red.D))
    with pytest.raises(ValueError, match="tol"):
        refine_h2(full, red, tol=-1.0)


def test_plot_pointwise_refinement_draws_results():
    from ctrl_uncertain.plotting.reduction import plot_pointwise_refinement

    true = fused_model()
    frd = noisy_frd(true, 0.005)
    start = perturbed(true)
    res = refine_pointwise(start, frd)
    fig = plot_pointwise_refinement(res, start=start)
    mag = fig.axes[0]
    lines = {ln.get_label(): ln for ln in mag.get_lines()}
    assert {"data", "refined model", "start model"} <= set(lines)
    np.testing.assert_allclose(lines["refined model"].get_xdata(), OMEGA / (2 * np.pi))
    expected = 20 * np.log10(np.abs(resp(res.sys, OMEGA)[0, 0]))
    np.testing.assert_allclose(lines["refined model"].get_ydata(), expected, atol=1e-9)
    weight_axes = [ax for ax in fig.axes if "weight" in ax.get_ylabel()]
    assert len(weight_axes) == 2  # one per channel
    with pytest.raises(ValueError, match="result: not a pointwise"):
        plot_pointwise_refinement(
            refine_h2(unfused_model(), balanced_truncation(unfused_model(), 10))
        )


def test_pointwise_on_project_batch():
    datasets = pytest.importorskip("ctrl_uncertain.datasets")
    batch, truth = datasets.dual_stage_hdd(n_plants=2, noise=0.005, seed=0)
    listed = truth.plants[1].statespace(listed_only=True)
    rng = np.random.default_rng(0)
    start = control.ss(
        listed.A, listed.B * (1 + 0.2 * rng.standard_normal(listed.B.shape)), listed.C, listed.D
    )
    res = refine_pointwise(start, batch[1])
    f = batch.frf[1]
    j_listed = pointwise_cost(listed, batch.omega, f, 1 / np.abs(f))
    # the listed-mode truth is feasible (same A, zeros, D): the optimum is no worse
    assert res.cost[-1] <= j_listed * (1 + 1e-9)
    assert res.cost[-1] < 0.5 * res.cost[0]
    assert np.all(res.sys.B[listed.B == 0] == 0)
