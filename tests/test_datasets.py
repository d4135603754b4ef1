import numpy as np
import pytest
from ctrl_uncertain.datasets import DUAL_STAGE_MODES

import ctrl_uncertain as cu


def test_truth_reproduces_noise_free_data():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=4, noise=0.0, seed=2)
    np.testing.assert_allclose(
        truth.frequency_response(batch.omega), batch.frf, rtol=1e-12, atol=0
    )


def test_truth_reproduces_sampled_noise_free_data():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=2, noise=0.0, seed=2, sampled=True)
    np.testing.assert_allclose(
        truth.frequency_response(batch.omega), batch.frf, rtol=1e-12, atol=0
    )
    assert truth.sample_time == pytest.approx(np.pi / 1.26e5)
    assert truth.delay == pytest.approx(0.5 * truth.sample_time)


def test_truth_modal_sum_matches_independent_evaluation():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.0, n_freq=300)
    s = 1j * batch.omega
    expected = np.zeros((1, 2, s.size), complex)
    for m in truth.plants[0].modes:
        expected += m.residues[..., None] / (s**2 + 2 * m.zeta * m.wn * s + m.wn**2)
    expected += truth.plants[0].feedthrough[..., None]
    np.testing.assert_allclose(batch.frf[0], expected, rtol=1e-12)


def test_statespace_matches_modal_sum():
    import control

    batch, truth = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.0, n_freq=300)
    sys = truth.plants[0].statespace()
    resp = control.frequency_response(sys, batch.omega).complex
    np.testing.assert_allclose(resp, batch.frf[0], rtol=1e-9)
    listed = truth.plants[0].statespace(listed_only=True)
    assert listed.nstates == 2 * sum(m[5] for m in DUAL_STAGE_MODES)


def test_noise_level_and_reproducibility():
    b1, truth = cu.datasets.dual_stage_hdd(n_plants=5, noise=0.02, seed=7)
    b2, _ = cu.datasets.dual_stage_hdd(n_plants=5, noise=0.02, seed=7)
    b3, _ = cu.datasets.dual_stage_hdd(n_plants=5, noise=0.02, seed=8)
    assert b1.equals(b2) and not b1.equals(b3)
    rel = b1.frf / truth.frequency_response(b1.omega) - 1
    assert np.sqrt(np.mean(np.abs(rel) ** 2)) == pytest.approx(0.02, rel=0.03)


def test_shape_and_correlated_variation():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=40, noise=0.005, seed=0)
    assert batch.frf.shape == (40, 1, 2, 4000)
    assert batch.inputs == ("vcm", "pzt") and batch.outputs == ("y",)
    wn = truth.parameters("torsion1", "wn")
    zeta = truth.parameters("torsion1", "zeta")
    assert np.corrcoef(wn, zeta)[0, 1] > 0.8  # frequency rises with damping
    assert np.corrcoef(wn, truth.parameters("sway", "wn"))[0, 1] > 0.8
    # shared modes: same wn, own modal constants, larger PZT circles
    for name in ("torsion1", "sway"):
        r = truth.plants[0].mode(name).residues
        assert abs(r[0, 1]) > abs(r[0, 0]) > 0
    # some modes lie above the measured band
    above = [m for m in truth.plants[0].modes if m.wn > batch.omega[-1]]
    assert above and not any(m.listed for m in above)
    zetas = [m.zeta for m in truth.plants[0].modes if m.kind == "resonant"]
    assert 0.004 < min(zetas) and max(zetas) < 0.05


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_plants": 0}, "n_plants"),
        ({"noise": -0.1}, "noise"),
        ({"f_range": (10.0, 5.0)}, "f_range"),
        ({"sampled": True, "f_range": (100.0, 30e3)}, "Nyquist"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        cu.datasets.dual_stage_hdd(**kwargs)
