"""Disturbances as the user knows them: spectral factors, RRO, units, rigid-body gain."""

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.robust.disturbances import Disturbance, PeriodicDisturbance, rigid_body_gain
from ctrl_uncertain.robust.spectral import fit_spectral_factor, psd_of

S = control.tf("s")
W = 2 * np.pi


def _known_factors():
    """Stable minimum-phase factors of known poles and zeros (HDD-like spectra)."""
    return [
        # runout: 2nd-order Butterworth low-pass, 300 Hz
        control.tf([20.0 * (W * 300) ** 2], [1.0, np.sqrt(2) * W * 300, (W * 300) ** 2]),
        # windage: a real pole, a lightly damped arm resonance and a zero (relative degree 2)
        5e4
        * (S + W * 2000)
        / ((S + W * 100) * (S**2 + 2 * 0.05 * W * 1500 * S + (W * 1500) ** 2)),
        # rotational vibration: band-pass 20-800 Hz (zero at 0 is not min-phase-strict:
        # use a zero at 5 Hz instead), relative degree 1
        3e3 * (S + W * 5) / ((S + W * 20) * (S + W * 800)),
    ]


@pytest.mark.parametrize("k", range(3))
@pytest.mark.parametrize("grid", ["log", "linear"])
def test_spectral_factor_recovers_a_known_factor(k, grid):
    H = _known_factors()[k]
    rel = len(H.den[0][0]) - len(H.num[0][0])
    f = np.logspace(0.3, 4.3, 600) if grid == "log" else np.linspace(5.0, 2e4, 4000)
    fit = fit_spectral_factor(f, psd_of(H, f), relative_degree=rel)
    true_poles = np.sort_complex(control.ss(H).poles())
    assert fit.order == true_poles.size  # chosen by the information criterion
    np.testing.assert_allclose(np.sort_complex(fit.sys.poles()), true_poles, rtol=1e-6)
    np.testing.assert_allclose(
        np.sort_complex(fit.sys.zeros()), np.sort_complex(control.ss(H).zeros()), rtol=1e-6
    )
    # stable, minimum phase, and the same variance
    assert np.all(fit.sys.poles().real < 0) and np.all(fit.sys.zeros().real < 0)
    d = Disturbance("d", "position", fit.sys)
    assert d.variance == pytest.approx(Disturbance("d", "position", H).variance, rel=1e-6)


def test_spectral_factor_of_welch_like_noisy_psd_over_many_draws():
    # a measured PSD: the true one times chi2(2K)/2K noise (K = 16 averaged segments)
    H = _known_factors()[1]
    f = np.geomspace(10.0, 2e4, 800)
    true = psd_of(H, f)
    var_true = Disturbance("w", "position", H).variance
    for seed in range(8):
        rng = np.random.default_rng(seed)
        noisy = true * rng.chisquare(32, f.size) / 32
        fit = fit_spectral_factor(f, noisy, relative_degree=2, averages=16)
        assert fit.order == 3, seed  # the information criterion finds the true order
        err_db = 10 * np.log10(psd_of(fit.sys, f) / true)
        # per point the noise is 1.1 dB RMS; the fit smooths it out
        assert np.sqrt(np.mean(err_db**2)) < 0.35, seed
        assert np.all(fit.sys.poles().real < 0) and np.all(fit.sys.zeros().real < 0)
        var = Disturbance("w", "position", fit.sys).variance
        assert var == pytest.approx(var_true, rel=0.08), seed


def test_spectral_factor_validation():
    f = np.linspace(1.0, 10.0, 20)
    with pytest.raises(ValueError, match="psd"):
        fit_spectral_factor(f, -np.ones(20))
    with pytest.raises(ValueError, match="f_hz"):
        fit_spectral_factor(f[::-1], np.ones(20))
    with pytest.raises(ValueError, match="order"):
        fit_spectral_factor(f, np.ones(20), order=1, relative_degree=2)


def test_disturbance_psd_and_variance_agree():
    H = _known_factors()[0]
    d = Disturbance.from_lti(H, "position", "runout", unit="nm")
    f = np.linspace(0.0, 2e5, 400001)
    assert np.trapezoid(d.psd(f), f) == pytest.approx(d.variance, rel=1e-4)
    # ‖H‖² of a 2nd-order Butterworth with DC gain g: g² ω / (2√2)
    assert d.variance == pytest.approx(20.0**2 * W * 300 / (2 * np.sqrt(2)), rel=1e-9)
    assert d.unit == "nm" and d.entry == "position"


