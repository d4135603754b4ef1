"""Identification from sampled data: exact ZOH basis of the polish (issue 9 item 2)."""

import warnings

import control
import numpy as np
import pytest
import scipy.signal

import ctrl_uncertain as cu
from ctrl_uncertain.data.measurement import Measurement, zoh_response
from ctrl_uncertain.modal.fit import fit_plant
from ctrl_uncertain.modal.polish import ModeGroup, polish_plant, zoh_basis, zoh_mode_coefficients
from ctrl_uncertain.reduction.pointwise import refine_pointwise

TS = np.pi / 1.26e5
HZ = 2 * np.pi


@pytest.mark.parametrize(
    "wnt, zeta",
    [(0.1, 0.01), (0.96, 0.015), (2.2, 0.03), (2.9, 0.2), (4.5, 0.02), (1.5, 1.0), (1.0, 1.7)],
)
def test_zoh_basis_matches_cont2discrete_and_c2d(wnt, zeta):
    """Eqs. Z1-Z3 against scipy and python-control, in units of the sample time."""
    t = 1.0
    z = np.exp(1j * np.linspace(0.01, 3.1, 25))
    h_b, h_a = zoh_basis(z, [wnt], [zeta], t)
    a = np.array([[0.0, 1.0], [-(wnt**2), -2 * zeta * wnt]])
    b = np.array([[0.0], [1.0]])
    for c, h in ((np.array([[1.0, 0.0]]), h_b[0]), (np.array([[0.0, 1.0]]), h_a[0])):
        ad, bd, cd, dd, _ = scipy.signal.cont2discrete((a, b, c, np.zeros((1, 1))), t, "zoh")
        ref = np.array([(cd @ np.linalg.solve(x * np.eye(2) - ad, bd))[0, 0] for x in z])
        np.testing.assert_allclose(h, ref, rtol=1e-12)
        ref2 = control.c2d(control.ss(a, b, c, 0), t, "zoh")(z).ravel()
        np.testing.assert_allclose(h, ref2, rtol=1e-12)
    d1, d0, *_ = zoh_mode_coefficients([wnt], [zeta], t)
    poles = np.roots([1.0, d1[0], d0[0]])
    lam = np.roots([1.0, 2 * zeta * wnt, wnt**2])
    np.testing.assert_allclose(
        np.sort_complex(poles), np.sort_complex(np.exp(lam * t)), rtol=1e-12
    )


def test_zoh_rigid_body_and_scale_invariance():
    """Eq. Z4, and ZOH[1/den] at (ωn, T) = ZOH at (ωn c, T/c) / c² (time units)."""
    z = np.exp(1j * np.linspace(0.05, 3.0, 20))
    ref = control.c2d(control.tf([1.0], [1.0, 0.0, 0.0]), 1.0, "zoh")(z).ravel()
    np.testing.assert_allclose((z + 1) / (2 * (z - 1) ** 2), ref, rtol=1e-12)
    h1, a1 = zoh_basis(z, [HZ * 6.1e3], [0.015], TS)
    h2, a2 = zoh_basis(z, [HZ * 6.1e3 * TS], [0.015], 1.0)
    np.testing.assert_allclose(h1, h2 * TS**2, rtol=1e-12)
    np.testing.assert_allclose(a1, a2 * TS, rtol=1e-12)


def _small_sampled(noise=0.0, seed=0):
    """Rigid body + 2 modes + D, measured exactly through ZOH, L = 300 up to 0.97 Nyquist."""
    wn, zeta, res = np.array([HZ * 5e3, HZ * 14e3]), np.array([0.02, 0.01]), [3e8, 2e9]
    omega = np.linspace(HZ * 200, 0.97 * np.pi / TS, 300)
    modes = [(0.0, 0.0, 1e9)] + list(zip(wn, zeta, res, strict=True))
    sys = sum(
        (control.tf([r], [1.0, 2 * z * w, w**2]) for w, z, r in modes),
        control.tf([0.05], [1.0]),
    )
    frf = zoh_response(control.ss(sys), omega, Measurement(TS))
    rng = np.random.default_rng(seed)
    frf = frf * (
        1 + noise * (rng.standard_normal(frf.shape) + 1j * rng.standard_normal(frf.shape))
    )
    return omega, frf, modes


