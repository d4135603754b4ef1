"""Balanced truncation with a rigid-body mode, Hankel singular values, modal form."""

import control
import numpy as np
import pytest

from ctrl_uncertain.reduction.h2 import controllability_gramian, observability_gramian
from ctrl_uncertain.reduction.truncation import (
    balanced_truncation,
    hankel_singular_values,
    modal_form,
)

WV = np.array([3.3e4, 5.6e4, 9.4e4, 1.45e5])
ZV = np.array([0.02, 0.015, 0.03, 0.01])
RV = np.array([-4e8, 6e8, -1.5e9, 2e9])
RP = np.array([2e9, -5e9, 8e9])
B_RIGID = 2e9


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


def unfused_model():
    """16 states: rigid + 4 VCM modes, the 3 shared modes identified again for PZT."""
    blocks = [(0.0, 0.0, [B_RIGID, 0.0])]
    blocks += [(w, z, [r, 0.0]) for w, z, r in zip(WV, ZV, RV, strict=True)]
    blocks += [(w * 1.01, z * 1.3, [0.0, r]) for w, z, r in zip(WV[1:], ZV[1:], RP, strict=True)]
    return modal_model(blocks)


def rand_similar(sys, seed=0, spread=0.3):
    rng = np.random.default_rng(seed)
    n = sys.nstates
    sc = np.ones(n)
    sc[1::2] = np.sqrt(np.abs(sys.A[1::2, 0::2].diagonal())) + 1.0
    t = np.diag(sc) @ (np.eye(n) + spread * rng.standard_normal((n, n)))
    ti = np.linalg.inv(t)
    return control.ss(ti @ sys.A @ t, ti @ sys.B, sys.C @ t, sys.D)


def freq_resp(sys, w):
    """Independent evaluation of C (jωI - A)^-1 B + D on a balanced realization."""
    a, b, c = sys.A, sys.B, sys.C
    d = np.ones(a.shape[0])
    d[1::2] = np.maximum(np.abs(np.diag(a, -1))[::2] ** 0.5, 1.0) if a.shape[0] % 2 == 0 else 1.0
    ab, bb, cb = a / d[:, None] * d[None, :], b / d[:, None], c * d[None, :]
    n = a.shape[0]
    x = np.linalg.solve(1j * w[:, None, None] * np.eye(n) - ab[None], bb[None])
    return np.moveaxis(cb[None] @ x, 0, -1) + sys.D[..., None]


W = np.geomspace(2e3, 2e6, 3000)


def test_hsv_match_gramians():
    g = unfused_model()
    hsv = hankel_singular_values(g)
    assert hsv.size == 14  # rigid body excluded
    stab = control.ss(g.A[2:, 2:], g.B[2:], g.C[:, 2:], g.D)
    p, q = controllability_gramian(stab), observability_gramian(stab)
    ref = np.sort(np.sqrt(np.abs(np.linalg.eigvals(p @ q))))[::-1]
    np.testing.assert_allclose(hsv, ref, rtol=1e-6)
    assert np.all(np.diff(hsv) <= 0)


def test_balanced_truncation_keeps_rigid_body_and_error_bound():
    g = unfused_model()
    red, hsv = balanced_truncation(g, 10, return_hsv=True)
    assert red.nstates == 10
    # rigid body kept exactly: canonical block first, same modal constants
    np.testing.assert_array_equal(red.A[:2, :2], [[0.0, 1.0], [0.0, 0.0]])
    np.testing.assert_array_equal(red.B[:2], [[0.0, 0.0], [B_RIGID, 0.0]])
    assert np.max(np.linalg.eigvals(red.A[2:, 2:]).real) < 0
    # H∞ error bound of balanced truncation: ‖G - G_r‖∞ <= 2 Σ discarded σ_i
    err = freq_resp(g, W) - freq_resp(red, W)
    bound = 2 * hsv[8:].sum()
    assert np.max(np.abs(err)) <= bound * (1 + 1e-6)
    # and the error is not trivially small: the bound is within a factor 20
    assert np.max(np.abs(err)) > bound / 20


def test_balanced_truncation_full_order_is_exact_and_any_realization():
    g = unfused_model()
    g2 = rand_similar(g, seed=4)
    red = balanced_truncation(g2, 10)
    ref = balanced_truncation(g, 10)
    rel = np.abs(freq_resp(red, W) - freq_resp(ref, W)) / np.abs(freq_resp(g, W))
    assert np.max(rel) < 1e-6
    full = balanced_truncation(g, 16, modal=False)
    rel = np.abs(freq_resp(full, W) - freq_resp(g, W)) / np.abs(freq_resp(g, W))
    assert np.max(rel) < 1e-9


def test_balanced_truncation_bad_order():
    g = unfused_model()
    with pytest.raises(ValueError, match="order: must be between"):
        balanced_truncation(g, 17)
    with pytest.raises(ValueError, match="order: must be >= 1"):
        balanced_truncation(g, 0)
    with pytest.raises(ValueError, match="marginal/unstable part of sys has 2 states"):
        balanced_truncation(g, 1)
    with pytest.raises(ValueError, match="order: expected an integer"):
        balanced_truncation(g, 2.5)
    bad = control.ss(g.A, g.B * np.nan, g.C, g.D)
    with pytest.raises(ValueError, match="non-finite"):
        balanced_truncation(bad, 4)


