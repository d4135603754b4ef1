"""Exact and affine ZOH discretisation of an uncertain model with a computation delay."""

import control
import numpy as np
import pytest
import scipy.signal as ss

import ctrl_uncertain as cu
from ctrl_uncertain.uncertainty import (
    UncertainStateSpace,
    c2d_delay,
    c2d_exact,
    c2d_uncertain,
    discretization_error,
)


def _plant():
    """Rigid body on input 0, one resonance on both inputs, a feedthrough on input 1."""
    A = np.array(
        [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0, 0, 0, 1.0], [0, 0, -400.0, -4.0]]
    )
    B = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 0.0], [30.0, 80.0]])
    C = np.array([[1.0, 0.0, 1.0, 0.0]])
    D = np.array([[0.0, 0.05]])
    g = control.ss(A, B, C, D, inputs=["vcm", "pzt"], outputs=["y"])
    ranges = {("A", 3, 2): (-440.0, -360.0), ("B", 3, 1): (70.0, 90.0), ("D", 0, 1): (0.04, 0.06)}
    return g, UncertainStateSpace.from_ranges(g, ranges)


def _simulate_fine(sys, Ts, N, d, u):
    """Independent truth: continuous simulation (scipy lsim, ZOH on a fine grid h = Ts/N)
    of the input held over each sample and delayed by d fine steps, sampled every Ts."""
    k, nu = u.shape
    i = np.arange(k * N)
    j = (i - d) // N  # index of the held sample acting at fine step i (after the delay)
    uf = np.where((j >= 0)[:, None], u[np.clip(j, 0, None)], 0.0)
    lti = ss.StateSpace(sys.A, sys.B, sys.C, sys.D)
    _, y, _ = ss.lsim(lti, uf, i * (Ts / N), interp=False)
    return np.atleast_2d(y.T).T[::N]


@pytest.mark.parametrize("d", [0, 1, 2, 4, 5, 10])
def test_delay_matches_fine_simulation(d):
    g, _ = _plant()
    Ts, N = 0.02, 4
    rng = np.random.default_rng(d)
    u = rng.standard_normal((60, 2))
    truth = _simulate_fine(g, Ts, N, d, u)
    gd = c2d_delay(g, Ts, delay=d * Ts / N)
    _, y = control.forced_response(gd, np.arange(60) * Ts, u.T)
    np.testing.assert_allclose(
        np.atleast_2d(y).T, truth, rtol=1e-9, atol=1e-9 * np.abs(truth).max()
    )
    m, frac = divmod(d, N)
    assert gd.nstates == g.nstates + 2 * (m + (frac > 0))


def test_no_delay_and_whole_sample_delay_against_control():
    g, _ = _plant()
    Ts = 0.01
    ref = control.c2d(g, Ts, method="zoh")
    gd = c2d_delay(g, Ts)
    for m in ("A", "B", "C", "D"):
        np.testing.assert_allclose(getattr(gd, m), getattr(ref, m), rtol=1e-12, atol=1e-14)
    # tau = 2 Ts: G_d(z) z^-2 at points of the unit circle
    g2 = c2d_delay(g, Ts, delay=2 * Ts)
    for w in (3.0, 40.0, 250.0):
        z = np.exp(1j * w * Ts)
        np.testing.assert_allclose(g2(z), ref(z) * z**-2, rtol=1e-10)