def _groups(modes, off=1.0):
    return [ModeGroup(((0, 0),), 0.0, 0.0, "rigid")] + [
        ModeGroup(((0, 0),), w * (1 + 2e-3 * off), z * (1 + 0.2 * off))
        for _, (w, z, _) in enumerate(modes[1:])
    ]


def test_polish_with_sample_time_recovers_continuous_modes_exactly():
    omega, frf, modes = _small_sampled()
    res = polish_plant(omega, frf, _groups(modes), sample_time=TS)
    for k, (w, z, r) in enumerate(modes):
        if w:
            assert abs(res.wn[k] / w - 1) < 1e-10 and abs(res.zeta[k] / z - 1) < 1e-8
        assert abs(res.coefficients[k][(0, 0)] / r - 1) < 1e-8
    assert abs(res.feedthrough[0, 0] - 0.05) < 1e-8
    # ignoring the hold (continuous basis) on the same data is clearly biased
    cont = polish_plant(omega, frf, _groups(modes))
    assert abs(cont.zeta[2] / modes[2][1] - 1) > 1e-3
    assert cont.cost > 1e6 * max(res.cost, 1e-30)


def test_polish_multirate_hold_recovers_modes_exactly():
    """Eq. M2: data through a ZOH at Ts/4 (output at Ts); the basis at h = Ts/4 recovers
    the continuous modes, the plain-ZOH basis (N = 1) on the same data does not."""
    omega, _, modes = _small_sampled()
    sys = sum(
        (control.tf([r], [1.0, 2 * z * w, w**2]) for w, z, r in modes),
        control.tf([0.05], [1.0]),
    )
    frf = zoh_response(control.ss(sys), omega, Measurement(TS, hold_divisions=4))
    res = polish_plant(omega, frf, _groups(modes), sample_time=TS, hold_divisions=4)
    for k, (w, z, r) in enumerate(modes):
        if w:
            assert abs(res.wn[k] / w - 1) < 1e-10 and abs(res.zeta[k] / z - 1) < 1e-8
        assert abs(res.coefficients[k][(0, 0)] / r - 1) < 1e-8
    wrong = polish_plant(omega, frf, _groups(modes), sample_time=TS)
    assert abs(wrong.zeta[2] / modes[2][1] - 1) > 1e-3
    assert wrong.cost > 1e6 * max(res.cost, 1e-30)
    for bad in (0, 2.5, True):
        with pytest.raises(ValueError, match="hold_divisions"):
            polish_plant(omega, frf, _groups(modes), sample_time=TS, hold_divisions=bad)


def test_polish_sample_time_validation():
    omega, frf, modes = _small_sampled()
    with pytest.raises(ValueError, match="sample_time"):
        polish_plant(omega, frf, _groups(modes), sample_time=-1.0)
    with pytest.raises(ValueError, match="sample_time.*Nyquist"):
        polish_plant(omega, frf, _groups(modes), sample_time=1.2 * TS)


# ----------------------------------------------------------------- full pipeline (slow)
@pytest.fixture(scope="module")
def modes():
    return cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)


def _errors(models, truth):
    out = {}
    for p, model in enumerate(models):
        for mode in model.modes:
            true = truth.plants[p].mode(mode.name)
            e = out.setdefault(mode.name, [0.0, 0.0, {}])
            if mode.kind == "resonant":
                e[0] = max(e[0], abs(mode.wn / true.wn - 1))
                e[1] = max(e[1], abs(mode.zeta / true.zeta - 1))
            for i, j in zip(*np.nonzero(true.residues), strict=True):
                e[2][j] = max(e[2].get(j, 0.0), abs(mode.residues[i, j] / true.residues[i, j] - 1))
    return out


