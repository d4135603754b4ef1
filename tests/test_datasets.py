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


# ----------------------------------------------------------------- hard family (issue 14)
def _peak(mode, c):
    """Peak magnitude |b0| / (2 ζ ωn²) of a resonant mode on channel c."""
    return abs(mode.residues[0, c]) / (2 * mode.zeta * mode.wn**2)


@pytest.mark.parametrize("seed", range(6))
def test_hard_family_properties(seed):
    batch, truth, modes = cu.datasets.hard_dual_stage_hdd(n_plants=15, noise=0.005, seed=seed)
    top = batch.omega[-1]
    plant = truth.plants[0]
    for c in range(2):
        on = [m for m in plant.modes if m.residues[0, c] != 0 and m.kind == "resonant"]
        assert 10 <= len(on) <= 22, (c, len(on))
        assert any(m.wn > top for m in on) and sum(m.wn < top for m in on) >= 6
    zetas = [m.zeta for m in plant.modes if m.kind == "resonant"]
    assert 0.004 <= min(zetas) and max(zetas) <= 0.061
    mag = np.abs(batch.frf)
    assert 20 * np.log10(mag.max() / mag.min()) >= 80
    # the table lists only the dominant modes: rigid + 4 VCM + 2 PZT, one shared
    modes = [cu.ModeSpec(**m) for m in modes]
    assert [m.name for m in modes] == ["rigid", "coil", "torsion", "sway", "vcm_hi", "pzt_hi"]
    assert {m.name for m in plant.modes if m.listed} == {m.name for m in modes}
    listed = {m.name: m for m in modes}
    assert len(listed["sway"].channels) == 2
    # unlisted neighbours 5-20 % from a listed mode with 0.05-0.3 of its gain
    for name in ("coil", "torsion", "sway", "vcm_hi", "pzt_hi"):
        main = plant.mode(name)
        c = int(np.argmax([_peak(main, j) for j in range(2)]))
        nbs = [m for m in plant.modes if m.name.startswith(name + "_nb")]
        assert 1 <= len(nbs) <= 2
        for nb in nbs:
            assert 0.03 < abs(nb.wn / main.wn - 1) < 0.23  # 5-20 % nominal, plus scatter
            assert 0.03 < _peak(nb, c) / _peak(main, c) < 0.45
    # every plant's peak of a listed mode lies in its band (batch variation +-4-6 %)
    for spec in modes[1:]:
        wn = truth.parameters(spec.name, "wn")
        assert np.all((wn > spec.band[0]) & (wn < spec.band[1])), spec.name
        assert 0.03 < wn.max() / wn.min() - 1 < 0.14
    # strong modes just above the band
    above = [m for m in plant.modes if top < m.wn < 1.2 * top and _peak(m, 0) > 0]
    assert above
    # the listed high PZT mode at 0.8-0.9 of the sampled variant's Nyquist frequency
    f = plant.mode("pzt_hi").wn / (2 * np.pi * 25.2e3)
    assert 0.75 < f < 0.95


def test_hard_family_sampled_is_the_exact_zoh_and_lists_aliases():
    from ctrl_uncertain.data.measurement import zoh_response
    from ctrl_uncertain.modal_sum import alias_index

    batch, truth, modes = cu.datasets.hard_dual_stage_hdd(
        n_plants=2, noise=0.0, seed=3, sampled=True, n_freq=300
    )
    m = batch.measurement
    assert m.sample_time == pytest.approx(1 / 50.4e3) and m.delay == pytest.approx(0.5 / 50.4e3)
    for p, plant in enumerate(truth.plants):  # independent: matrix exponential of the model
        ref = zoh_response(plant.statespace(), batch.omega, m)
        np.testing.assert_allclose(batch.frf[p], ref, rtol=1e-8)
    modes = [cu.ModeSpec(**m) for m in modes]
    aliases = [s for s in modes if s.alias]
    assert {s.name for s in aliases} == {"vcm_above", "pzt_stiff"}
    for s in aliases:
        true = truth.plants[0].mode(s.name)
        assert alias_index(true.wn * np.sqrt(1 - true.zeta**2), m.hold_time) == s.alias
    # a multirate hold at T/4 does not alias them: then they are not listed
    _, _, fast = cu.datasets.hard_dual_stage_hdd(
        n_plants=2, seed=3, sampled=True, hold_divisions=4
    )
    assert not any(s["alias"] for s in fast)


def test_hard_family_reproducible_and_bad_arguments():
    b1, t1, m1 = cu.datasets.hard_dual_stage_hdd(n_plants=2, seed=4)
    b2, _, m2 = cu.datasets.hard_dual_stage_hdd(n_plants=2, seed=4)
    b3, _, _ = cu.datasets.hard_dual_stage_hdd(n_plants=2, seed=5)
    assert b1.equals(b2) and m1 == m2 and not b1.equals(b3)
    rel = b1.frf / t1.frequency_response(b1.omega) - 1
    assert np.sqrt(np.mean(np.abs(rel) ** 2)) == pytest.approx(0.005, rel=0.05)
    for kwargs, match in (
        ({"n_plants": 0}, "n_plants"),
        ({"noise": -1.0}, "noise"),
        ({"f_range": (5.0, 1.0)}, "f_range"),
        ({"sampled": True, "sample_rate": 40e3}, "Nyquist"),
    ):
        with pytest.raises(ValueError, match=match):
            cu.datasets.hard_dual_stage_hdd(**kwargs)
