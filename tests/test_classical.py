"""The classical dual-stage baseline: margins on the data, stability on the true plants."""

import warnings

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.robust.classical import classical_design
from ctrl_uncertain.robust.frf_checks import MarginThresholds, frf_loop_checks
from ctrl_uncertain.robust.intersample import sampled_pes
from ctrl_uncertain.uncertainty import c2d_delay

LIMITS = MarginThresholds(4.0, 30.0, 6.0)  # the acceptance limits


def _meets(chk, t=LIMITS):
    w = chk.worst
    return (
        w["all_stable"]
        and w["gain_margin_db"] >= t.gain_db
        and w["phase_margin_deg"] >= t.phase_deg
        and w["max_sensitivity_db"] <= t.sensitivity_db
    )


@pytest.fixture(scope="module")
def sampled_design():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=15, seed=0, sampled=True)
    des = classical_design(
        batch, crossover_hz=[900.0, 1100.0], handoff_ratios=[3.0], lowpass_ratios=[8.0]
    )
    return batch, truth, des


def test_sampled_design_meets_the_margins_on_every_measured_frf(sampled_design):
    batch, _, des = sampled_design
    assert des.met_targets
    assert des.K.dt == batch.measurement.sample_time
    assert list(des.K.input_labels) == ["pes"]
    assert list(des.K.output_labels) == ["u_vcm", "u_pzt"]
    assert _meets(des.check, des.check.thresholds) and _meets(des.check)
    # a notch sits on the PZT's first torsion (6.1 kHz), found in the data alone
    assert any(n.path == "pzt" and abs(n.freq_hz / 6.1e3 - 1) < 0.03 for n in des.notches)
    # K_negative is the same loop in the u = −K y convention
    chk = frf_loop_checks(batch, des.K_negative, sign=-1, warn=False)
    np.testing.assert_allclose(chk.loop, des.check.loop, rtol=1e-12)


def test_sampled_design_is_stable_on_every_true_full_order_sampled_plant(sampled_design):
    batch, truth, des = sampled_design
    T, tau = batch.measurement.sample_time, batch.measurement.delay
    for p in truth.plants:
        gd = c2d_delay(p.statespace(), T, tau)  # modes above Nyquist alias into the band
        assert np.max(np.abs(control.feedback(gd, des.K, sign=1).poles())) < 1
    # and with margins on the true sampled responses too, not only on the data
    z = np.exp(1j * batch.omega * T)
    frf = np.stack([c2d_delay(p.statespace(), T, tau)(z) for p in truth.plants])
    exact = cu.FRFBatch(
        batch.omega, frf, batch.inputs, batch.outputs, measurement=batch.measurement
    )
    assert _meets(frf_loop_checks(exact, des.K, warn=False))
    r = sampled_pes(truth.plants[0].statespace(), des.K, T, tau)
    assert r.stable and np.isfinite(r.three_sigma)


def test_continuous_design_on_continuous_data_and_true_plants():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=6, seed=2)
    des = classical_design(
        batch, crossover_hz=[1500.0, 1800.0], handoff_ratios=[3.0], lowpass_ratios=[6.0]
    )
    assert des.met_targets and des.K.isctime(strict=True)
    for p in truth.plants:  # every true plant, its out-of-band modes included
        assert np.max(control.feedback(p.statespace(), des.K, sign=1).poles().real) < 0


def test_identified_modes_place_the_notches():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=4, seed=0, sampled=True)
    fit = cu.fit_modal(batch, cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE))
    des = classical_design(
        batch, fit, crossover_hz=[1100.0], handoff_ratios=[3.0], lowpass_ratios=[8.0]
    )
    names = {n.source for n in des.notches}
    assert "torsion1" in names
    t1 = next(n for n in des.notches if n.source == "torsion1")
    wn = np.mean([m.mode("torsion1").wn for m in fit.models]) / (2 * np.pi)
    assert t1.path == "pzt" and t1.freq_hz == pytest.approx(wn, rel=1e-9)
    # the VCM-only coil mode never gets a PZT notch
    assert not any(n.source == "coil" and n.path == "pzt" for n in des.notches)
    assert des.met_targets


def test_another_batch_of_the_family_and_a_ranking_by_pes():
    from ctrl_uncertain.robust.disturbances import Disturbance

    batch, truth = cu.datasets.dual_stage_hdd(
        n_plants=8, seed=7, sampled=True, freq_spread=0.05, noise=0.01
    )
    dists = [
        Disturbance("runout", "position", control.ss(control.tf([5e3], [1.0, 2e3]))),
        Disturbance.white_noise(1e-4),
    ]
    des = classical_design(
        batch,
        disturbances=dists,
        crossover_hz=[800.0, 1000.0, 1200.0],
        handoff_ratios=[3.0, 4.0],
        lowpass_ratios=[8.0],
    )
    assert des.met_targets
    met = [c for c in des.candidates if c["met"]]
    assert des.check.worst["three_sigma"] == pytest.approx(min(c["three_sigma"] for c in met))
    T, tau = batch.measurement.sample_time, batch.measurement.delay
    for p in truth.plants:
        gd = c2d_delay(p.statespace(), T, tau)
        assert np.max(np.abs(control.feedback(gd, des.K, sign=1).poles())) < 1


def test_validation_and_unmet_targets_warn():
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=2, seed=0, sampled=True)
    with pytest.raises(ValueError, match="handoff_ratios"):
        classical_design(batch, handoff_ratios=[0.5])
    with pytest.raises(ValueError, match="crossover_hz"):
        classical_design(batch, crossover_hz=[3e4])
    with pytest.raises(ValueError, match="batch"):
        classical_design("batch")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        warnings.simplefilter("default", DeprecationWarning)  # the dependencies' own
        with pytest.raises(UserWarning, match="no candidate meets"):
            classical_design(
                batch, crossover_hz=[5000.0], handoff_ratios=[3.0], lowpass_ratios=[4.0]
            )
