import warnings

import control
import numpy as np
import pytest
from _plants import mass_spring_chain
from ctrl_uncertain.datasets import DUAL_STAGE_MODES_FILE

import ctrl_uncertain as cu

HZ = 2 * np.pi
STRONG = ("coil", "torsion1", "torsion2", "sway")


@pytest.fixture(scope="module")
def modes():
    return cu.load_modes(DUAL_STAGE_MODES_FILE)


def _errors(fit, truth):
    """Max relative errors per mode name: (wn, zeta, b0 per channel)."""
    out = {}
    for p, model in enumerate(fit.models):
        for mode in model.modes:
            true = truth.plants[p].mode(mode.name.split("[")[0])
            e = out.setdefault(mode.name, {"wn": 0.0, "zeta": 0.0, "b0": {}})
            if mode.kind == "resonant":
                e["wn"] = max(e["wn"], abs(mode.wn / true.wn - 1))
                e["zeta"] = max(e["zeta"], abs(mode.zeta / true.zeta - 1))
            for i, j in zip(*np.nonzero(mode.residues), strict=True):
                rel = abs(mode.residues[i, j] / true.residues[i, j] - 1)
                e["b0"][j] = max(e["b0"].get(j, 0.0), rel)
    return out


def _check_targets(err):
    """Issue targets: strong modes wn 1e-4, zeta 2e-3, b0 5e-3 (fused: zeta 5e-3, b0 1e-2);
    the weak PZT torsion2 residue riding on the large PZT constant: b0 5e-2."""
    for name in STRONG:
        e = err[name]
        assert e["wn"] < 1e-4, (name, e)
        assert e["zeta"] < 2e-3, (name, e)
        for j, b0_err in e["b0"].items():
            weak = name == "torsion2" and j == 1
            assert b0_err < (5e-2 if weak else 5e-3), (name, j, b0_err)
    assert err["rigid"]["b0"][0] < 5e-3


def test_exact_recovery_without_noise(modes):
    """Data holding exactly the listed modes: every parameter to 1e-8."""
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=2, noise=0.0, seed=5)
    clean = np.stack([p.frequency_response(batch.omega, listed_only=True) for p in truth.plants])
    exact = cu.FRFBatch(batch.omega, clean, inputs=batch.inputs, outputs=batch.outputs)
    fit = cu.fit_modal(exact, modes, progress=False)
    for name, e in _errors(fit, truth).items():
        assert e["wn"] < 1e-8 and e["zeta"] < 1e-8, (name, e)
        assert max(e["b0"].values()) < 1e-8, (name, e)
    for p, model in enumerate(fit.models):
        np.testing.assert_allclose(model.feedthrough, truth.plants[p].feedthrough, atol=1e-10)
        assert abs(model.delay) < 1e-12


def test_targets_half_percent_noise(modes):
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=4, noise=0.005, seed=1)
    fit = cu.fit_modal(batch, modes, progress=False)
    _check_targets(_errors(fit, truth))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 2, 3])
def test_targets_half_percent_noise_full_batches(modes, seed):
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=15, noise=0.005, seed=seed)
    _check_targets(_errors(cu.fit_modal(batch, modes, progress=False), truth))


def test_fusion_states_and_parameters(modes):
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=2, noise=0.005, seed=2)
    fused = cu.fit_modal(batch, modes, fuse=True, progress=False)
    separate = cu.fit_modal(batch, modes, fuse=False, progress=False)
    assert fused.models[0].to_statespace().nstates == 10
    assert separate.models[0].to_statespace().nstates == 16
    names = [m.name for m in separate.models[0].modes]
    assert "torsion1[y/vcm]" in names and "torsion1[y/pzt]" in names
    # shared modes stay shared: one wn per fused mode, both channels' b0 in its row
    sway = fused.models[0].mode("sway")
    assert np.count_nonzero(sway.residues) == 2
    weights = sway.diagnostics["fusion_weights"]
    # relative noise: ν_i ∝ R_i², so both channels' angles are equally reliable here
    assert sum(weights.values()) == pytest.approx(1.0) and min(weights.values()) > 0.2
    err = _errors(fused, truth)
    for name in ("torsion1", "torsion2", "sway"):
        assert err[name]["wn"] < 1e-4 and err[name]["zeta"] < 5e-3
    names, table = fused.parameters()
    assert table.shape == (2, len(names))
    assert "sway.b0[y/pzt]" in names and "D[y/pzt]" in names