def _with_measurement(batch, truth, frf=None):
    m = Measurement(truth.sample_time, delay=truth.delay)
    return cu.FRFBatch(
        batch.omega,
        batch.frf if frf is None else frf,
        batch.inputs,
        batch.outputs,
        batch.plants,
        measurement=m,
    )


@pytest.mark.slow
def test_fit_plant_exact_on_zoh_data_of_listed_modes(modes):
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.0, seed=5, sampled=True)
    m = Measurement(truth.sample_time, delay=truth.delay)
    clean = zoh_response(truth.plants[0].statespace(listed_only=True), batch.omega, m)[None]
    model, _ = fit_plant(_with_measurement(batch, truth, clean), 0, modes)
    for name, (ew, ez, eb) in _errors([model], truth).items():
        assert ew < 1e-8 and ez < 1e-8 and max(eb.values()) < 1e-8, (name, ew, ez, eb)
    np.testing.assert_allclose(model.feedthrough, truth.plants[0].feedthrough, atol=1e-9)
    assert model.delay == truth.delay


def _summary(err):
    res = {k: v for k, v in err.items() if k != "rigid"}
    strong = [b for k, v in err.items() for j, b in v[2].items() if (k, j) != ("torsion2", 1)]
    return {
        "wn": max(v[0] for v in res.values()),
        "zeta": max(v[1] for v in res.values()),
        "b0": max(strong),
        "b0_weak": err["torsion2"][2][1],
    }


@pytest.fixture(scope="module")
def noisy_fits(modes):
    """One plant at 0.5 % noise: unsampled, sampled ZOH-aware, and sampled ignoring the
    hold (the current continuous fit, given the known delay)."""
    plain, truth_c = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.005, seed=5)
    sampled, truth = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.005, seed=5, sampled=True)
    meas = _with_measurement(sampled, truth)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref, _ = fit_plant(plain, 0, modes)
        zoh, _ = fit_plant(meas, 0, modes)
        # the same data without the measurement (dual_stage_hdd(sampled=True) attaches
        # it): a continuous fit given the known delay
        plain_data = cu.FRFBatch(sampled.omega, sampled.frf, sampled.inputs, sampled.outputs)
        ignore, _ = fit_plant(plain_data, 0, modes, delay=truth.delay)
    return {
        "sampled": sampled,
        "truth": truth,
        "unsampled": _summary(_errors([ref], truth_c)),
        "zoh": _summary(_errors([zoh], truth)),
        "ignore": _summary(_errors([ignore], truth)),
    }


@pytest.mark.slow
def test_sampled_accuracy_matches_unsampled(noisy_fits):
    """ZOH-aware fit on sampled data: within 2x of the unsampled accuracy (same noise)."""
    ref, zoh = noisy_fits["unsampled"], noisy_fits["zoh"]
    for key in ("wn", "zeta", "b0_weak"):
        assert zoh[key] <= 2.0 * max(ref[key], 1e-5), (key, zoh[key], ref[key])
    # strong b0: the sway PZT constant is limited by the aliased 55 kHz PZT mode, a broad
    # z-domain pole right over sway (a fit started at the true poles with exactly the true
    # nuisance set gives the same 6.9e-4 on this plant): an information limit of the
    # sampled data, not a bias (the noise-free test recovers it to 1e-8); over 2 plants the
    # ratio is 1.6 (benchmarks/sampled.py)
    assert zoh["b0"] <= 4.0 * ref["b0"] and zoh["b0"] < 1e-3, (zoh["b0"], ref["b0"])
    # ignoring the hold (continuous basis on sampled data) is clearly worse
    ignore = noisy_fits["ignore"]
    for key in ("wn", "zeta", "b0"):
        assert ignore[key] > 10 * zoh[key], (key, ignore[key], zoh[key])