def test_first_order_closed_form_with_fractional_delay():
    """G = b/(s + a), a = 2 + 0.5 δ: Φ, Γ0, Γ1 and their δ-derivatives in closed form."""
    a0, da, b, Ts, eps = 2.0, 0.5, 3.0, 0.1, 0.03
    S1 = np.zeros((2, 2))
    S1[0, 0] = -da
    u = UncertainStateSpace(control.ss(-a0, b, 1.0, 0.0), [S1])
    ud = c2d_uncertain(u, Ts, delay=eps)  # m = 0, states (x, u_{k-1})

    def parts(a):
        phi = np.exp(-a * Ts)
        g0 = b * (1 - np.exp(-a * (Ts - eps))) / a
        g = b * (1 - np.exp(-a * Ts)) / a
        return phi, g0, g - g0

    def dparts(a):  # d/da of (Φ, Γ0, Γ1)
        phi = -Ts * np.exp(-a * Ts)

        def dg(t):
            return b * (t * np.exp(-a * t) / a - (1 - np.exp(-a * t)) / a**2)

        return phi, dg(Ts - eps), dg(Ts) - dg(Ts - eps)

    phi, g0, g1 = parts(a0)
    A0, B0 = ud.nominal.A, ud.nominal.B
    np.testing.assert_allclose([A0[0, 0], B0[0, 0], A0[0, 1]], [phi, g0, g1], rtol=1e-13)
    np.testing.assert_allclose([A0[1, 0], A0[1, 1], B0[1, 0]], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(ud.nominal.C, [[1.0, 0.0]])
    dphi, dg0, dg1 = (da * v for v in dparts(a0))  # A = -a, a = a0 + da δ
    basis = ud.basis[0]
    np.testing.assert_allclose(
        [basis[0, 0], basis[0, 2], basis[0, 1]], [dphi, dg0, dg1], rtol=1e-11
    )


def test_basis_is_the_derivative_of_the_exact_map():
    _, u = _plant()
    Ts, tau = 0.02, 0.013
    ud = c2d_uncertain(u, Ts, tau)
    np.testing.assert_allclose(
        ud.nominal.A, c2d_delay(u.nominal, Ts, tau).A, rtol=1e-12, atol=1e-15
    )
    h = 1e-5
    for i in range(u.n_params):
        e = np.zeros((1, u.n_params))
        e[0, i] = h
        fd = (c2d_exact(u, e, Ts, tau)[0] - c2d_exact(u, -e, Ts, tau)[0]) / (2 * h)
        scale = np.abs(ud.basis[i]).max()
        np.testing.assert_allclose(ud.basis[i], fd, atol=1e-7 * scale)


def test_error_is_second_order_and_estimated():
    _, u = _plant()
    Ts, tau = 0.02, 0.01
    small = UncertainStateSpace(u.nominal, list(u.basis * 0.5), names=u.names)
    w = np.geomspace(1.0, 150.0, 40)
    e1 = discretization_error(u, Ts, tau, n_samples=20, seed=1, omega=w)
    e2 = discretization_error(small, Ts, tau, n_samples=20, seed=1, omega=w)
    # halving the box divides the error by ~4 (O(|delta|^2))
    ratio = e1.matrix_error / e2.matrix_error
    assert np.all((ratio > 3.6) & (ratio < 4.4))
    # the exact second-order term predicts the error
    np.testing.assert_allclose(e1.second_order, e1.matrix_error, rtol=0.1)
    assert e1.n_vertices == 8 and e1.deltas.shape == (28, 3)
    assert e1.max_pole_error < 0.02 and e1.max_frf_error < 0.5
    assert "vertices (8)" in e1.summary()
    # exact at the nominal (a certain model has no error)
    e0 = discretization_error(UncertainStateSpace(u.nominal, []), Ts, tau, n_samples=0)
    assert e0.deltas.shape == (0, 0)


def test_frequency_response_on_the_unit_circle_is_modified_z_transform():
    """Eq. (DZ): z^-m [C (zI - Φ)^-1 (Γ0 + Γ1 / z) + D / z], here from control.c2d pieces."""
    g, _ = _plant()
    Ts, m, eps = 0.02, 1, 0.007
    gd = c2d_delay(g, Ts, delay=m * Ts + eps)
    phi = control.c2d(g, Ts).A
    gam = np.asarray(control.c2d(g, Ts).B)
    gam0 = np.asarray(control.c2d(g, Ts - eps).B)
    # control.c2d(g, T - ε).B is Γ(T - ε) = ∫_0^{T-ε} e^{As} ds B
    for w in (1.0, 20.0, 150.0):
        z = np.exp(1j * w * Ts)
        res = np.linalg.solve(z * np.eye(4) - phi, gam0 + (gam - gam0) / z)
        ref = z**-m * (g.C @ res + g.D / z)
        np.testing.assert_allclose(gd(z), ref, rtol=1e-10)


def test_hdd_model_errors_at_the_sample_rate():
    _, truth = cu.datasets.dual_stage_hdd(n_plants=8, seed=0)
    uss = cu.UncertainStateSpace.from_models(
        [p.statespace(listed_only=True) for p in truth.plants], n_params=2
    )
    Ts = np.pi / 1.26e5
    err = discretization_error(uss, Ts, Ts / 2, n_samples=10, seed=0)
    assert err.max_pole_error < 0.02
    np.testing.assert_allclose(err.second_order, err.matrix_error, rtol=0.2)
    ud = c2d_uncertain(uss, Ts, Ts / 2)
    assert ud.dt == Ts and ud.shape == (12, 1, 2) and ud.names == uss.names
    # the affine model's frequency response on the unit circle, nominal: exact
    w = np.array([2e3, 3e4, 1e5])
    np.testing.assert_allclose(
        ud.frequency_response(w, delta=np.zeros((1, 2)))[0],
        c2d_delay(uss.nominal, Ts, Ts / 2)(np.exp(1j * w * Ts)),
        rtol=1e-8,
    )


def test_errors():
    g, u = _plant()
    with pytest.raises(ValueError, match="Ts"):
        c2d_uncertain(u, 0.0)
    with pytest.raises(ValueError, match="Ts"):
        c2d_delay(g, -1.0)
    with pytest.raises(ValueError, match="delay"):
        c2d_uncertain(u, 0.01, delay=-1e-3)
    with pytest.raises(ValueError, match="uss"):
        c2d_uncertain(c2d_uncertain(u, 0.01), 0.01)  # already discrete
    with pytest.raises(ValueError, match="sys"):
        c2d_delay(control.c2d(g, 0.01), 0.01)
    with pytest.raises(ValueError, match="omega"):
        discretization_error(u, 0.01, omega=[1.0, 1e4])
    with pytest.raises(ValueError, match="n_samples"):
        discretization_error(u, 0.01, n_samples=-1)


def test_delayed_feedthrough_is_d_one_sample_later():
    """``delayed_feedthrough=True``: ``G_d(z) = ZOH(C, (sI − A)⁻¹ B)(z) + D z⁻¹`` at ε = 0."""
    g = control.ss([[0.0, 1.0], [-4.0, -0.4]], [[0.0, 0.0], [1.0, 2.0]], [[1.0, 0.0]],
                   [[0.0, 0.3]])  # fmt: skip
    Ts = 0.1
    z = np.exp(1j * np.linspace(0.05, 3.0, 40))
    strict = control.c2d(control.ss(g.A, g.B, g.C, 0 * g.D), Ts, "zoh")(z)
    for delay, m in ((0.0, 0), (2 * Ts, 2)):
        ref = (strict + np.asarray(g.D)[..., None] / z) * z ** (-m)
        out = c2d_delay(g, Ts, delay, delayed_feedthrough=True)(z)
        np.testing.assert_allclose(out, ref, rtol=1e-10, atol=1e-12)
    # a fractional delay is D z⁻¹ anyway (eq. DZ); D = 0: nothing changes
    np.testing.assert_allclose(
        c2d_delay(g, Ts, 0.05, delayed_feedthrough=True)(z), c2d_delay(g, Ts, 0.05)(z)
    )
    g0 = control.ss(g.A, g.B, g.C, 0 * g.D)
    assert c2d_delay(g0, Ts, delayed_feedthrough=True).nstates == 2
    # the affine model is built the same way
    S1 = np.zeros((3, 4))
    S1[1, 0], S1[2, 3] = 0.4, 0.05  # stiffness and feedthrough uncertain
    u = UncertainStateSpace(g, [S1])
    ud = c2d_uncertain(u, Ts, delayed_feedthrough=True)
    ex = c2d_exact(u, [[0.0], [0.7]], Ts, delayed_feedthrough=True)
    np.testing.assert_allclose(ud.matrices([[0.0]])[0], ex[0], rtol=1e-12, atol=1e-14)
    assert np.abs(ud.matrices([[0.7]])[0] - ex[1]).max() < 1e-2 * np.abs(ex[1]).max()
    np.testing.assert_allclose(ex[1][-1, -2:], [0.0, 0.0])  # no instantaneous D at any δ
