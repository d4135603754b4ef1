import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.modal.nominal import fit_nominal, vector_fit

HZ = 2 * np.pi


@pytest.fixture(scope="module")
def batch_truth():
    return cu.datasets.dual_stage_hdd(n_plants=2, noise=0.005, seed=4)


@pytest.mark.parametrize("channel", [0, 1])
def test_nominal_smooths_noise(batch_truth, channel):
    """Against truth the nominal's RMS relative error is at most half the noise."""
    batch, truth = batch_truth
    clean = truth.frequency_response(batch.omega)
    anchors = {0: [4.4e3, 6.1e3, 10.3e3, 14.8e3], 1: [6.1e3, 10.3e3, 14.8e3]}[channel]
    for p in range(batch.n_plants):
        fit = fit_nominal(
            batch.omega,
            batch.frf[p, 0, channel],
            anchors=[HZ * f for f in anchors],
            rigid=channel == 0,
        )
        err = np.sqrt(np.mean(np.abs(fit(batch.omega) / clean[p, 0, channel] - 1) ** 2))
        assert err <= 0.5 * 0.005
        # its residual against the data estimates the noise level
        assert fit.rms_relative_error == pytest.approx(0.005, rel=0.15)


def test_vector_fit_exact_on_rational_data():
    omega = np.linspace(1e3, 2e5, 600)
    s = 1j * omega
    poles = np.array([-300 + 3e4j, -2000 + 1.1e5j])
    res = np.array([2e6 + 1e5j, -5e6 + 3e6j])
    g = (
        sum(r / (s - a) + np.conj(r) / (s - np.conj(a)) for r, a in zip(res, poles, strict=True))
        + 0.1
    )
    fit = vector_fit(omega, g, [-0.01 * 5e4 + 5e4j, -0.01 * 1.5e5 + 1.5e5j])
    order = np.argsort(fit.poles.imag)
    np.testing.assert_allclose(fit.poles[order], poles, rtol=1e-9)
    np.testing.assert_allclose(fit.residues[order], res, rtol=1e-8)
    assert fit.feedthrough == pytest.approx(0.1, rel=1e-9)
    wn, zeta = fit.pole_pairs()
    np.testing.assert_allclose(np.sort(wn), np.sort(np.abs(poles)), rtol=1e-9)


def test_rigid_body_term_exact():
    omega = np.linspace(2 * np.pi * 100, 2 * np.pi * 2e4, 800)
    s = 1j * omega
    g = 2e9 / s**2 + 4e8 / (s**2 + 2 * 0.03 * 2.7e4 * s + 2.7e4**2)
    fit = fit_nominal(omega, g, n_pairs=1, anchors=[2.7e4], rigid=True)
    assert fit.rigid_constant == pytest.approx(2e9, rel=1e-8)
    np.testing.assert_allclose(fit(omega), g, rtol=1e-8)


def test_bad_input():
    omega = np.linspace(1.0, 10.0, 20)
    with pytest.raises(ValueError, match="response"):
        vector_fit(omega, np.ones(19), [1j])
    with pytest.raises(ValueError, match="non-finite"):
        vector_fit(omega, np.full(20, np.nan), [1j])
    with pytest.raises(ValueError, match="n_pairs"):
        fit_nominal(omega[:5], np.ones(5), n_pairs=3)
    with pytest.raises(ValueError, match="strictly increasing"):
        fit_nominal(omega[::-1], np.ones(20))


# ------------------------------------------------ order by whiteness on the hard family
@pytest.mark.parametrize(("seed", "sampled"), [(0, False), (3, False), (1, True)])
def test_every_resonance_above_the_noise_gets_a_pole_pair(seed, sampled):
    """Issue 14: the order grows until the residual is white at the data-only noise level;
    every true mode that stands clear of the noise (its own peak at least 10 times the
    noise relative to the response, not closer to another mode than its half-power
    width) has a pole pair within a fifth of its half-power width."""
    from ctrl_uncertain.data.noise import estimate_noise
    from ctrl_uncertain.modal.fit import _nominal_fits
    from ctrl_uncertain.modal.spec import check_modes
    from ctrl_uncertain.modal_sum import apparent_pole
    from ctrl_uncertain.zoh_delay import delay_fraction

    batch, truth, table = cu.datasets.hard_dual_stage_hdd(
        n_plants=1, noise=0.005, seed=seed, sampled=sampled
    )
    modes = [cu.ModeSpec(**m) for m in table]
    h = batch.measurement.hold_time if sampled else None
    frf = batch.frf[0] * (np.exp(1j * batch.omega * batch.measurement.delay) if h else 1)
    noise = {(0, c): float(estimate_noise(frf[0, c], batch.omega)) for c in range(2)}
    for c in range(2):
        assert noise[(0, c)] == pytest.approx(0.005, rel=0.25)
    # the delay of the held input: its fraction of a hold period stays inside the images
    fraction = delay_fraction(h, batch.measurement.delay) if h else 0.0
    nominal = _nominal_fits(batch.omega, frf, check_modes(modes, batch), noise, h, fraction)
    for c, fit in nominal.items():
        assert fit.whiteness.white
        poles = fit.poles[fit.poles.imag > 0]
        clean = truth.frequency_response(batch.omega)[0][c]
        true = []
        for m in truth.plants[0].modes:
            if m.kind != "resonant" or m.residues[c] == 0:
                continue
            wa, za = apparent_pole(m.wn, m.zeta, h) if h else (m.wn, m.zeta)
            if batch.omega[0] < wa < batch.omega[-1]:
                k = np.argmin(np.abs(batch.omega - wa))
                contribution = abs(m.residues[c]) / (2 * m.zeta * m.wn**2) / abs(clean[k])
                true.append((wa, za, contribution))
        for wa, za, contribution in true:
            alone = all(abs(w / wa - 1) > max(z, za) for w, z, _ in true if w != wa)
            if contribution < 10 * 0.005 or not alone:
                continue
            gap = np.min(np.abs(np.abs(poles) / wa - 1))
            assert gap < 0.2 * za, (c, wa / (2 * np.pi), za, gap)
        # and no more pairs than the data hold (true in-band modes plus a few for the
        # modes above the band)
        assert poles.size <= len(true) + 5, (c, poles.size, len(true))