def test_modal_form_transfer_function_and_uniqueness():
    g = unfused_model()
    ref = freq_resp(g, W)
    m1 = modal_form(rand_similar(g, seed=1))
    m2 = modal_form(rand_similar(g, seed=2))
    m0 = modal_form(g)
    rel = np.max(np.abs(freq_resp(m1, W) - ref) / np.abs(ref).max(axis=-1, keepdims=True))
    assert rel < 1e-10
    for x in "ABCD":
        x0, x1, x2 = (np.asarray(getattr(m, x)) for m in (m0, m1, m2))
        scale = max(np.max(np.abs(x0)), 1e-300)
        assert np.max(np.abs(x1 - x0)) <= 1e-8 * scale, x
        assert np.max(np.abs(x2 - x0)) <= 1e-8 * scale, x
    # canonical structure: sorted ωn, C picks position, pure modes have B row 1 = 0
    wn = np.sqrt(-m0.A[1::2, 0::2].diagonal())
    assert np.all(np.diff(wn) > 0) and wn[0] == 0
    np.testing.assert_array_equal(m0.C, np.tile([1.0, 0.0], 8)[None])
    assert np.max(np.abs(m0.B[0::2])) <= 1e-8 * np.max(np.abs(m0.B))
    np.testing.assert_array_equal(m0.A[0::2, 1::2].diagonal(), np.ones(8))


def test_modal_form_mode_with_numerator_zero():
    # (α s + β) / (s² + 2ζωn s + ωn²): B row 1 = α, row 2 = β - 2ζωn α
    wn, z, al, be = 5e4, 0.02, 3e4, 7e9
    g = control.ss(control.tf([al, be], [1, 2 * z * wn, wn**2]))
    m = modal_form(g)
    np.testing.assert_allclose(m.A, [[0, 1], [-(wn**2), -2 * z * wn]], rtol=1e-12)
    np.testing.assert_allclose(m.B.ravel(), [al, be - 2 * z * wn * al], rtol=1e-9)
    np.testing.assert_array_equal(m.C, [[1.0, 0.0]])


def test_modal_form_real_poles_and_errors():
    g = control.ss(control.tf([2.0, 3.0], [1.0, 5.0, 4.0]))  # poles -1, -4
    m = modal_form(g)
    np.testing.assert_allclose(np.diag(m.A), [-1.0, -4.0])
    np.testing.assert_array_equal(m.C, [[1.0, 1.0]])
    w = np.geomspace(0.1, 100, 50)
    np.testing.assert_allclose(m(1j * w), g(1j * w), rtol=1e-12)
    # repeated (defective) pole
    with pytest.raises(ValueError, match="repeated poles"):
        modal_form(control.ss([[-1.0, 1.0], [0.0, -1.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0]]))
    # two identical modes on different inputs
    blocks = [(5e4, 0.01, [1e9, 0.0]), (5e4, 0.01, [0.0, 1e9])]
    with pytest.raises(ValueError, match="repeated poles"):
        modal_form(modal_model(blocks))
    # two separate integrators are not a rigid-body block
    with pytest.raises(ValueError, match="integrators"):
        modal_form(control.ss(np.zeros((2, 2)), np.eye(2), np.ones((1, 2)), np.zeros((1, 2))))
    # a mode invisible at the output has no canonical normalisation
    with pytest.raises(ValueError, match="unobservable"):
        modal_form(control.ss([[0, 1], [-1e8, -1e2]], [[0], [1e8]], [[0, 0]], [[0]]))


def test_plot_reduction_draws_three_models():
    from ctrl_uncertain.plotting.reduction import plot_reduction
    from ctrl_uncertain.reduction import refine_h2

    g = unfused_model()
    red = balanced_truncation(g, 10)
    ref = refine_h2(g, red).sys
    w = 2 * np.pi * np.geomspace(200.0, 30e3, 500)
    fig = plot_reduction(g, red, ref, omega=w)
    assert len(fig.axes) == 4  # VCM and PZT columns; magnitudes, then errors
    err = fig.axes[2].get_lines()
    full = freq_resp(g, w)[0, 0]
    for ln, sys in zip(err, (red, ref), strict=True):
        expected = 20 * np.log10(np.abs(freq_resp(sys, w)[0, 0] - full) / np.abs(full))
        np.testing.assert_allclose(ln.get_ydata(), expected, atol=1e-6)
    lines = fig.axes[0].get_lines()
    assert [ln.get_label() for ln in lines] == [
        "full (16 states)",
        "balanced truncation (10 states)",
        "H2-refined (10 states)",
    ]
    for ln, sys in zip(lines, (g, red, ref), strict=True):
        expected = 20 * np.log10(np.abs(freq_resp(sys, w)[0, 0]))
        np.testing.assert_allclose(ln.get_ydata(), expected, atol=1e-8)
        np.testing.assert_allclose(ln.get_xdata(), w / (2 * np.pi))