def test_from_psd_and_from_frd_and_white_noise():
    H = _known_factors()[2]
    f = np.geomspace(1.0, 1e4, 500)
    d = Disturbance.from_psd(f, psd_of(H, f), "vcm", "rv", unit="V")
    np.testing.assert_allclose(d.psd(f), psd_of(H, f), rtol=1e-6)
    frd = control.frd(np.asarray(H(1j * W * f)), W * f)
    d2 = Disturbance.from_lti(frd, "position")
    np.testing.assert_allclose(d2.psd(f), psd_of(H, f), rtol=1e-6)
    n = Disturbance.white_noise(2e-4, unit="nm")
    np.testing.assert_allclose(n.psd([1.0, 1e4]), 2e-4)
    assert n.variance == np.inf  # white in continuous time; per sample psd / (2T)


def test_disturbance_validation():
    with pytest.raises(ValueError, match="entry"):
        Disturbance("x", "pzt", control.ss(-1.0, 1.0, 1.0, 0.0))
    with pytest.raises(ValueError, match="stable"):
        Disturbance("x", "position", control.ss(1.0, 1.0, 1.0, 0.0))
    with pytest.raises(ValueError, match="strictly proper"):
        Disturbance("x", "position", control.ss(-1.0, 1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="continuous"):
        Disturbance("x", "position", control.ss(0.5, 1.0, 1.0, 0.0, 0.1))
    with pytest.raises(ValueError, match="psd_level"):
        Disturbance.white_noise(0.0)
    with pytest.raises(ValueError, match="rigid_gain"):
        Disturbance.from_acceleration(control.tf([1.0], [1.0, 1.0]), 0.0)


def test_periodic_disturbance_lines_and_narrowband_power():
    rro = PeriodicDisturbance(120.0, [6.0, 3.0, 1.0], harmonics=[1, 2, 5], unit="nm")
    np.testing.assert_allclose(rro.frequencies_hz, [120.0, 240.0, 600.0])
    assert rro.variance == pytest.approx((36 + 9 + 1) / 2)
    nb = rro.narrowband()
    assert nb.n_inputs == 3 and nb.entry == "position"
    assert nb.variance == pytest.approx(rro.variance, rel=1e-9)
    # each line's resonator peaks at its harmonic
    for j, f in enumerate(rro.frequencies_hz):
        g = control.ss(nb.filter.A, nb.filter.B[:, [j]], nb.filter.C, 0.0)
        fs = np.linspace(0.5 * f, 1.5 * f, 2001)
        assert abs(fs[np.argmax(np.abs(g(1j * W * fs)))] / f - 1) < 1e-3
    with pytest.raises(ValueError, match="harmonics"):
        PeriodicDisturbance(120.0, [1.0, 2.0], harmonics=[1, 1])
    with pytest.raises(ValueError, match="spindle_hz"):
        PeriodicDisturbance(0.0, [1.0])


def test_rigid_body_gain_from_model_and_from_data():
    for sampled in (False, True):
        batch, truth = cu.datasets.dual_stage_hdd(n_plants=4, seed=3, sampled=sampled)
        b_true = np.array([p.mode("rigid").residues[0, 0] for p in truth.plants])
        np.testing.assert_allclose(
            [rigid_body_gain(p.statespace()) for p in truth.plants], b_true, rtol=2e-3
        )
        # from noisy data (0.5 %): within the noise of the lowest octave
        np.testing.assert_allclose(rigid_body_gain(batch), b_true, rtol=1e-2)
    with pytest.raises(ValueError, match="rigid"):
        rigid_body_gain(control.ss([[-1.0]], [[1.0, 0.0]], [[1.0]], [[0.0, 0.0]]))


def test_acceleration_disturbance_acts_through_the_rigid_body():
    _, truth = cu.datasets.dual_stage_hdd(n_plants=1, seed=0)
    g = truth.plants[0].statespace()
    b = rigid_body_gain(g)
    Ha = control.tf([4e8 * W * 300], [1.0, W * 300])  # nm/s², 300 Hz low-pass
    rv = Disturbance.from_acceleration(Ha, b)
    assert rv.entry == "vcm" and rv.unit == "V"
    # the position response to f equals a / s² at low frequency
    for f in (20.0, 100.0):
        s = 1j * W * f
        pos = np.asarray(g(s)).reshape(1, 2)[0, 0] * rv.filter(s)
        assert pos == pytest.approx(Ha(s) / s**2, rel=2e-3)