def test_multirate_hold_identification(modes):
    """dual_stage_hdd(sampled=True, hold_divisions=4): the fit with the right measurement
    (eq. M2) is as accurate as the plain-ZOH sampled fit (within 2x); treating the same
    data as a plain ZOH at Ts (wrong measurement) is far off. One plant, L = 300."""
    kw = dict(n_plants=1, noise=0.005, seed=5, sampled=True, n_freq=300)
    plain, truth1 = cu.datasets.dual_stage_hdd(**kw)
    multi, truth4 = cu.datasets.dual_stage_hdd(hold_divisions=4, **kw)
    assert multi.measurement.hold_divisions == 4
    # the plain ZOH at Ts with the delay outside the hold (delay 2 h here, so the data
    # are those of main; a wrong model with the fraction Ts/2 inside a hold at Ts instead
    # makes the polish crawl for over 10 minutes: see the issue-15 report)
    wrong = cu.FRFBatch(
        multi.omega,
        multi.frf * np.exp(1j * multi.omega * truth4.delay),
        multi.inputs,
        multi.outputs,
        multi.plants,
        measurement=Measurement(truth4.sample_time),
    )
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ref = _summary(_errors([fit_plant(plain, 0, modes)[0]], truth1))
        right = _summary(_errors([fit_plant(multi, 0, modes)[0]], truth4))
        n_right = len(caught)
        bad = _summary(_errors([fit_plant(wrong, 0, modes)[0]], truth4))
    # the wrong model form is named, and its growth of nuisance pairs is bounded (by
    # 1.5x the rational fit's pairs per channel) instead of crawling to ~116 pairs
    form = [w for w in caught if "model form may not match" in str(w.message)]
    assert len(form) == 1 and caught.index(form[0]) >= n_right, [str(w.message) for w in form]
    for key in ("wn", "zeta", "b0", "b0_weak"):
        assert right[key] <= 2.0 * max(ref[key], 1e-5), (key, right[key], ref[key])
    # reading the same data as a plain ZOH is clearly worse (measured with the growth
    # bounded: ωn ~150x, b0 ~90x, ζ 40-55x the right fit's error)
    for key in ("wn", "zeta", "b0"):
        assert bad[key] > 10 * right[key], (key, bad[key], right[key])


@pytest.fixture(scope="module")
def listed_fits(modes):
    """Sampled data of the listed modes only (+ 0.5 % noise), so that the models hold
    every mode of the data and only the hold differs: the paper's circle-fit model
    ignoring the hold, and the ZOH-aware fit."""
    sampled, truth = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.0, seed=5, sampled=True)
    m = Measurement(truth.sample_time, delay=truth.delay)
    clean = zoh_response(truth.plants[0].statespace(listed_only=True), sampled.omega, m)
    rng = np.random.default_rng(11)
    e = (rng.standard_normal(clean.shape) + 1j * rng.standard_normal(clean.shape)) / np.sqrt(2)
    frf = (clean * (1 + 0.005 * e))[None]
    raw = cu.FRFBatch(sampled.omega, frf, sampled.inputs, sampled.outputs, sampled.plants)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paper, _ = fit_plant(raw, 0, modes, polish=False, delay=truth.delay)
        zoh, _ = fit_plant(_with_measurement(raw, truth, frf), 0, modes)
    return raw, truth, paper, zoh


def _refine_hi(sys, omega, frf, x, hi):
    res = refine_pointwise(sys, control.frd(frf, omega))
    g0, g1 = sys(x), res.sys(x)
    return {
        "J": res.cost[-1],
        "fit_hi": np.sqrt(np.mean(np.abs(g1[..., hi] / frf[..., hi] - 1) ** 2)),
        "change_hi": np.sqrt(np.mean(np.abs(g1[..., hi] / g0[..., hi] - 1) ** 2)),
    }


