import warnings

import numpy as np
import pytest

from ctrl_uncertain.modal.circle import (
    circle_fit_mode,
    fit_circle,
    rigid_body_constant,
    sweep_rate,
)


def _arc_radius_bias(method, arc, noise, n_trials=2000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, arc, 15)
    noise_pts = rng.standard_normal((n_trials, 15)) + 1j * rng.standard_normal((n_trials, 15))
    pts = np.exp(1j * t)[None] + noise * 2.0 * noise_pts / np.sqrt(2)
    return np.mean([fit_circle(p, method)[1] - 1.0 for p in pts])


def test_exact_circle_all_methods():
    t = np.linspace(0.3, 2.0, 12)
    pts = (3e-2 - 1e-1j) + 5e-2 * np.exp(1j * t)
    for method in ("hyper", "taubin", "kasa"):
        c, r = fit_circle(pts, method)
        assert abs(c - (3e-2 - 1e-1j)) < 1e-12 and r == pytest.approx(5e-2, rel=1e-12)


def test_hyper_is_unbiased_where_kasa_is_not():
    """notes/findings.md: 67 deg arc at 2 % noise, Kåsa radius −14 %, Hyper ~+1.7 %."""
    kasa = _arc_radius_bias("kasa", np.radians(67), 0.02)
    hyper = _arc_radius_bias("hyper", np.radians(67), 0.02)
    taubin = _arc_radius_bias("taubin", np.radians(67), 0.02)
    assert kasa < -0.10
    assert abs(hyper) < 0.03 and abs(taubin) < 0.03
    # on a half circle Hyper is essentially unbiased
    assert abs(_arc_radius_bias("hyper", np.pi, 0.05)) < 0.003


def test_structural_damping_recovers_parameters():
    """Eq. 2 (structural damping) gives an exact circle: eqs. 3–5 recover wn, η, b0."""
    wn, eta = 3.8e4, 0.03
    omega = np.linspace(0.9 * wn, 1.1 * wn, 2000)
    for b0 in (1.5e9, -1.2e8):
        g = b0 / (wn**2 - omega**2 + 1j * eta * wn**2) + 0.4 - 0.01j
        fit = circle_fit_mode(omega, g, data_omega=omega[::20])
        assert fit.wn == pytest.approx(wn, rel=1e-7)
        assert fit.eta == pytest.approx(eta, rel=2e-5)
        assert fit.b0 == pytest.approx(b0, rel=2e-5)
        assert fit.zeta == pytest.approx(eta / 2, rel=2e-5)
        assert fit.residual < 1e-10
        assert np.degrees(fit.arc_span) > 200
        assert fit.n_data_points > 0


def test_viscous_mode_small_bias():
    wn, zeta, b0 = 6.4e4, 0.008, -3e8
    omega = np.linspace(0.95 * wn, 1.05 * wn, 2000)
    g = b0 / (-(omega**2) + 2j * zeta * wn * omega + wn**2)
    fit = circle_fit_mode(omega, g)
    assert fit.wn == pytest.approx(wn, rel=1e-4)
    assert fit.zeta == pytest.approx(zeta, rel=2e-3)
    assert fit.b0 == pytest.approx(b0, rel=2e-3)


def test_sweep_rate_of_known_angle():
    omega = np.linspace(1.0, 2.0, 11)
    w_mid, gamma = sweep_rate(omega, 3.0 * omega**2)
    np.testing.assert_allclose(gamma, 3.0)
    assert np.all((w_mid > omega[:-1]) & (w_mid < omega[1:]))


def test_no_resonance_in_band():
    omega = np.linspace(1e3, 2e3, 400)
    g = 1e9 / (1j * omega) ** 2
    with pytest.raises(ValueError, match="no resonance"):
        circle_fit_mode(omega, g)


def test_poorly_resolved_mode_warns():
    wn, eta = 3e4, 0.02
    omega = np.linspace(wn * (1 - 0.3 * eta), wn * 1.2, 500)  # band starts past the arc
    g = 1e9 / (wn**2 - omega**2 + 1j * eta * wn**2)
    with pytest.warns(UserWarning, match="poorly resolved"):
        circle_fit_mode(omega, g)


def test_rigid_body_constant_removes_static_compliance():
    omega = 2 * np.pi * np.linspace(100, 1500, 300)
    s = 1j * omega
    g = 2e9 / s**2 + 4e8 / (s**2 + 2 * 0.03 * 2.76e4 * s + 2.76e4**2)
    b0, c = rigid_body_constant(omega, g)
    assert b0 == pytest.approx(2e9, rel=1e-3)
    # a constant alone picks up ~(f/f1)^2 of the flexible mode
    naive = np.mean((-(omega**2) * g).real)
    assert abs(naive / 2e9 - 1) > 10 * abs(b0 / 2e9 - 1)
    assert c == pytest.approx(4e8 / 2.76e4**2, rel=0.15)  # also absorbs the ω⁴ term


def test_bad_input():
    with pytest.raises(ValueError, match="at least 3"):
        fit_circle([1, 2j])
    with pytest.raises(ValueError, match="method"):
        fit_circle([1, 2j, 3], "pratt2")
    with pytest.raises(ValueError, match="collinear|no circle"):
        fit_circle([0, 1, 2, 3])
    with pytest.raises(ValueError, match="non-finite"):
        fit_circle([0, 1, np.nan])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("default", DeprecationWarning)  # the dependencies' own
        with pytest.raises(ValueError, match="at least 8"):
            circle_fit_mode(np.arange(1.0, 6.0), np.ones(5))
