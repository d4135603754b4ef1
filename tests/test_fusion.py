import numpy as np
import pytest

from ctrl_uncertain.modal.circle import circle_fit_mode
from ctrl_uncertain.modal.fusion import fuse_circle_fits, tangential_variance


def _mode(omega, wn, eta, b0):
    return b0 / (wn**2 - omega**2 + 1j * eta * wn**2)


def test_fusion_weights_follow_radius_and_noise():
    wn, eta = 3.8e4, 0.03
    omega = np.linspace(0.9 * wn, 1.1 * wn, 1500)
    g_small, g_big = _mode(omega, wn, eta, -1.2e8), _mode(omega, wn, eta, 1.5e9)
    fits = [circle_fit_mode(omega, g_small), circle_fit_mode(omega, g_big)]
    fused = fuse_circle_fits(fits, [1.0, 1.0])
    # equal noise: weights ∝ R² (eq. 8); the PZT-like big circle dominates (Fig. 4)
    ratio = (fits[1].radius / fits[0].radius) ** 2
    assert fused.weights[1] / fused.weights[0] == pytest.approx(ratio, rel=1e-12)
    assert fused.wn == pytest.approx(wn, rel=1e-7)
    assert fused.eta == pytest.approx(eta, rel=2e-5)
    np.testing.assert_allclose(fused.b0, [-1.2e8, 1.5e9], rtol=2e-5)


def test_fusion_is_inverse_variance_average():
    """Eq. 10 against a direct computation on perturbed angle data."""
    wn, eta = 3e4, 0.02
    omega = np.linspace(0.95 * wn, 1.05 * wn, 800)
    f1 = circle_fit_mode(omega, _mode(omega, wn, eta, 1e9))
    f2 = circle_fit_mode(omega, _mode(omega, wn * 1.001, eta * 1.1, 3e8))
    var = [2e-6, 5e-7]
    fused = fuse_circle_fits([f1, f2], var)
    common = np.intersect1d(f1.omega, f2.omega)
    d1 = np.diff(f1.theta[np.searchsorted(f1.omega, common)])
    d2 = np.diff(f2.theta[np.searchsorted(f2.omega, common)])
    w1, w2 = f1.radius**2 / var[0], f2.radius**2 / var[1]
    expected = (w1 * d1 + w2 * d2) / (w1 + w2)
    np.testing.assert_allclose(fused.gamma, expected / np.diff(common**2), rtol=1e-12)


def test_tangential_variance_ignores_radial_error():
    center = 1.0 + 1.0j
    nominal = center + 2.0 * np.exp(1j * np.linspace(0, 3, 1000))
    radial = (nominal - center) / 2.0
    rng = np.random.default_rng(0)
    e_t = 1e-3 * rng.standard_normal(1000)
    data = nominal + radial * (5e-3 * rng.standard_normal(1000)) + 1j * radial * e_t
    assert tangential_variance(data, nominal, center) == pytest.approx(np.mean(e_t**2), rel=1e-9)


def test_bad_input():
    omega = np.linspace(2.9e4, 3.1e4, 300)
    fit = circle_fit_mode(omega, _mode(omega, 3e4, 0.02, 1e9))
    with pytest.raises(ValueError, match="one variance per"):
        fuse_circle_fits([fit, fit], [1.0])
    with pytest.raises(ValueError, match="positive"):
        fuse_circle_fits([fit, fit], [1.0, 0.0])
    with pytest.raises(ValueError, match="matching"):
        tangential_variance(np.ones(3), np.ones(4), 0j)
