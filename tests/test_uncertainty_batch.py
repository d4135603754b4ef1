"""Batch-level acceptance of the uncertain model (issue 5; paper §V.C, Figs. 8-10).

The synthetic dual-stage HDD batch is identified mode by mode (``fit_modal``), every
plant's canonical modal realisation goes to ``UncertainStateSpace.from_models`` and the
result is checked as a whole:

* all directions of variation kept: every plant is contained and reproduced exactly;
* three parameters kept: the approximation cost ``J_3 / J_0`` (eq. 41), the conservatism
  of the final characterisation (log-volume of the box vs of the minimum-volume
  parallelotope, eq. 37) and the spread of 100 sampled Bodes against the spread of the
  measured plants; three parameters give a smaller spread than keeping all of them
  (the point of Figs. 9-10);
* the nominal model sits inside the batch (natural frequencies and damping within the
  plants' range, near their mean).

Identifying 15 plants takes about 1-2 s per plant, so those tests are marked slow; one
default-run test does the same checks on 6 plants. Run with ``-s`` to see the numbers.
"""

import functools
from pathlib import Path

import numpy as np
import pytest

import ctrl_uncertain as cu

MODES_FILE = Path(__file__).resolve().parents[1] / "examples" / "dual_stage_hdd_modes.toml"
N_SAMPLES = 100
REL_TOL = 1e-9


@functools.cache
def _identified(n_plants):
    """Batch, truth, mode list and identified modal state-space models (cached)."""
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=n_plants, noise=0.005, seed=0)
    modes = cu.load_modes(MODES_FILE)
    fit = cu.fit_modal(batch, modes, progress=False)
    return batch, truth, modes, fit.statespaces()


@functools.cache
def _uncertain(n_plants, n_params):
    models = _identified(n_plants)[3]
    return cu.UncertainStateSpace.from_models(models, n_params=n_params)


@pytest.fixture(scope="module")
def hdd15():
    return _identified(15)


@pytest.fixture(scope="module")
def hdd6():
    return _identified(6)


# ------------------------------------------------------------------------------ helpers
def _response(sys, omega):
    """``G(jω)`` of a state-space system, shape (ny, nu, L)."""
    return np.asarray(sys(1j * omega)).reshape(sys.noutputs, sys.ninputs, omega.size)


def _modal_parameters(sys):
    """``(ωn, ζ)`` of each resonant 2x2 block of a canonical modal realisation, (K, 2)."""
    A, out = sys.A, []
    for r in range(0, sys.nstates, 2):
        wn2, two_zeta_wn = -A[r + 1, r], -A[r + 1, r + 1]
        if wn2 > 0:  # the rigid-body block has A[r + 1, :] = 0
            wn = np.sqrt(wn2)
            out.append((wn, two_zeta_wn / (2.0 * wn)))
    return np.array(out)


def _check_all_kept(models, omega):
    """Every plant contained in, and reproduced by, the model with every parameter kept."""
    uss = cu.UncertainStateSpace.from_models(models, n_params=None)
    ch = uss.characterization
    assert uss.n_params == ch.rank <= len(models) - 1
    assert np.max(np.abs(ch.deltas)) <= 1.0 + 1e-12
    worst = 0.0
    for p, model in enumerate(models):
        assert uss.contains(model), f"plant {p} not contained"
        delta = ch.deltas[p]
        fitted, resid = uss.fit_delta(model)
        np.testing.assert_allclose(fitted, delta, rtol=0, atol=1e-9)
        assert resid <= 1e-9
        g_model = _response(model, omega)
        g_uss = _response(uss(delta), omega)
        rel = np.max(np.abs(g_uss - g_model) / np.abs(g_model))
        worst = max(worst, rel)
        assert rel <= REL_TOL, f"plant {p}: relative response error {rel:.2e}"
    # the batched kernel agrees with python-control's own evaluation
    g_batch = uss.frequency_response(omega, delta=ch.deltas)
    g_models = np.stack([_response(m, omega) for m in models])
    assert np.max(np.abs(g_batch - g_models) / np.abs(g_models)) <= REL_TOL
    print(f"\nall kept: {uss.n_params} parameters, worst relative response error {worst:.2e}")
    return uss