def test_circle_fit_only_is_the_papers_estimate(modes):
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=2, noise=0.005, seed=2)
    raw = cu.fit_modal(batch, modes, polish=False, progress=False)
    err = _errors(raw, truth)
    # the SDOF circle fit is biased by neighbouring and out-of-band modes, but close
    for name in STRONG:
        assert err[name]["wn"] < 2e-3 and err[name]["zeta"] < 0.1
    polished = _errors(cu.fit_modal(batch, modes, progress=False), truth)
    # the polish beats it on every ωn and modal constant and on the worst damping (a
    # single circle-fit ζ can be lucky)
    assert all(polished[n]["wn"] < err[n]["wn"] for n in STRONG)
    assert all(max(polished[n]["b0"].values()) < max(err[n]["b0"].values()) for n in STRONG)
    assert max(polished[n]["zeta"] for n in STRONG) < max(err[n]["zeta"] for n in STRONG)
    diag = raw.models[0].mode("sway").diagnostics["y/pzt"]
    assert diag["arc_span_deg"] > 180 and diag["n_data_points"] >= 5


def test_statespace_matches_model_and_is_modal(modes):
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.005, seed=3)
    fit = cu.fit_modal(batch, modes, progress=False)
    sys = fit.models[0].to_statespace()
    assert isinstance(sys, cu.ModalStateSpace) and isinstance(sys, control.StateSpace)
    resp = control.frequency_response(sys, batch.omega).complex
    np.testing.assert_allclose(resp, fit.models[0].frequency_response(batch.omega), rtol=1e-9)
    assert [m.name for m in sys.modes] == [m.name for m in fit.models[0].modes]
    assert type(sys * 2.0) is control.StateSpace
    one = cu.ModalStateSpace.from_frd(batch.to_frd(0), modes)
    np.testing.assert_allclose(one.A, sys.A)
    np.testing.assert_allclose(one.B, sys.B)


def test_mass_spring_chain_not_from_our_generator():
    """3-DOF chain with non-proportional damping (complex residues)."""
    batch, wn, zeta = mass_spring_chain(n_plants=3, noise=0.005)
    modes = cu.suggest_modes(batch)
    fit = cu.fit_modal(batch, modes, progress=False)
    for p, model in enumerate(fit.models):
        est_wn = np.array([m.wn for m in model.modes])
        est_zeta = np.array([m.zeta for m in model.modes])
        np.testing.assert_allclose(est_wn, wn[p], rtol=5e-4)
        np.testing.assert_allclose(est_zeta, zeta[p], rtol=3e-2)


def test_pure_delay_is_estimated_and_reported(modes):
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=2, noise=0.005, seed=7)
    delayed = cu.FRFBatch(
        batch.omega, batch.frf * np.exp(-1j * batch.omega * 5e-6), batch.inputs, batch.outputs
    )
    # without a delay in the model form: no silent garbage, a clear warning
    with pytest.warns(UserWarning, match="misses the data"):
        cu.fit_modal(delayed, modes, progress=False)
    # with delay=True the polish estimates it and the modes are as accurate as without
    with pytest.warns(UserWarning, match="pure delay of 5e-06 s"):
        fit = cu.fit_modal(delayed, modes, delay=True, progress=False)
    for model in fit.models:
        assert model.delay == pytest.approx(5e-6, rel=1e-3)
    _check_targets(_errors(fit, truth))
    # a known delay is removed before fitting
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        known = cu.fit_modal(delayed, modes, delay=5e-6, progress=False)
    assert known.models[0].delay == 5e-6
    _check_targets(_errors(known, truth))