@pytest.mark.slow
def test_refinement_no_spurious_dynamics_near_nyquist(listed_fits):
    """Fig. 5: a continuous model refined against sampled data (hold ignored) must bend
    near Nyquist to follow the hold's distortion; the ZOH-aware model, sampled exactly with
    its delay (eq. M1: the fraction of a sample inside the hold), already fits there
    (noise level) and the refinement barely moves it."""
    from ctrl_uncertain.uncertainty import c2d_delay

    batch, truth, paper, zoh = listed_fits
    omega = batch.omega
    hi = omega > 0.7 * np.pi / truth.sample_time
    frf = batch.frf[0] * np.exp(1j * omega * truth.delay)  # known delay removed
    before = _refine_hi(paper.to_statespace(), omega, frf, 1j * omega, hi)
    sysd = c2d_delay(zoh.to_statespace(), truth.sample_time, truth.delay)
    after = _refine_hi(sysd, omega, batch.frf[0], np.exp(1j * omega * truth.sample_time), hi)
    print({"before": before, "after": after})
    assert after["J"] < 0.05 * before["J"]
    assert after["fit_hi"] < 0.02  # noise level 0.5 %
    assert after["fit_hi"] < 0.2 * before["fit_hi"]
    assert after["change_hi"] < 0.1 * before["change_hi"]


def _listed_polish(known_delay, delay):
    """Polish of the listed modes of a noise-free sampled dual_stage_hdd plant (data of
    the listed modes only, computational delay ``delay``), started 0.1 % / 10 % off."""
    batch, truth = cu.datasets.dual_stage_hdd(
        n_plants=1, noise=0.0, seed=5, sampled=True, delay=delay
    )
    m, plant = batch.measurement, truth.plants[0]
    frf = zoh_response(plant.statespace(listed_only=True), batch.omega, m)
    frf = frf * np.exp(1j * batch.omega * m.delay)  # the known delay removed, as fit_plant
    listed = [md for md in plant.modes if md.listed]
    groups = [
        ModeGroup(md.channels, md.wn * (1 + 1e-3), md.zeta * 1.1)
        if md.kind == "resonant"
        else ModeGroup(md.channels, 0.0, 0.0, "rigid")
        for md in listed
    ]
    r = polish_plant(batch.omega, frf, groups, sample_time=m.sample_time, known_delay=known_delay)
    res = [k for k, md in enumerate(listed) if md.kind == "resonant"]
    return {
        "wn": max(abs(r.wn[k] / listed[k].wn - 1) for k in res),
        "zeta": max(abs(r.zeta[k] / listed[k].zeta - 1) for k in res),
        "b0": max(
            abs(r.coefficients[k][c] / md.residues[c] - 1)
            for k, md in enumerate(listed)
            for c in md.channels
        ),
        "D": np.max(np.abs(r.feedthrough - plant.feedthrough)),
    }


def test_polish_fractional_delay_exact_and_the_old_model_biased():
    """τ = T/2 (issue 15): the basis of eq. ZD (delay inside the hold, D z^{ε/h−1})
    recovers ωn, ζ, b0 and D of exact data to rounding; the model before the fix (plain
    ZOH images with the delay removed outside the hold, eq. ZD with ε = 0) is biased."""
    ts = np.pi / 1.26e5
    exact = _listed_polish(known_delay=ts / 2, delay=ts / 2)
    assert max(exact["wn"], exact["zeta"], exact["b0"]) < 1e-9, exact  # seen 5e-14
    assert exact["D"] < 1e-9, exact
    old = _listed_polish(known_delay=0.0, delay=ts / 2)
    # measured: ωn 4.3e-3, ζ 0.11, b0 0.13
    assert old["wn"] > 1e-3 and old["zeta"] > 1e-2 and old["b0"] > 1e-2, old
    # a whole number of samples is the plain ZOH: both agree and are exact
    whole = _listed_polish(known_delay=ts, delay=ts)
    assert max(whole["wn"], whole["zeta"], whole["b0"]) < 1e-9, whole
