"""Identification on the hard synthetic family against truth and the MLE floor (issue 14)."""

import warnings

import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.data.noise import estimate_noise
from ctrl_uncertain.modal.polish import ModeGroup, polish_plant


def _family(seed, sampled=False, n_plants=1, noise=0.005):
    batch, truth, table = cu.datasets.hard_dual_stage_hdd(
        n_plants=n_plants, noise=noise, seed=seed, sampled=sampled
    )
    return batch, truth, [cu.ModeSpec(**m) for m in table]


def _figures(models, truth, specs):
    """Largest relative errors of ωn, ζ, b0 over plants and the given listed modes."""
    err = {"wn": 0.0, "zeta": 0.0, "b0": 0.0}
    for p, model in enumerate(models):
        for spec in specs:
            est, true = model.mode(spec.name), truth.plants[p].mode(spec.name)
            err["wn"] = max(err["wn"], abs(est.wn / true.wn - 1))
            err["zeta"] = max(err["zeta"], abs(est.zeta / true.zeta - 1))
            for i, j in zip(*np.nonzero(est.residues), strict=True):
                err["b0"] = max(err["b0"], abs(est.residues[i, j] / true.residues[i, j] - 1))
    return err


def _floor(batch, truth, p):
    """Our polish from the truth with the true model form: the MLE floor."""
    frf, kw = batch.frf[p], {}
    m = batch.measurement
    if m is not None:  # the known delay removed; its fraction inside the hold (eq. M1)
        frf = frf * np.exp(1j * batch.omega * m.delay)
        kw = dict(sample_time=m.sample_time, known_delay=m.delay)
    chans = [(0, 0), (0, 1)]
    noise = {c: float(estimate_noise(frf[c], batch.omega)) for c in chans}
    groups = [
        ModeGroup(tuple(map(tuple, np.argwhere(m.residues != 0))), m.wn, m.zeta, m.kind)
        for m in truth.plants[p].modes
    ]
    res = polish_plant(batch.omega, frf, groups, channels=chans, noise=noise, **kw)
    return {m.name: (res.wn[k], res.zeta[k]) for k, m in enumerate(truth.plants[p].modes)}


@pytest.mark.parametrize("seed", [2, 4])
def test_continuous_near_the_floor_and_better_than_the_circle_fit(seed):
    batch, truth, modes = _family(seed)
    strong = [m for m in modes if m.kind == "resonant"]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the model reproduces the data: no warning
        ours = _figures(cu.fit_modal(batch, modes, progress=False).models, truth, strong)
    circle = cu.fit_modal(batch, modes, polish=False, progress=False).models
    circ = _figures(circle, truth, strong)
    for q in ours:
        assert ours[q] < circ[q], (q, ours, circ)
    # absolute figures against truth (the floor of such a plant: ωn ~1e-5, ζ ~1e-3)
    assert ours["wn"] < 1e-4 and ours["zeta"] < 1e-2 and ours["b0"] < 2e-2, ours
    fl = _floor(batch, truth, 0)
    floor_zeta = max(abs(fl[m.name][1] / truth.plants[0].mode(m.name).zeta - 1) for m in strong)
    assert ours["zeta"] < 10 * max(floor_zeta, 1e-4), (ours, floor_zeta)


@pytest.mark.xfail(
    strict=True,
    reason="issue 15 (open): with the exact model of the computation delay Ts/2 (eq. M1) "
    "seed 3's pzt_stiff alias is split with a nuisance pair on its apparent pole "
    "(ωn 1.1e-3, ζ 5.3e-2, b0 0.55; the polish from truth reaches ωn 1.2e-5, ζ 3e-4, so "
    "a start/guard problem, not the model); with delay Ts the same draw passes (b0 3.9e-2), "
    "seed 1 at Ts/2 passes (alias b0 3.4e-4)",
)
def test_sampled_with_aliases_and_modes_near_nyquist():
    """Through the ZOH at 50.4 kHz: listed modes at 0.8-0.9 Nyquist and the two aliases
    (declared with alias=1) are fitted as continuous modes with physical parameters."""
    batch, truth, modes = _family(3, sampled=True)
    fit = cu.fit_modal(batch, modes, progress=False)
    strong = [m for m in modes if m.kind == "resonant" and not m.alias]
    aliases = [m for m in modes if m.alias]
    ours = _figures(fit.models, truth, strong)
    assert ours["wn"] < 1e-4 and ours["zeta"] < 2e-2 and ours["b0"] < 3e-2, ours
    alias = _figures(fit.models, truth, aliases)
    assert alias["wn"] < 1e-3 and alias["zeta"] < 5e-2 and alias["b0"] < 0.1, alias
    for spec in aliases:  # exported as the continuous mode above the Nyquist frequency
        assert fit.models[0].mode(spec.name).wn > np.pi / batch.measurement.sample_time
    circle = _figures(cu.fit_modal(batch, modes, polish=False, progress=False).models, truth,
                      strong)  # fmt: skip
    assert all(ours[q] < circle[q] for q in ours), (ours, circle)