def test_delay_in_non_modal_data_warns():
    batch, wn, _ = mass_spring_chain(n_plants=1, noise=0.005, delay=2e-4)
    modes = cu.suggest_modes(mass_spring_chain(n_plants=1, noise=0.005)[0])
    with pytest.warns(UserWarning, match="misses the data"):
        cu.fit_modal(batch, modes, progress=False)
    fit = cu.fit_modal(batch, modes, delay=2e-4, progress=False)
    np.testing.assert_allclose([m.wn for m in fit.models[0].modes], wn[0], rtol=5e-4)


def _shift_band(modes, name, band):
    return [cu.ModeSpec(m.name, band, m.channels, m.kind) if m.name == name else m for m in modes]


def test_bad_mode_tables(modes):
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.005)
    with pytest.raises(ValueError, match="coil.*no resonance"):
        # a band between two modes: the sweep rate peaks at its edge
        cu.fit_modal(batch, _shift_band(modes, "coil", (HZ * 4.9e3, HZ * 5.6e3)), progress=False)
    with pytest.raises(ValueError, match="coil"):
        cu.fit_modal(batch, _shift_band(modes, "coil", (HZ * 30e3, HZ * 40e3)), progress=False)
    with pytest.raises(ValueError, match="coil"):
        cu.fit_modal(batch, _shift_band(modes, "coil", (HZ * 4.4e3, HZ * 4.42e3)), progress=False)
    with pytest.raises(ValueError, match="torsion1"):
        cu.fit_modal(batch, _shift_band(modes, "coil", (HZ * 4.0e3, HZ * 6.0e3)), progress=False)
    bad = [cu.ModeSpec("coil", modes[1].band, [("y", "voice_coil")])]
    with pytest.raises(ValueError, match="coil"):
        cu.fit_modal(batch, bad, progress=False)
    with pytest.raises(ValueError, match="batch"):
        cu.fit_modal(batch.frf, modes, progress=False)


def test_no_warnings_on_clean_synthetic_batch(modes):
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=2, noise=0.005, seed=6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cu.fit_modal(batch, modes, progress=False)


def test_pointwise_refinement_improves_circle_fit_model(modes):
    """Issue 4: on the synthetic batch J^p_mr drops below the circle-fit model's, zeros stay."""
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.005, seed=8)
    start = cu.fit_modal(batch, modes, polish=False, progress=False).models[0].to_statespace()
    result = cu.refine_pointwise(start, batch[0])
    assert result.cost[-1] < 0.9 * result.cost[0]
    assert np.all(np.diff(result.cost) <= 1e-12 * result.cost[0])
    np.testing.assert_array_equal(result.sys.B == 0, start.B == 0)
    np.testing.assert_array_equal(result.sys.C == 0, start.C == 0)
    np.testing.assert_array_equal(result.sys.A, start.A)


def test_modal_figures(modes):
    from ctrl_uncertain.plotting import plot_circle_fit, plot_modal_fit, plot_sweep_rates

    batch, _ = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.005, seed=9)
    fused = cu.fit_modal(batch, modes, progress=False)
    separate = cu.fit_modal(batch, modes, fuse=False, progress=False)
    fig = plot_circle_fit(fused, batch, 0, "sway", ("y", "pzt"))
    ax = fig.axes[0]
    circle = fused.models[0].mode("sway").diagnostics["y/pzt"]["circle"]
    ring = ax.lines[0].get_xydata()
    np.testing.assert_allclose(
        np.hypot(*(ring - [circle.center.real, circle.center.imag]).T), circle.radius, rtol=1e-12
    )
    assert "Hz" in ax.get_legend().get_texts()[-1].get_text()
    fig = plot_modal_fit(batch, 0, [separate, fused])
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert labels == ["data", "model, 16 states", "model, 10 states"]
    assert fig.axes[-1].get_xlabel() == "frequency [Hz]"
    fig = plot_sweep_rates(fused, 0, "torsion1")
    assert len(fig.axes[0].lines) == 4  # two channels, fused, ωn marker
    with pytest.raises(ValueError, match="not fused|no fused"):
        plot_sweep_rates(separate, 0)
    with pytest.raises(ValueError, match="channel"):
        plot_circle_fit(fused, batch, 0, "coil", ("y", "pzt"))