def _normalised_free(models):
    """``y_j = M⁻¹ (v_j − q̄)`` of eq. 44 on the varying entries, computed from scratch."""
    V = np.stack([np.block([[m.A, m.B], [m.C, m.D]]).ravel() for m in models])
    V = V[:, np.any(V != 0, axis=0)]
    hi, lo = V.max(axis=0), V.min(axis=0)
    free = hi - lo > 1e-12 * np.maximum(np.abs(hi), np.abs(lo))
    return (V[:, free] - 0.5 * (hi + lo)[free]) / (0.5 * (hi - lo)[free])


def _check_cost_curve(uss, models):
    """Sanity of the cost curve J_k (eq. 41) of the characterisation; returns J_k / J_0."""
    ch = uss.characterization
    cost = ch.cost_curve
    Y = _normalised_free(models)
    assert cost.size == Y.shape[1] + 1
    assert cost[0] == pytest.approx(np.sqrt(np.sum((Y - Y.mean(axis=0)) ** 2)), rel=1e-12)
    assert np.all(np.diff(cost) <= 1e-12 * cost[0]), "J_k must not increase with k"
    assert np.all(cost[ch.rank :] == 0.0) and cost[ch.rank - 1] > 0.0
    k = uss.n_params
    return cost[k] / cost[0]


def _log_volumes(uss):
    """Log-volumes of the box (eq. 36) and of the final parallelotope (eq. 37-38)."""
    ch = uss.characterization
    vec = ch.vectorial
    V2 = ch.deltas @ vec.M.T + vec.qbar  # v''_j of eq. 45
    box = cu.scalar_characterization(V2)
    return float(np.linalg.slogdet(box.M)[1]), vec.log_volume


def _spread_db(frf):
    """``20 log10(max |G| / min |G|)`` over the first axis, shape (ny, nu, L)."""
    mag = np.abs(frf)
    return 20.0 * np.log10(mag.max(axis=0) / mag.min(axis=0))


def _in_band(batch, modes):
    """Mask (ny, nu, L) of the frequencies inside the band of a resonant mode of a channel."""
    mask = np.zeros((batch.n_outputs, batch.n_inputs, batch.n_freq), dtype=bool)
    for spec, chans in cu.check_modes(modes, batch):
        if spec.kind != "resonant":
            continue
        sel = (batch.omega >= spec.band[0]) & (batch.omega <= spec.band[1])
        for i, j in chans:
            mask[i, j] |= sel
    return mask


def _check_nominal(uss, models, near=None):
    """The nominal's ωn and ζ of every resonant mode lie inside the plants' range.

    With ``near``, the natural frequencies must also lie within ``near`` times the batch's
    range of the batch mean. (The nominal is the centre of the final parallelotope, not the
    mean: with few plants and every parameter kept it can sit a quarter of the range away.)
    """
    plants = np.stack([_modal_parameters(m) for m in models])  # (P, K, 2)
    nominal = _modal_parameters(uss.nominal)
    lo, hi, mean = plants.min(axis=0), plants.max(axis=0), plants.mean(axis=0)
    assert np.all((lo <= nominal) & (nominal <= hi)), (nominal, lo, hi)
    if near is not None:
        assert np.all(np.abs(nominal[:, 0] - mean[:, 0]) <= near * (hi - lo)[:, 0])
    return (nominal - mean) / mean, (nominal - lo) / (hi - lo), (mean - lo) / (hi - lo)


# ------------------------------------------------------------------------ 15 plants (slow)
@pytest.mark.slow
def test_all_parameters_contain_and_reproduce_every_plant(hdd15):
    batch, _, _, models = hdd15
    uss = _check_all_kept(models, batch.omega)
    assert uss.n_params == 14  # 15 plants span at most 14 directions
    assert _check_cost_curve(uss, models) == 0.0


@pytest.mark.slow
def test_three_parameters_cost(hdd15):
    _, _, _, models = hdd15
    u3 = _uncertain(15, 3)
    ratio = _check_cost_curve(u3, models)
    cost = u3.characterization.cost_curve
    print(f"\nJ_k / J_0 for k = 0..{u3.characterization.rank}: {np.round(cost / cost[0], 4)}")
    print(f"J_3 / J_0 = {ratio:.4f}")
    # three parameters capture most of the spread (paper §V.C), but not all of it
    assert 0.0 < ratio < 0.3
    assert u3.characterization.residuals.max() > 0.0
    assert not any(u3.contains(m) for m in models)


