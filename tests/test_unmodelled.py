"""Unmodelled dynamics measured, bounded and respected (issue 15, item 2)."""

from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.uncertainty.unmodelled import (
    unmodelled_bound,
    with_effort_weight,
)


@pytest.fixture(scope="module")
def sampled_fit():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=4, seed=3, sampled=True)
    modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = cu.fit_modal(batch, modes, progress=False)
        full = fit.statespaces(data=batch)
    return batch, truth, fit, full


def test_residual_is_noise_for_the_full_model_and_not_for_the_listed_modes(sampled_fit):
    batch, _, fit, full = sampled_fit
    b = unmodelled_bound(batch, full)
    ratio = b.misfit_to_noise()[:, 0, :]
    assert np.all((ratio > 0.9) & (ratio < 1.1)), ratio  # white: RMS = noise level
    listed = unmodelled_bound(batch, fit.statespaces(nuisance=False)).misfit_to_noise()
    assert np.all(listed[:, 0, :] > 50.0)
    # the relative bound of the full model sits at a few times the noise (max of 4
    # plants' |noise|, Rayleigh tails), the listed modes' far above it
    sigma = np.max(b.noise[:, 0, :], axis=0)
    assert np.all(np.median(b.relative[0], axis=-1) < 3.0 * sigma)
    # the truth: the residual of the listed modes is the true plant minus the model
    truth_rel = unmodelled_bound(batch, [fit.models[p].to_statespace() for p in range(4)])
    assert np.max(truth_rel.relative) > 1.0  # aliased modes dwarf the listed ones


def _two_input_loop():
    s = control.tf("s")
    g1 = 1e9 / (s**2 + 2 * 0.05 * 2e4 * s + 4e8)
    g2 = 0.5 / (s / 6e4 + 1)
    K1 = -2e-1 * (s / 3e3 + 1) / (s / 3e4 + 1) * 1e3 / (s + 1e3)
    return g1, g2, K1


def test_small_gain_margin_is_one_over_the_peak_of_the_weighted_complementary_sensitivity():
    g1, g2, K1 = _two_input_loop()
    w = np.linspace(10.0, 2e5, 20000)
    G = control.ss(control.append(g1, g2))  # 2x2 diagonal; use its first row as 1x2 model
    G = control.ss(np.asarray(G.A), np.asarray(G.B), np.asarray(G.C[:1]), np.asarray(G.D[:1]))
    delta = 0.2
    model = np.asarray(G(1j * w))  # (1, 2, L)
    frf = (model * (1.0 + delta))[None]
    batch = cu.FRFBatch(w, frf, inputs=["vcm", "pzt"], outputs=["y"])
    b = unmodelled_bound(batch, [G])
    K = control.ss(control.tf([[K1.num[0][0]], [[0.0]]], [[K1.den[0][0]], [[1.0]]]))
    margin = b.small_gain_margin(K)[0]
    # independent: with K_pzt = 0, μ = δ |T|, T = L/(1 − L), L = g1 K1 (positive loop)
    T = control.feedback(g1 * K1, 1, sign=1)
    peak = np.max(np.abs(np.asarray(T(1j * w)).ravel()))
    assert margin == pytest.approx(1.0 / (delta * peak), rel=1e-6)
    hinf = control.norm(control.ss(T), p="inf")  # slycot: the peak off the grid
    assert margin == pytest.approx(1.0 / (delta * hinf), rel=1e-3)
    # a loop unstable on the model itself has no small-gain margin
    for gain in (30.0, -1.0):
        unstable = np.any(control.feedback(g1 * K1 * gain, 1, sign=1).poles().real >= 0)
        assert (b.small_gain_margin(K * gain)[0] == 0.0) == unstable
    assert not np.any(control.feedback(g1 * K1, 1, sign=1).poles().real >= 0)
    assert np.any(control.feedback(g1 * K1 * 30.0, 1, sign=1).poles().real >= 0)
    # a Controller with sign -1 (u = -K pes) is the same loop as -K with sign +1
    Kc = cu.robust.Controller(K.A, -K.B, -K.C, K.D, sign=1)  # state sign flip: same K
    neg = cu.robust.Controller(K.A, K.B, -K.C, -K.D, sign=-1)
    assert b.small_gain_margin(Kc)[0] == pytest.approx(margin, rel=1e-9)
    assert b.small_gain_margin(neg)[0] == pytest.approx(margin, rel=1e-9)


def test_weight_is_a_tight_upper_bound(sampled_fit):
    batch, _, fit, full = sampled_fit
    b = unmodelled_bound(batch, fit.statespaces(nuisance=False))
    for c in [(0, 0), (0, 1)]:
        W = b.weight(c)
        mag = np.abs(np.asarray(W(1j * batch.omega)).ravel())
        assert np.all(mag >= b.additive[c] * (1 - 1e-9))
        flat = np.max(b.additive[c])
        assert np.mean(np.log(mag)) <= np.mean(np.log(np.full_like(mag, flat))) + 1e-12
    with pytest.raises(ValueError, match="kind"):
        b.weight((0, 0), kind="both")


def test_effort_weight_adds_the_weighted_controls(sampled_fit):
    _, _, fit, full = sampled_fit
    uss = cu.UncertainStateSpace.from_models(full, n_params=2)
    P, nmeas, ncon = cu.robust.track_following_problem(uss)
    s = control.tf("s")
    W = control.append(control.tf([2.0], [1.0], 0), 3.0 * (s / 1e4) / (s / 1e4 + 1))
    Pa, scen = with_effort_weight(P, W, ncon, nmeas, scenarios=P.matrices)
    n, ny, nu = P.shape
    assert Pa.shape == (n + control.ss(W).nstates, ny + 2, nu)
    w = np.array([1e3, 3e4])
    full_resp = np.asarray(Pa.nominal(1j * w))
    orig = np.asarray(P.nominal(1j * w))
    assert np.allclose(full_resp[: ny - 1], orig[: ny - 1])
    assert np.allclose(full_resp[-1], orig[-1])
    assert np.allclose(full_resp[ny - 1 : ny + 1, nu - 2 :], np.asarray(W(1j * w)))
    assert np.allclose(full_resp[ny - 1 : ny + 1, : nu - 2], 0.0)
    d = np.array([[0.3, -0.5]])
    assert np.allclose(scen(d)[0], Pa.matrices(d)[0])
    with pytest.raises(ValueError, match="weight"):
        with_effort_weight(P, control.tf([1.0], [1.0]), ncon)


def test_bad_input(sampled_fit):
    batch, _, _, full = sampled_fit
    with pytest.raises(ValueError, match="models"):
        unmodelled_bound(batch, full[:2])
    with pytest.raises(ValueError, match="batch"):
        unmodelled_bound(batch.frf, full)
    with pytest.raises(ValueError, match="kind"):
        K = control.ss([], [], [], [[0.0], [0.0]])
        unmodelled_bound(batch, full).small_gain_margin(K, "x")
