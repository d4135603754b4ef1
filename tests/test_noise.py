"""Data-only noise estimate (ctrl_uncertain.data.noise) against the true noise level."""

import numpy as np
import pytest
from _plants import mass_spring_chain

import ctrl_uncertain as cu
from ctrl_uncertain.data.noise import estimate_noise


@pytest.mark.parametrize("sampled", [False, True])
@pytest.mark.parametrize("level", [0.005, 0.02])
def test_within_25_percent_on_the_hard_family(sampled, level):
    """Issue 14: within 25 % of the truth on every plant and channel, several draws."""
    for seed in range(4):
        batch, truth, _ = cu.datasets.hard_dual_stage_hdd(
            n_plants=3, noise=level, seed=seed, sampled=sampled
        )
        ratio = estimate_noise(batch) / level
        assert ratio.shape == (3, 1, 2)
        assert np.all(np.abs(ratio - 1) < 0.25), (seed, ratio)
        # a much tighter figure in practice (median error of the median estimator ~2 %)
        assert abs(np.median(ratio) - 1) < 0.06


def test_not_biased_by_structure_a_model_would_miss():
    """Noise-free data give (near) zero; a non-modal chain on a log grid gives the level."""
    batch, _, _ = cu.datasets.hard_dual_stage_hdd(n_plants=1, noise=0.0, seed=2)
    assert np.all(estimate_noise(batch) < 1e-4)
    chain, _, _ = mass_spring_chain(n_plants=2, noise=0.01)
    np.testing.assert_allclose(estimate_noise(chain), 0.01, rtol=0.1)


def test_arrays_and_bad_input():
    rng = np.random.default_rng(1)
    w = np.linspace(10.0, 1000.0, 500)
    g = 1.0 / (1j * w + 30.0)
    e = (rng.standard_normal((2, w.size)) + 1j * rng.standard_normal((2, w.size))) / np.sqrt(2)
    est = estimate_noise(g * (1 + np.array([[0.01], [0.03]]) * e), w)
    np.testing.assert_allclose(est, [0.01, 0.03], rtol=0.15)
    with pytest.raises(ValueError, match="omega"):
        estimate_noise(g)
    with pytest.raises(ValueError, match="data"):
        estimate_noise(g[:-1], w)
    with pytest.raises(ValueError, match="zero"):
        estimate_noise(np.zeros(w.size), w)


def test_whiteness_test_calibration_and_detection():
    """White noise fails the scan test at about its α; a resonance left in the residual
    at twice the noise over a few dozen lines is found where it is."""
    from ctrl_uncertain.modal.whiteness import whiteness_test

    rng = np.random.default_rng(3)
    fails = 0
    for _ in range(300):
        e = (rng.standard_normal(2000) + 1j * rng.standard_normal(2000)) / np.sqrt(2)
        fails += not whiteness_test(e, alpha=0.05).white
    assert fails / 300 < 0.08
    e = (rng.standard_normal(4000) + 1j * rng.standard_normal(4000)) / np.sqrt(2)
    line = np.arange(4000)
    missed = 2.0 / (1 + 1j * (line - 2500) / 15.0)  # a missed mode's misfit
    test = whiteness_test(e + missed)
    assert not test.white
    start, stop = test.regions[0]
    assert start <= 2500 + 15 and stop >= 2500 - 15  # it covers the missed mode
    with pytest.raises(ValueError, match="alpha"):
        whiteness_test(e, alpha=1.5)