@pytest.mark.slow
def test_conservatism_box_vs_parallelotope(hdd15):
    for n_params in (3, None):
        uss = _uncertain(15, n_params)
        log_box, log_par = _log_volumes(uss)
        k = uss.n_params
        print(
            f"\nk = {k}: log-volume box {log_box:.4f}, parallelotope {log_par:.4f}, "
            f"gain {log_box - log_par:.4f} ({(log_box - log_par) / k:.4f} per parameter)"
        )
        # the minimum-volume characterisation never loses against the box (eq. 37 contains
        # every diagonal M) and still holds every plant's reduced coordinates
        assert log_par <= log_box + 1e-9
        assert np.max(np.abs(uss.characterization.deltas)) <= 1.0 + 1e-9


@pytest.mark.slow
def test_sampled_spread_three_parameters_vs_all(hdd15):
    batch, _, modes, models = hdd15
    omega = batch.omega
    band = _in_band(batch, modes)
    spreads = {
        "data": _spread_db(batch.frf),
        "models": _spread_db(np.stack([_response(m, omega) for m in models])),
        "k=3": _spread_db(_uncertain(15, 3).frequency_response(omega, n=N_SAMPLES, seed=0)),
        "all": _spread_db(_uncertain(15, None).frequency_response(omega, n=N_SAMPLES, seed=0)),
    }
    print(f"\nmax/min |G| over plants or {N_SAMPLES} samples, dB (median / max in the bands):")
    for spec, chans in cu.check_modes(modes, batch):
        if spec.kind != "resonant":
            continue
        sel = (omega >= spec.band[0]) & (omega <= spec.band[1])
        for i, j in chans:
            cells = "  ".join(
                f"{key} {np.median(s[i, j, sel]):5.2f}/{np.max(s[i, j, sel]):5.2f}"
                for key, s in spreads.items()
            )
            print(f"  {spec.name:9s} {batch.outputs[i]}/{batch.inputs[j]:4s} {cells}")
    median = {key: float(np.median(s[band])) for key, s in spreads.items()}
    print("  overall median: " + ", ".join(f"{k} {v:.2f}" for k, v in median.items()))
    # Figs. 9-10: keeping every parameter is more conservative than keeping three
    assert median["k=3"] < median["all"]
    assert float(np.mean(spreads["k=3"][band] < spreads["all"][band])) > 0.5
    # and every parameter kept spreads wider than the measured plants themselves
    assert median["all"] > median["data"]


@pytest.mark.slow
def test_nominal_within_the_batch(hdd15):
    _, _, _, models = hdd15
    for n_params in (3, None):
        rel, pos, pos_mean = _check_nominal(_uncertain(15, n_params), models, near=0.25)
        print(f"\nn_params={n_params}: nominal (ωn, ζ) vs batch mean, relative: {rel.round(4)}")
        print(f"  position in the batch range (0 = min, 1 = max): {pos.round(3)}")
        print(f"  (the batch mean's position: {pos_mean.round(3)})")


# ---------------------------------------------------------------- 6 plants (default run)
def test_small_batch_acceptance(hdd6):
    batch, _, modes, models = hdd6
    uss = _check_all_kept(models, batch.omega)
    assert uss.n_params == 5
    u3 = cu.UncertainStateSpace.from_models(models, n_params=3)
    ratio = _check_cost_curve(u3, models)
    assert 0.0 < ratio < 1.0
    log_box, log_par = _log_volumes(u3)
    assert log_par <= log_box + 1e-9
    for u in (u3, uss):
        _, pos, pos_mean = _check_nominal(u, models)
        print(f"\n6 plants, {u.n_params} parameters: nominal position in the range {pos.round(3)}")
        print(f"  (the batch mean's position: {pos_mean.round(3)})")
    band = _in_band(batch, modes)
    s3 = _spread_db(u3.frequency_response(batch.omega, n=N_SAMPLES, seed=0))[band]
    s_all = _spread_db(uss.frequency_response(batch.omega, n=N_SAMPLES, seed=0))[band]
    print(f"\n6 plants: J_3/J_0 = {ratio:.4f}, log-volume box {log_box:.4f} vs {log_par:.4f}")
    print(f"  median in-band spread k=3 {np.median(s3):.2f} dB, all {np.median(s_all):.2f} dB")
    # no direction asserted here: with 6 plants, 3 of 5 directions kept spread about as
    # wide as all 5 (measured 5.72 vs 5.71 dB); the 15-plant test asserts Figs. 9-10
    assert np.all(np.isfinite(s3)) and np.all(np.isfinite(s_all))