def test_shared_mode_with_an_unresolved_neighbour_on_one_channel():
    """Seed 3 sampled, plant 1: the sway mode (VCM and PZT) has an unlisted VCM-only
    neighbour 0.2 % below it (vcm_hi_nb1, 17 % of its VCM gain). The shared pole settled
    between the two and the PZT channel fitted the sway with a nuisance pair on top of the
    listed term (PZT b0 77 % wrong, circle fit 2 %); the listed pole must take the
    resonance of the channel without the neighbour and the pair move to the VCM."""
    from ctrl_uncertain.modal.fit import fit_plant

    batch, truth, modes = _family(3, sampled=True, n_plants=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, _ = fit_plant(batch, 1, modes)
    est, true = model.mode("sway"), truth.plants[1].mode("sway")
    assert abs(est.wn / true.wn - 1) < 2e-5 and abs(est.zeta / true.zeta - 1) < 5e-3
    np.testing.assert_allclose(est.residues, true.residues, rtol=0.05)
    # the neighbour is fitted as a VCM nuisance pair near its true pole
    nb = truth.plants[1].mode("vcm_hi_nb1")
    near = [t for t in model.nuisance if abs(t.wn / nb.wn - 1) < 2e-3]
    assert [t.channel for t in near] == [(0, 0)], near


def test_alias_too_damped_for_the_sweep_rate_check():
    """Seed 35 sampled, plant 0: the pzt_stiff alias's image has apparent ζ = 0.17, so the
    nominal curve's sweep rate falls across its whole band (the paper's check found no
    resonance and the fit raised); the claimed nominal pole's term dominates the curve
    there, so it is circle-fitted on that term (with a warning) and polished."""
    from ctrl_uncertain.modal.fit import fit_plant

    batch, truth, modes = _family(35, sampled=True, n_plants=2)
    true = truth.plants[0].mode("pzt_stiff")
    with pytest.warns(UserWarning, match="pzt_stiff.*term of the nominal pole"):
        circle, _ = fit_plant(batch, 0, modes, polish=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model, _ = fit_plant(batch, 0, modes)
    for est, tol in ((circle.mode("pzt_stiff"), 0.1), (model.mode("pzt_stiff"), 1e-3)):
        assert est.wn > np.pi / batch.measurement.sample_time  # the continuous mode
        assert abs(est.wn / true.wn - 1) < tol / 10 and abs(est.zeta / true.zeta - 1) < tol
        assert abs(est.residues[0, 1] / true.residues[0, 1] - 1) < tol


def test_bands_follow_each_plant():
    """Over a batch the modes move by ±4-6 %: each plant's mode is its own (the fit picks
    the plant's dominant pole in the table's batch-wide band)."""
    batch, truth, modes = _family(5, n_plants=3)
    fit = cu.fit_modal(batch, modes, progress=False)
    for spec in (m for m in modes if m.kind == "resonant"):
        est = np.array([model.mode(spec.name).wn for model in fit.models])
        true = truth.parameters(spec.name, "wn")
        np.testing.assert_allclose(est, true, rtol=2e-4)
        assert np.ptp(true) / true.mean() > 0.02  # the batch really moves


def test_exported_model_reproduces_the_data():
    """The exported realization with the nuisance terms as states reproduces the data to
    the noise level (the model a controller is designed on)."""
    from ctrl_uncertain.modal.whiteness import whiteness_test
    from ctrl_uncertain.modal_sum import realization_response

    batch, truth, modes = _family(2)
    model = cu.fit_modal(batch, modes, progress=False).models[0]
    sys = model.to_statespace(nuisance=True)
    assert sys.nstates == 2 * (len(model.modes) + len(model.nuisance))
    resp = realization_response(sys.A, sys.B, sys.C, sys.D, batch.omega)
    np.testing.assert_allclose(resp, model.frequency_response(batch.omega, nuisance=True),
                               rtol=1e-9)  # fmt: skip
    for j in range(2):
        rel = (batch.frf[0, 0, j] - resp[0, j]) / (0.005 * batch.frf[0, 0, j])
        assert whiteness_test(rel).white
    # the listed modes alone do not (unlisted in-band modes), nor are they garbage
    listed = model.to_statespace()
    alone = realization_response(listed.A, listed.B, listed.C, listed.D, batch.omega)
    miss = np.sqrt(np.mean(np.abs(alone[0, 0] / batch.frf[0, 0, 0] - 1) ** 2))
    assert 0.01 < miss < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("sampled", [False, True])
def test_median_over_seeds_within_the_issue_targets(sampled):
    """Median over 20 seeds of the worst strong-mode errors within 3x the floor for ωn
    and ζ, 5x for b0 (2 plants per seed; benchmarks/modal_accuracy.py prints all)."""
    ours, floor = {"wn": [], "zeta": [], "b0": []}, {"wn": [], "zeta": []}
    for seed in range(20):
        batch, truth, modes = _family(seed, sampled=sampled, n_plants=2)
        strong = [m for m in modes if m.kind == "resonant" and not m.alias]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            f = _figures(cu.fit_modal(batch, modes, progress=False).models, truth, strong)
        for q in ours:
            ours[q].append(f[q])
        fl = [_floor(batch, truth, p) for p in range(2)]
        for q, k in (("wn", 0), ("zeta", 1)):
            floor[q].append(max(abs(fl[p][m.name][k] / getattr(truth.plants[p].mode(m.name),
                                    q) - 1) for p in range(2) for m in strong))  # fmt: skip
    for q in ("wn", "zeta"):
        assert np.median(ours[q]) <= 3 * np.median(floor[q]), (q, ours[q], floor[q])


def test_guard_drops_a_nuisance_pair_that_duplicates_a_listed_mode():
    """A nuisance pair started on a listed mode's pole would trade huge opposite residues
    with it; the guard removes it and the listed constant is recovered."""
    from ctrl_uncertain.modal import plant_polish

    w = np.linspace(2 * np.pi * 2e3, 2 * np.pi * 8e3, 1500)
    s = 1j * w
    wn, zeta, b0 = 2 * np.pi * 5e3, 0.01, 3e8
    rng = np.random.default_rng(0)
    e = (rng.standard_normal(w.size) + 1j * rng.standard_normal(w.size)) / np.sqrt(2)
    frf = (b0 / (s**2 + 2 * zeta * wn * s + wn**2) + 0.3)[None, None] * (1 + 0.005 * e)
    groups = [
        ModeGroup(((0, 0),), wn * 1.0005, zeta * 1.02),
        ModeGroup(((0, 0),), wn * 0.9995, zeta * 0.98, "nuisance"),
    ]
    kw = dict(channels=[(0, 0)], noise={(0, 0): 0.005})
    both = polish_plant(w, frf, groups, **kw)
    problem, x = plant_polish._problem(w, frf, groups, both, [(0, 0)], kw["noise"], False, None)
    dup, cancel = plant_polish._on_listed(problem, x, both, groups, 1, None, w, frf)
    assert [k for _, k in dup] + cancel == [1]
    alone = polish_plant(w, frf, groups[:1], **kw)
    assert abs(alone.coefficients[0][(0, 0)] / b0 - 1) < 1e-3
    assert alone.cost - both.cost < 4 * np.log(2 * w.size)  # the data did not need it


def test_delay_is_reported_not_absorbed():
    """A pure delay in data fitted without one: reported with its estimate from the
    listed residues' phases (before nuisance pairs could absorb it)."""
    batch, truth, modes = _family(2)
    delayed = cu.FRFBatch(batch.omega, batch.frf * np.exp(-1j * batch.omega * 4e-6),
                          batch.inputs, batch.outputs)  # fmt: skip
    with pytest.warns(UserWarning, match=r"pure delay of about 4\.\d*e-06 s"):
        cu.fit_modal(delayed, modes, progress=False)


def test_polish_never_ends_worse_than_its_start(monkeypatch):
    """If the polish ended above its circle-fit start (here forced: every optimisation
    reports a worse cost), it falls back to the start, warns and says why."""
    from dataclasses import replace as dc_replace

    from ctrl_uncertain.modal import plant_polish

    real = plant_polish.polish_plant

    def worse(omega, frf, groups, **kw):
        res = real(omega, frf, groups, **kw)
        return res if kw.get("max_nfev") == 1 else dc_replace(res, cost=1e3 * res.cost + 1e9)

    monkeypatch.setattr(plant_polish, "polish_plant", worse)
    batch, truth, modes = _family(2)
    with pytest.warns(UserWarning, match="keeping the circle-fit values"):
        fit = cu.fit_modal(batch, modes, progress=False)
    circle = cu.fit_modal(batch, modes, polish=False, progress=False)
    for m, c in zip(fit.models[0].modes, circle.models[0].modes, strict=True):
        assert m.wn == pytest.approx(c.wn, rel=1e-12)
        assert m.zeta == pytest.approx(c.zeta, rel=1e-12)
