"""Tests of ctrl_uncertain.uncertainty.characterize (paper eqs. 32-46) and Figs. 7-8."""

import importlib

import numpy as np
import pytest
from scipy.optimize import minimize

from ctrl_uncertain.uncertainty.characterize import (
    characterize,
    reduce_dimension,
    scalar_characterization,
    vectorial_characterization,
)


def fig7_points(n=40, seed=0):
    """Paper Fig. 7 style: two correlated parameters spanning [-1, 1] x [-1, 1]."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(-1, 1, n)
    pts = np.c_[t, 0.8 * t + rng.uniform(-0.2, 0.2, n)]
    pts = np.vstack([pts, [[-1, -1], [1, 1]]])
    return pts


# the package re-exports the function `characterize`, which shadows the submodule attribute
chmod = importlib.import_module("ctrl_uncertain.uncertainty.characterize")


def containment(V, qbar, M):
    return np.max(np.abs(np.linalg.solve(M, (np.asarray(V) - qbar).T)))


# ----------------------------------------------------------------- scalar, eq. 36
def test_scalar_matches_max_min_and_unpacks():
    rng = np.random.default_rng(1)
    V = rng.normal(size=(9, 4)) * [1e-2, 1.0, 1e6, 1e10]
    V[:, 2] = 3.5e6  # does not vary
    res = scalar_characterization(V)
    qbar, M = res  # DESIGN API: two values
    assert np.allclose(qbar, (V.max(0) + V.min(0)) / 2, rtol=1e-15)
    expected = (V.max(0) - V.min(0)) / 2
    assert np.array_equal(np.diag(M)[[0, 1, 3]], expected[[0, 1, 3]])
    assert np.count_nonzero(M - np.diag(np.diag(M))) == 0
    assert res.fixed.tolist() == [False, False, True, False]
    assert M[2, 2] == 0.0
    # every plant inside the box
    assert np.all(np.abs(V - qbar) <= np.diag(M) * (1 + 1e-12) + 1e-300)


@pytest.mark.parametrize(
    "V, match",
    [
        ([1.0, 2.0], "2-d"),
        (np.zeros((0, 3)), "at least one plant"),
        ([[1.0, np.nan]], "non-finite"),
    ],
)
def test_scalar_bad_input(V, match):
    with pytest.raises(ValueError, match=match):
        scalar_characterization(V)


# ----------------------------------------------------------------- vectorial, eqs. 37-38
def brute_force_symmetric_logdet(X):
    """Independent formulation: Z = t R(θ) diag(1, r) R(θ)ᵀ; for fixed (θ, r) the best t
    makes the widest row range of Z x_j equal to 2 (then p = mid-range)."""

    def neg_logdet(par):
        th, logr = par
        R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        Z0 = R @ np.diag([1.0, np.exp(logr)]) @ R.T
        proj = X @ Z0
        t = 2.0 / np.max(proj.max(0) - proj.min(0))
        return -np.log(np.linalg.det(t * Z0))

    grid = [(th, lr) for th in np.linspace(0, np.pi, 181) for lr in np.linspace(-4, 4, 81)]
    best = min(grid, key=neg_logdet)
    opt = minimize(
        neg_logdet, best, method="Nelder-Mead", options={"xatol": 1e-10, "fatol": 1e-12}
    )
    return -opt.fun


def brute_force_general_area(X):
    """Smallest area over all parallelograms (any M): normals at angles a, b; area = w_a w_b /
    |sin(a - b)| with w the data widths along the normals."""
    ang = np.linspace(0, np.pi, 721)
    normals = np.c_[np.cos(ang), np.sin(ang)]
    proj = X @ normals.T
    width = proj.max(0) - proj.min(0)
    sin = np.abs(np.sin(ang[:, None] - ang[None, :]))
    with np.errstate(divide="ignore"):
        area = np.where(sin > 1e-9, np.outer(width, width) / np.where(sin > 0, sin, 1), np.inf)
    return area.min()


def test_vectorial_fig7_contains_and_beats_box():
    V = fig7_points()
    qbar, M = vectorial_characterization(V)
    assert containment(V, qbar, M) <= 1 + 1e-9
    _, Mb = scalar_characterization(V)
    assert abs(np.linalg.det(M)) < 0.5 * np.linalg.det(Mb)  # much less conservative


def test_vectorial_matches_brute_force_fig7():
    V = fig7_points()
    res = vectorial_characterization(V, normalize=False)
    X = V - 0.5 * (V.max(0) + V.min(0))
    best = brute_force_symmetric_logdet(X)
    assert np.linalg.slogdet(res.Z)[1] == pytest.approx(best, abs=1e-6)
    assert np.allclose(res.M, res.M.T, atol=1e-12)  # symmetric in given coordinates
    # a symmetric M is a restriction: never below the smallest parallelogram of any shape
    area = 4 * abs(np.linalg.det(res.M))
    assert area >= brute_force_general_area(X) * (1 - 1e-3)


def test_vectorial_scale_invariant_when_normalized():
    rng = np.random.default_rng(3)
    base = rng.normal(size=(12, 3)) @ rng.normal(size=(3, 3))
    scale = np.array([1e-2, 1.0, 1e10])
    offset = np.array([5.0, -1.0, 3e10])
    r1 = vectorial_characterization(base)
    r2 = vectorial_characterization(base * scale + offset)
    assert containment(base * scale + offset, *r2) <= 1 + 1e-9
    assert r2.log_volume == pytest.approx(r1.log_volume + np.log(scale).sum(), abs=1e-6)
    assert np.allclose(r2.M, scale[:, None] * r1.M, rtol=1e-5, atol=0)
    _, Mb = scalar_characterization(base * scale + offset)
    assert r2.log_volume <= np.linalg.slogdet(Mb)[1] + 1e-9


def test_vectorial_hdd_scales_contains_and_beats_box():
    rng = np.random.default_rng(4)
    common = rng.uniform(-1, 1, (15, 1))
    nominal = np.array([1e-2, 3.0, 2e4, 8e9, 1.2e10])
    V = nominal * (1 + 0.05 * common + 0.01 * rng.normal(size=(15, 5)))
    res = vectorial_characterization(V)
    assert containment(V, *res) <= 1 + 1e-9
    assert res.max_violation <= 1e-9
    _, Mb = scalar_characterization(V)
    assert res.log_volume <= np.linalg.slogdet(Mb)[1]


def test_scs_agrees_with_clarabel():
    V = fig7_points()
    a = vectorial_characterization(V, solver="CLARABEL")
    b = vectorial_characterization(V, solver="SCS")
    assert b.solver == "SCS" and a.solver == "CLARABEL"
    assert b.log_volume == pytest.approx(a.log_volume, abs=1e-3)
    assert containment(V, *b) <= 1 + 1e-9


def test_fallback_to_scs_with_warning(monkeypatch):
    real = chmod._solve_logdet

    def broken(X, solver):
        if solver == "CLARABEL":
            raise RuntimeError("CLARABEL returned status 'solver_error'")
        return real(X, solver)

    monkeypatch.setattr(chmod, "_solve_logdet", broken)
    with pytest.warns(RuntimeWarning, match="trying SCS"):
        res = vectorial_characterization(fig7_points())
    assert res.solver == "SCS"


def test_every_solver_fails(monkeypatch):
    def broken(X, solver):
        raise RuntimeError(f"{solver} returned status 'infeasible'")

    monkeypatch.setattr(chmod, "_solve_logdet", broken)
    with pytest.warns(RuntimeWarning), pytest.raises(ValueError, match="every solver failed"):
        vectorial_characterization(fig7_points())


@pytest.mark.parametrize(
    "V, match",
    [
        (np.random.default_rng(0).normal(size=(3, 3)), "cannot span"),
        (np.c_[np.arange(6.0), 2 * np.arange(6.0) + 1], "1-dimensional affine set"),
        (np.c_[np.arange(6.0), np.full(6, 2.0), np.arange(6.0) ** 2], "do not vary"),
    ],
)
def test_vectorial_unbounded_detected(V, match):
    with pytest.raises(ValueError, match=match) as info:
        vectorial_characterization(V)
    assert "reduce_dimension" in str(info.value) or "characterize" in str(info.value)


def test_vectorial_bad_solver():
    with pytest.raises(ValueError, match="solver"):
        vectorial_characterization(fig7_points(), solver="MOSEK")


# ----------------------------------------------------------------- reduction, eqs. 39-43
def test_cost_curve_matches_direct_projection():
    rng = np.random.default_rng(5)
    Y = rng.normal(size=(10, 6)) @ np.diag([5, 3, 1, 0.3, 0.1, 0.01]) + 2.0
    for k in range(1, 7):
        red = reduce_dimension(Y, k)
        Yhat = red.reconstruct(red.project(Y))
        assert red.cost_curve[k] == pytest.approx(np.sqrt(np.sum((Y - Yhat) ** 2)), rel=1e-10)
        assert np.allclose(red.basis.T @ red.basis, np.eye(k), atol=1e-12)
    red = reduce_dimension(Y, 1)
    assert red.cost_curve[0] == pytest.approx(np.sqrt(np.sum((Y - Y.mean(0)) ** 2)))
    assert red.cost_curve.shape == (7,)
    assert np.all(np.diff(red.cost_curve) <= 1e-12)


def test_reduction_is_optimal_against_random_subspaces():
    rng = np.random.default_rng(6)
    Y = rng.normal(size=(12, 5)) @ rng.normal(size=(5, 5))
    red = reduce_dimension(Y, 2)
    for _ in range(50):
        Q, _ = np.linalg.qr(rng.normal(size=(5, 2)))
        W = Y - Y.mean(0)
        cost = np.sqrt(np.sum((W - W @ Q @ Q.T) ** 2))
        assert cost >= red.cost_curve[2] - 1e-12


def test_project_reconstruct_shapes_and_errors():
    Y = np.random.default_rng(7).normal(size=(6, 3))
    red = reduce_dimension(Y, 3)
    assert np.allclose(red.reconstruct(red.project(Y)), Y, atol=1e-12)
    assert red.project(Y[0]).shape == (3,)
    with pytest.raises(ValueError, match="q: expected shape"):
        red.project(np.ones(4))
    with pytest.raises(ValueError, match="q2: expected shape"):
        red.reconstruct(np.ones((2, 2)))


@pytest.mark.parametrize("k, match", [(0, "must be >= 1"), (4, "must be <="), (1.5, "integer")])
def test_reduce_dimension_bad_k(k, match):
    with pytest.raises(ValueError, match=match):
        reduce_dimension(np.random.default_rng(0).normal(size=(3, 5)), k)


# ----------------------------------------------------------------- methodology, eqs. 44-46
def batch_parameters(n=15, m=20, seed=8):
    rng = np.random.default_rng(seed)
    nominal = 10.0 ** rng.uniform(-2, 10, m)
    loads = rng.normal(size=(2, m)) * 0.05
    factors = rng.uniform(-1, 1, (n, 2))
    V = nominal * (1 + factors @ loads + 0.002 * rng.normal(size=(n, m)))
    V[:, 3] = nominal[3]  # a fixed entry (like the 1s of the companion form)
    return V


def test_characterize_all_directions_reproduces_every_plant():
    V = batch_parameters()
    ch = characterize(V)
    assert ch.rank == 14 and ch.n_params == 14
    assert ch.fixed[3] and ch.fixed.sum() == 1
    assert np.all(ch.G[3] == 0) and ch.q0[3] == V[0, 3]
    assert np.max(np.abs(ch.deltas)) <= 1 + 1e-9
    rel = np.abs(ch(ch.deltas) - V) / np.abs(V)
    assert rel.max() < 1e-9


def test_characterize_matches_eq46_independently():
    V = batch_parameters()
    k = 3
    ch = characterize(V, n_params=k)
    # recompute eqs. 36, 44, 39-43, 45 by hand
    qbar = (V.max(0) + V.min(0)) / 2
    m = (V.max(0) - V.min(0)) / 2
    free = m > 0
    Y = (V[:, free] - qbar[free]) / m[free]
    ybar = Y.mean(0)
    U = np.linalg.svd((Y - ybar).T, full_matrices=False)[0][:, :k]
    v2 = (Y - ybar) @ U
    q2, M2 = ch.vectorial
    assert containment(v2, q2, M2) <= 1 + 1e-9
    q0 = qbar[free] + m[free] * ybar + m[free] * (U @ q2)
    G = (m[free][:, None] * U) @ M2
    # the SVD basis is defined up to sign: compare sign-invariant quantities
    assert np.allclose(ch.q0[free], q0, rtol=1e-10)
    assert np.allclose(ch.G[free] @ ch.G[free].T, G @ G.T, rtol=1e-8, atol=0)
    # the approximation error in normalised coordinates is J_k (eq. 41)
    approx = (ch(ch.deltas)[:, free] - qbar[free]) / m[free]
    assert np.sqrt(np.sum((approx - Y) ** 2)) == pytest.approx(ch.cost_curve[k], rel=1e-8)


def test_characterize_errors():
    V = batch_parameters()
    with pytest.raises(ValueError, match="n_params: 15 exceeds"):
        characterize(V, n_params=15)
    with pytest.raises(ValueError, match="n_params"):
        characterize(V, n_params=0)
    with pytest.raises(ValueError, match="no parameter varies"):
        characterize(np.ones((4, 3)))
    with pytest.raises(ValueError, match="delta"):
        characterize(V, n_params=2)(np.ones(3))


# ----------------------------------------------------------------- figures 7-8
def test_fig7_and_fig8_contents():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ctrl_uncertain.plotting.uncertainty import plot_characterization_2d, plot_cost_curve

    V = fig7_points()
    fig = plot_characterization_2d(V)
    lines = fig.axes[0].get_lines()
    box = lines[0].get_xydata()
    assert np.allclose(np.unique(box[:, 0]), [V[:, 0].min(), V[:, 0].max()])
    texts = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert len(texts) == 4 and "paper's SDP" in texts[1] and "exact minimum" in texts[2]
    # the exact minimum-area parallelogram is never larger than the SDP's (a restriction)
    sdp, exact = (float(t.rsplit("area ", 1)[1]) for t in texts[1:3])
    assert exact <= sdp * (1 + 1e-3)
    plt.close(fig)
    red = reduce_dimension(V, 1)
    fig = plot_cost_curve(red, mark=1)
    assert fig.axes[0].get_yscale() == "log"
    assert np.allclose(fig.axes[0].get_lines()[0].get_ydata(), red.cost_curve[red.cost_curve > 0])
    plt.close(fig)
    with pytest.raises(ValueError, match="2 parameters"):
        plot_characterization_2d(np.ones((4, 3)))


def test_bad_rtol():
    with pytest.raises(ValueError, match="rtol"):
        vectorial_characterization(fig7_points(), rtol=0)
    with pytest.raises(ValueError, match="rtol"):
        characterize(fig7_points(), rtol=2.0)
