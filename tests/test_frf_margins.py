"""Loop margins on the measured FRFs as a design constraint (robust/frf_margins.py)."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
import ctrl_uncertain.robust.frf_margins as fm
from ctrl_uncertain.robust import (
    FRFMargins,
    MarginThresholds,
    frf_loop_checks,
    robust_h2syn,
    sampled_problem,
    servo_design,
)
from ctrl_uncertain.robust._scaling import _PlantScaling
from ctrl_uncertain.robust.frf_margins import _LoopPenalty


@pytest.fixture(scope="module")
def sampled_batch():
    return cu.datasets.dual_stage_hdd(n_plants=4, seed=0, sampled=True)


def test_disks_pass_through_the_margin_points():
    # eq. M1: −g and −1/g on the gain disk's rim, e^{j(π ± PM)} on the S disk's rim
    t = MarginThresholds(gain_db=4.0, phase_deg=30.0, sensitivity_db=6.0)
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=1, seed=0)
    m = FRFMargins(batch, t)
    g = 10 ** (4.0 / 20)
    c, r = m.centres, m.radii
    np.testing.assert_allclose(np.abs(np.array([-g, -1 / g]) - c[1]), r[1], rtol=1e-12)
    pm = np.exp(1j * np.radians([150.0, 210.0]))
    np.testing.assert_allclose(np.abs(pm - c[0]), r[0], rtol=1e-12)
    # a larger |S| limit than the phase margin's: the S disk is the 1/S_max one
    m2 = FRFMargins(batch, MarginThresholds(4.0, 10.0, 3.0))
    assert m2.radii[0] == pytest.approx(10 ** (-3.0 / 20))


@pytest.mark.parametrize("eig_cond", [1e8, 0.0])  # eigenvectors, and the batched solve
def test_penalty_gradient_matches_finite_differences(monkeypatch, eig_cond):
    monkeypatch.setattr(fm, "_EIG_COND", eig_cond)
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=1, seed=0)
    rng = np.random.default_rng(1)
    F = 0.7 * (rng.standard_normal((3, 2, 200)) + 1j * rng.standard_normal((3, 2, 200)))
    pen = _LoopPenalty(F, np.exp(1j * np.linspace(0.01, 3.1, 200)), FRFMargins(batch))
    n = 6
    mats = [
        0.3 * rng.standard_normal((n, n)),
        rng.standard_normal((n, 1)),
        rng.standard_normal((2, n)),
        0.3 * rng.standard_normal((2, 1)),
    ]
    phi, grads = pen(*mats)
    assert phi > 0  # some lines inside the disks: the test sees the gradient
    h = 1e-6
    for M, gM in zip(mats, grads, strict=True):
        E = rng.standard_normal(M.shape)
        M += h * E
        up = pen(*mats)[0]
        M -= 2 * h * E
        down = pen(*mats)[0]
        M += h * E
        assert (up - down) / (2 * h) == pytest.approx(np.sum(gM * E), rel=1e-6)


def test_met_implies_the_data_checks_pass():
    # a lead-lag of varying gain on continuous data: whenever the loop stays outside
    # the disks of eq. M1, frf_loop_checks finds every margin within the thresholds
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=3, seed=0)
    s = control.tf("s")
    wc = 2 * np.pi * 600.0
    lead = (s + wc / 3) / (s + 3 * wc) / (1 + s / (2 * np.pi * 3e3))
    m = FRFMargins(batch)
    sc = _PlantScaling(1.0, np.ones(0))
    seen = set()
    for gain in np.geomspace(0.3, 30.0, 15):
        kv = gain * 3 * wc**2 / 2e9 * lead
        K = control.ss(control.tf([[kv.num[0][0]], [[0.0]]], [[kv.den[0][0]], [[1.0]]]))
        Kp = -K  # u = +K y for the penalty (eq. M1), K of the doctest is u = −K y
        pen = _LoopPenalty.of(m, sc, ["w", "vcm", "pzt"], 2, 1, 0)
        met = pen.met(*(np.asarray(x, float) for x in (Kp.A, Kp.B, Kp.C, Kp.D)))
        chk = frf_loop_checks(batch, Kp, warn=False)
        seen.add(met)
        if met:
            assert not np.any(chk.fragile & chk.stable)
    assert seen == {True, False}


def test_design_keeps_the_data_margins(sampled_batch):
    # the true plants as the model: the unconstrained robust design has max|S| > 6 dB on
    # the data; with the margins every threshold holds on every FRF
    batch, truth = sampled_batch
    uss = cu.UncertainStateSpace.from_models([p.statespace() for p in truth.plants], n_params=1)
    m = batch.measurement
    sp = sampled_problem(uss, m.sample_time, m.delay)
    kw = dict(max_iter=20, n_samples=10, analysis_samples=20, progress=False)
    args = (sp.P, sp.nmeas, sp.ncon)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        free = robust_h2syn(*args, feedthrough=True, scenarios=sp.matrices, **kw)
        kept = robust_h2syn(
            *args, feedthrough=True, scenarios=sp.matrices, margins=FRFMargins(batch), **kw
        )
    before = frf_loop_checks(batch, free.K, warn=False).worst
    after = frf_loop_checks(batch, kept.K, warn=False).worst
    assert before["max_sensitivity_db"] > 6.0
    assert after["all_stable"]
    assert after["max_sensitivity_db"] <= 6.0
    assert after["gain_margin_db"] >= 4.0 and after["phase_margin_deg"] >= 30.0
    assert kept.history["frf_worst"]["max_sensitivity_db"] == after["max_sensitivity_db"]
    assert kept.analysis.robustly_stable


def test_bad_margins_are_refused(sampled_batch):
    batch, _ = sampled_batch
    with pytest.raises(ValueError, match="thresholds"):
        FRFMargins(batch, MarginThresholds(gain_db=-1.0))
    with pytest.raises(ValueError, match="weight"):
        FRFMargins(batch, weight=0.0)
    with pytest.raises(ValueError, match="batch"):
        FRFMargins("data")
    g = control.ss([[0.0, 1.0], [-4e6, -400.0]], [[0.0, 0.0], [1e6, 2e6]], [[1.0, 0.0]], 0)
    u = cu.UncertainStateSpace.from_ranges(g, {("A", 1, 0): (-4.4e6, -3.6e6)})
    D = [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]
    P = control.ss(1.0, [[1.0, 0.0, 1.0]], [[1.0], [0.0], [1.0]], D)
    with pytest.raises(ValueError, match="margins: expected an FRFMargins"):
        robust_h2syn(P, 1, 1, margins=MarginThresholds())
    with pytest.raises(ValueError, match="margins: need one measurement"):  # 1 control
        robust_h2syn(P, 1, 1, margins=FRFMargins(batch), progress=False)
    with pytest.raises(ValueError, match="margins"):  # thresholds without the FRFs
        servo_design(u, 1e-4, margins=MarginThresholds(), progress=False)
    with pytest.raises(ValueError, match="margins"):  # sampled data, Tustin route
        servo_design(u, batch, route="tustin", margins=True, progress=False)


def _measured_disturbances(batch, seed):
    """A user's disturbances (issue 15.4): a measured fan PSD (Welch, 16 averages) at the
    position, a band-pass rotational vibration (no DC), RRO harmonics, 1 nm noise."""
    from ctrl_uncertain.reduction.h2 import h2_norm
    from ctrl_uncertain.robust import (
        Disturbance,
        PeriodicDisturbance,
        default_disturbances,
        psd_of,
        rigid_body_gain,
    )

    def scaled(h, sigma):
        h = control.ss(h)
        return h * (sigma / h2_norm(h))

    s, w = control.tf("s"), 2 * np.pi
    fan = scaled(
        s * w * 2e3 / (s**2 + 0.9 * w * 2e3 * s + (w * 2e3) ** 2)
        + 0.25 * s * w * 5.2e3 / (s**2 + 0.08 * w * 5.2e3 * s + (w * 5.2e3) ** 2),
        1.2,
    )
    f = np.geomspace(50.0, 2e4, 500)
    psd = psd_of(fan, f) * np.random.default_rng(seed).chisquare(32, f.size) / 32
    accel = scaled(w * 250 * s / ((s + w * 15) * (s + w * 250)), 3e7)
    T = batch.measurement.sample_time
    return [
        default_disturbances()[0],  # runout
        Disturbance.from_psd(f, psd, "position", "fan", unit="nm"),
        Disturbance.from_acceleration(accel, float(np.mean(rigid_body_gain(batch)))),
        PeriodicDisturbance(90.0, 3.0 / np.arange(1, 7), unit="nm"),
        Disturbance.white_noise(2 * T, unit="nm"),
    ]


@pytest.mark.slow
@pytest.mark.parametrize("measured", [False, True], ids=["default", "measured"])
def test_servo_design_works_on_the_true_drives(measured):
    # issue 15's outcome, from noisy sampled FRFs alone: the package's route is stable on
    # every true full-order sampled plant, keeps the data margins, and beats the package's
    # classical design's worst expected 3σ (true plants, the hold and delay, intersample
    # covariance) by 10 % — with the default disturbances, and when the user passes the
    # ones they measured: a fan peak near the crossover puts the nominal H2 controller
    # deep inside the margin disks (the design starts detuned), the band-pass RV leaves
    # DC unexcited (continued flat below its band); both designs are judged with them
    from ctrl_uncertain.robust import classical_design, default_disturbances, sampled_pes
    from ctrl_uncertain.uncertainty import c2d_delay

    batch, truth = cu.datasets.dual_stage_hdd(n_plants=15, seed=0, sampled=True)
    modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    fit = cu.fit_modal(batch, modes, progress=False)
    uss = cu.UncertainStateSpace.from_models(fit.statespaces(data=batch), n_params=3)
    T, tau = batch.measurement.sample_time, batch.measurement.delay
    dists = _measured_disturbances(batch, seed=3) if measured else default_disturbances()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = servo_design(uss, batch, disturbances=dists if measured else None,
                           max_iter=30, n_samples=100, analysis_samples=200,
                           progress=False)  # fmt: skip
        classical = classical_design(batch, fit, disturbances=dists)
    assert res.history["start_noise"] > 0  # the nominal H2 controller misses the margins
    chk = frf_loop_checks(batch, res.K, warn=False).worst
    assert chk["all_stable"] and chk["gain_margin_db"] >= 4.0
    assert chk["phase_margin_deg"] >= 30.0 and chk["max_sensitivity_db"] <= 6.0
    worst = {}
    for name, K in (("robust", res.K), ("classical", classical.K)):
        three_sigma = []
        for p in truth.plants:
            g = p.statespace()
            loop = control.feedback(c2d_delay(g, T, tau), K, sign=1)
            assert np.max(np.abs(loop.poles())) < 1.0, name
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                three_sigma.append(sampled_pes(g, K, T, tau, dists).three_sigma)
        worst[name] = max(three_sigma)
    assert worst["robust"] <= 0.9 * worst["classical"], worst


@pytest.mark.slow
def test_servo_design_on_a_large_hard_family_model_is_stable_on_the_true_drives():
    # hard family seed 2: an 82-state model (the aliased nuisance terms as states), whose
    # box-size continuation alone stalled near 0.73 with a drive unstable; with the
    # full-box stabilisation (robust/_stabilise.py) the design reaches the full box,
    # keeps the data margins, and every true sampled plant is stable
    from ctrl_uncertain.robust import TrackFollowingWeights
    from ctrl_uncertain.uncertainty import c2d_delay

    batch, truth, table = cu.datasets.hard_dual_stage_hdd(n_plants=9, seed=2, sampled=True)
    fit = cu.fit_modal(batch, [cu.ModeSpec(**m) for m in table], progress=False)
    uss = cu.UncertainStateSpace.from_models(fit.statespaces(data=batch), n_params=3)
    assert uss.nominal.nstates > 80
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = servo_design(
            uss,
            batch,
            weights=TrackFollowingWeights(stroke=0.0),
            order=16,
            max_iter=30,
            n_samples=100,
            analysis_samples=200,
            progress=False,
            n_jobs=2,  # the same design as one process, in about 2/3 of the time
        )
    assert res.history["stage_alpha"][-1] == 1.0
    chk = frf_loop_checks(batch, res.K, warn=False).worst
    assert chk["all_stable"] and chk["gain_margin_db"] >= 4.0
    assert chk["phase_margin_deg"] >= 30.0 and chk["max_sensitivity_db"] <= 6.0
    T, tau = batch.measurement.sample_time, batch.measurement.delay
    for p in truth.plants:
        loop = control.feedback(c2d_delay(p.statespace(), T, tau), res.K, sign=1)
        assert np.max(np.abs(loop.poles())) < 1.0


def test_design_keeps_the_given_plants_stable(sampled_batch):
    # robust_h2syn(plants=): the drives' own exactly sampled problems join the scenarios
    # (a one-parameter box does not contain the four drives); every closed loop on them
    # is stable, and its H2 norm is the design's to 1e-9 (the same scaled problem)

    batch, truth = sampled_batch
    models = [p.statespace() for p in truth.plants]
    uss = cu.UncertainStateSpace.from_models(models, n_params=1)
    m = batch.measurement
    sp = sampled_problem(uss, m.sample_time, m.delay)
    plants = sp.plant_matrices(models)
    kw = dict(max_iter=10, n_samples=10, analysis_samples=20, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = robust_h2syn(
            sp.P, sp.nmeas, sp.ncon, feedthrough=True, scenarios=sp.matrices, plants=plants, **kw
        )
    n = sp.P.nominal.nstates
    K = res.K
    for S in plants:
        g = control.ss(S[:n, :n], S[:n, n:], S[n:, :n], S[n:, n:], sp.P.dt)
        loop = g.lft(K, sp.ncon, sp.nmeas)
        assert np.max(np.abs(loop.poles())) < 1.0
    with pytest.raises(ValueError, match="plants: expected an array"):
        robust_h2syn(sp.P, sp.nmeas, sp.ncon, plants=plants[:, :-1], **kw)
    with pytest.raises(ValueError, match="plants: contains NaN"):
        robust_h2syn(sp.P, sp.nmeas, sp.ncon, plants=plants * np.nan, **kw)


def test_detuned_start_is_the_h2_controller_of_an_added_sensor_noise(sampled_batch):
    # the nominal H2 controller misses the data margins (deep inside the disks); the
    # design starts instead from the H2 controller of the same problem with an added
    # white sensor noise (module _synthesis_steps), the least found that meets them.
    # Checked independently: the same controller from sampled_problem with a second
    # noise Disturbance of that RMS
    from ctrl_uncertain.robust import Disturbance, default_disturbances, nominal_h2syn
    from ctrl_uncertain.robust._synthesis_steps import _DETUNE_MAX, _detuned_start

    batch, truth = sampled_batch
    uss = cu.UncertainStateSpace.from_models([p.statespace() for p in truth.plants], n_params=1)
    m = batch.measurement
    sp = sampled_problem(uss, m.sample_time, m.delay)
    margins = FRFMargins(batch)
    K0 = nominal_h2syn(sp.P, 1, 2, feedthrough=True)
    assert frf_loop_checks(batch, K0, warn=False).fragile.any()
    K, gain = _detuned_start(sp.P.nominal, 1, 2, True, margins, lambda K: K, K0)
    assert 0 < gain < _DETUNE_MAX
    assert not frf_loop_checks(batch, K, thresholds=margins.thresholds, warn=False).fragile.any()
    # default noise: intensity σ_n² (one-sided PSD 2σ_n²); the added one g² times that
    sigma_n = cu.robust.TrackFollowingWeights().noise
    extra = Disturbance.white_noise(2.0 * (gain * sigma_n) ** 2, name="extra")
    sp2 = sampled_problem(
        uss, m.sample_time, m.delay, disturbances=[*default_disturbances(), extra]
    )
    K2 = nominal_h2syn(sp2.P, 1, 2, feedthrough=True)
    z = np.exp(1j * batch.omega[::50] * m.sample_time)
    resp = np.array([K(x) for x in z])
    np.testing.assert_allclose(resp, np.array([K2(x) for x in z]), rtol=1e-6)
    # the start that meets the margins already is kept
    assert _detuned_start(sp.P.nominal, 1, 2, True, margins, lambda K: K, K)[1] == 0.0
    # robust_h2syn records it
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = robust_h2syn(sp.P, 1, 2, max_iter=2, n_samples=4, analysis_samples=4,
                           feedthrough=True, scenarios=sp.matrices, margins=margins,
                           progress=False, max_stages=1)  # fmt: skip
    assert res.history["start_noise"] == pytest.approx(gain)
