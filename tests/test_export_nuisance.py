"""Exported design models hold the dynamics the data show (issue 15, item 1).

The nuisance terms of every plant (unlisted, out-of-band and, on sampled data, aliased
modes) are matched across the batch into one structure and exported as states. Checked
against truth: on sampled data of the bundled batch and of the hard family the exported
models reproduce each plant's measured FRF to the data-only noise level, where the
listed modes alone miss it by orders of magnitude, and their z-domain poles are those
of the true modes above the Nyquist frequency.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.modal.common import match_nuisance
from ctrl_uncertain.modal.model import ModalModel, Mode, NuisanceTerm
from ctrl_uncertain.modal_sum import realization_response


def _misfit_to_noise(fit, batch, models):
    """RMS relative misfit / data-only noise, per plant and used channel."""
    out = []
    for p, (m, sys) in enumerate(zip(fit.models, models, strict=True)):
        # as measured (eq. M1): the known delay's fraction sits inside the hold
        resp = realization_response(
            sys.A, sys.B, sys.C, sys.D, batch.omega, fit.hold_time, fit.delay_fraction
        )
        resp = resp * np.exp(-1j * batch.omega * m.delay)
        for c in zip(*np.nonzero(m.noise), strict=True):
            rel = np.sqrt(np.mean(np.abs(batch.frf[p][c] / resp[c] - 1.0) ** 2))
            out.append(rel / m.noise[c])
    return np.array(out)


def _z_pole(wn, zeta, h):
    return np.exp(h * wn * (-zeta + 1j * np.sqrt(max(1.0 - zeta**2, 0.0))))


def _aliased_pole_errors(fit, models, truth, batch):
    """Per strong true mode above Nyquist: z-pole error / distance to the unit circle."""
    h = fit.hold_time
    errors = []
    for m, tp, p in zip(models, truth.plants, range(len(models)), strict=False):
        for tm in tp.modes:
            if tm.listed or tm.kind != "resonant":
                continue
            if tm.wn * np.sqrt(1 - tm.zeta**2) * h < np.pi:
                continue
            zt = _z_pole(tm.wn, tm.zeta, h)
            one = ModalModel((Mode(tm.name, tm.wn, tm.zeta, tm.residues),), 0 * m.feedthrough,
                             m.inputs, m.outputs).to_statespace()  # fmt: skip
            wa = np.abs(np.angle(zt)) / h
            own = realization_response(one.A, one.B, one.C, one.D, np.array([wa]), h)[..., 0]
            for c in tm.channels:
                size = abs(own[c]) / (m.noise[c] * abs(batch.frf[p][c][np.argmin(
                    np.abs(batch.omega - wa))]))  # fmt: skip
                if size < 30.0:  # weak aliases: their poles are as uncertain as the noise
                    continue
                zs = np.array([_z_pole(t.wn, t.zeta, h) for t in m.nuisance if t.channel == c])
                zs = np.where(zs.imag * zt.imag < 0, zs.conj(), zs)
                errors.append(np.min(np.abs(zs - zt)) / (1.0 - abs(zt)))
    return np.array(errors)


@pytest.fixture(scope="module")
def sampled_bundled():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=6, seed=1, sampled=True)
    modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = cu.fit_modal(batch, modes, progress=False)
    return batch, truth, fit


@pytest.fixture(scope="module")
def sampled_hard():
    batch, truth, table = cu.datasets.hard_dual_stage_hdd(n_plants=6, seed=2, sampled=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = cu.fit_modal(batch, [cu.ModeSpec(**m) for m in table], progress=False)
    return batch, truth, fit


@pytest.mark.parametrize("case", ["sampled_bundled", "sampled_hard"])
def test_exported_model_reproduces_sampled_data_to_the_noise(case, request):
    batch, truth, fit = request.getfixturevalue(case)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        full = fit.statespaces(data=batch)
    listed = fit.statespaces(nuisance=False)
    assert len({m.nstates for m in full}) == 1  # one structure over the batch
    ratio_full = _misfit_to_noise(fit, batch, full)
    ratio_listed = _misfit_to_noise(fit, batch, listed)
    # white residual: RMS misfit equals the noise level (ratio 1 ± a few % for 4000 lines)
    assert np.all(ratio_full < 1.1), ratio_full
    # the listed modes alone are far from white (a white residual of 4000 lines has a
    # ratio of 1 within a few %); the hard family's PZT channel misses by ~19x
    assert np.all(ratio_listed > 5.0), ratio_listed
    uss = cu.UncertainStateSpace.from_models(full, n_params=3)
    assert uss.nominal.nstates == full[0].nstates
    errors = _aliased_pole_errors(fit, fit.common_models("spread", batch), truth, batch)
    assert errors.size >= 2 * len(full) if case == "sampled_bundled" else len(full)
    assert np.all(errors < 0.05), errors


def test_default_export_of_sampled_data_holds_the_aliased_modes(sampled_bundled):
    batch, _, fit = sampled_bundled
    models = fit.statespaces(data=batch)  # default: nuisance states on sampled data
    assert models[0].nstates > fit.models[0].to_statespace().nstates
    assert np.all(_misfit_to_noise(fit, batch, models) < 1.1)


def test_certain_terms_are_fixed_in_the_uncertain_model(sampled_bundled):
    batch, _, fit = sampled_bundled
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the majority rule drops a split group here
        spread = cu.UncertainStateSpace.from_models(fit.statespaces("spread"))
        certain = cu.UncertainStateSpace.from_models(fit.statespaces("certain"))
    n_listed = fit.models[0].to_statespace().nstates
    # nuisance blocks (rows of A after the listed modes) vary only with "spread"
    assert np.any(spread.basis[:, n_listed : spread.nominal.nstates, :] != 0)
    assert np.all(certain.basis[:, n_listed : certain.nominal.nstates, :] == 0)


def _model(name, terms):
    mode = Mode("m", 2 * np.pi * 1e3, 0.02, np.array([[1e7]]))
    return ModalModel((mode,), np.zeros((1, 1)), ("u",), ("y",), name, nuisance=tuple(terms),
                      nuisance_feedthrough=np.zeros((1, 1)), noise=np.array([[0.01]]))  # fmt: skip


def test_matching_majority_fill_and_drop_warning():
    w = 2 * np.pi
    t1 = [NuisanceTerm((0, 0), w * f, 0.03, (1.0, 1e8)) for f in (5000, 5100, 4900, 5050)]
    t2 = [NuisanceTerm((0, 0), w * f, 0.01, (0.0, 1e7)) for f in (8000, 8200, 7900)]
    odd = NuisanceTerm((0, 0), w * 3000, 0.01, (0.0, 1e7))
    models = [
        _model("a", [t1[0], t2[0], odd]),
        _model("b", [t2[1], t1[1]]),
        _model("c", [t1[2], t2[2]]),
        _model("d", [t1[3]]),  # t2 missing: present in 3 of 4, filled with the median
    ]
    with pytest.warns(UserWarning, match=r"3000 Hz .* found in 1 of 4 plants"):
        out, groups = match_nuisance(models)
    assert [len(m.nuisance) for m in out] == [2, 2, 2, 2]
    assert [round(t.wn / w) for t in out[1].nuisance] == [5100, 8200]  # own, sorted
    assert round(out[3].nuisance[1].wn / w) == 8000  # median of 8000, 8200, 7900
    assert sum(g.kept for g in groups) == 2
    same, _ = match_nuisance(models[:3], spread=False)
    assert all(m.nuisance == same[0].nuisance for m in same)


def test_bad_nuisance_option(sampled_bundled):
    batch, _, fit = sampled_bundled
    with pytest.raises(ValueError, match="nuisance"):
        fit.statespaces(nuisance="all")
    with pytest.raises(ValueError, match="data"):
        fit.statespaces(data=batch.frf)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [3, 4, 5, 6])
def test_hard_family_draws_reproduce_to_the_noise(seed):
    batch, truth, table = cu.datasets.hard_dual_stage_hdd(n_plants=5, seed=seed, sampled=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = cu.fit_modal(batch, [cu.ModeSpec(**m) for m in table], progress=False)
        full = fit.statespaces(data=batch)
    own = [m.to_statespace(nuisance=True) for m in fit.models]
    # as good as each plant's own fit (which is at the noise unless its fit warned)
    ratio, alone = _misfit_to_noise(fit, batch, full), _misfit_to_noise(fit, batch, own)
    assert np.all(ratio < np.maximum(1.1, 1.05 * alone)), (ratio, alone)
    assert np.all(_misfit_to_noise(fit, batch, fit.statespaces(nuisance=False)) > 5.0)
    errors = _aliased_pole_errors(fit, fit.common_models("spread", batch), truth, batch)
    # z-pole error / the pole's distance to the unit circle (its half-power width)
    assert np.median(errors) < 0.01 and np.all(errors < 0.1), errors


def test_certain_terms_with_data_are_one_term_for_every_plant(sampled_bundled):
    batch, _, fit = sampled_bundled
    models = fit.common_models("certain", batch)
    assert all(m.nuisance == models[0].nuisance for m in models)
    uss = cu.UncertainStateSpace.from_models([m.to_statespace(nuisance=True) for m in models])
    n_listed = fit.models[0].to_statespace().nstates
    assert np.all(uss.basis[:, n_listed : uss.nominal.nstates, :] == 0)


def test_members_on_another_image_move_to_the_majority_image():
    # one z-domain pole seen as its 5 kHz image by three plants and as its 45.4 kHz
    # image (eq. A1, n = 1) by the fourth: one group, all on image 0, and the moved
    # term keeps its ZOH response exactly (zero delay fraction: same span of (a, b))
    from ctrl_uncertain.modal.common import _term_basis
    from ctrl_uncertain.modal_sum import apparent_pole, continuous_pole

    h, w = 1.0 / 50.4e3, 2 * np.pi
    terms = [NuisanceTerm((0, 0), w * f, 0.01, (2e3, 1e9)) for f in (5000, 5060, 4950)]
    wa, za = (float(x) for x in apparent_pole(w * 5020, 0.01, h))
    wn1, z1 = continuous_pole(wa, za, 1, h)
    far = NuisanceTerm((0, 0), wn1, z1, (-3e3, 4e9))
    models = [_model(name, [t]) for name, t in zip("abcd", [*terms, far], strict=True)]
    out, groups = match_nuisance(models, hold_time=h)
    assert sum(g.kept for g in groups) == 1 and len(groups[0].members) == 4
    moved = out[3].nuisance[0]
    assert abs(moved.wn / w - 5020) < 1.0 and np.isclose(moved.zeta * moved.wn, z1 * wn1)
    omega = np.linspace(10.0, 0.99 * np.pi / h, 400)
    (b0,), (a0,) = _term_basis(omega, [far], h)
    (b1,), (a1,) = _term_basis(omega, [moved], h)
    before = far.numerator[0] * a0 + far.numerator[1] * b0
    after = moved.numerator[0] * a1 + moved.numerator[1] * b1
    assert np.max(np.abs(after - before)) < 1e-9 * np.max(np.abs(before))
    # without the alignment the box over the four plants spans 5 to 45 kHz
    spread = np.ptp([m.nuisance[0].wn for m in out]) / w
    assert spread < 120.0  # the plants' own 4950 … 5060 Hz
