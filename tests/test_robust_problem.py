"""Track-following generalised plant: structure, affinity, h2syn assumptions."""

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.robust import TrackFollowingWeights, nominal_h2syn, track_following_problem


@pytest.fixture(scope="module")
def uss():
    _, truth = cu.datasets.dual_stage_hdd(n_plants=6, seed=0)
    models = [p.statespace(listed_only=True) for p in truth.plants]
    return cu.UncertainStateSpace.from_models(models, n_params=2)


def test_structure_and_h2syn_assumptions(uss):
    P, nmeas, ncon = track_following_problem(uss)
    n = P.shape[0]
    assert (nmeas, ncon) == (1, 2)
    assert P.shape == (10 + 2 + 1 + 6, 5, 5)
    assert list(P.nominal.input_labels) == ["w_runout", "w_windage", "w_noise", "u_vcm", "u_pzt"]
    assert list(P.nominal.output_labels)[-1] == "pes"
    # D11 = 0 for every delta; D12 full column rank; D21 full row rank
    D = np.concatenate([P.nominal.D[None], P.basis[:, n:, n:]])
    assert not np.any(D[:, :4, :3])
    assert np.linalg.matrix_rank(P.nominal.D[:4, 3:]) == 2
    assert np.linalg.matrix_rank(P.nominal.D[4:, :3]) == 1
    # the nominal problem is solvable by control.h2syn (scaled) without any shift
    K = nominal_h2syn(P, nmeas, ncon)
    assert np.all(P.nominal.lft(K).poles().real < 0)


def test_affine_in_delta_matches_problem_of_substituted_plant(uss):
    P, _, _ = track_following_problem(uss)
    for delta in ([0.0, 0.0], [1.0, -1.0], [0.3, 0.9]):
        Pd, _, _ = track_following_problem(uss(np.array(delta)))
        np.testing.assert_allclose(P(np.array(delta)).A, Pd.nominal.A, rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(P(np.array(delta)).B, Pd.nominal.B, rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(P(np.array(delta)).D, Pd.nominal.D, rtol=1e-12, atol=1e-12)


def test_channels_against_independent_transfer_functions(uss):
    w = TrackFollowingWeights()
    P, _, _ = track_following_problem(uss, w)
    G = uss.nominal
    wr, wf = 2 * np.pi * w.runout_corner_hz, 2 * np.pi * w.windage_corner_hz
    Wr = control.tf([w.runout_gain * wr**2], [1, np.sqrt(2) * wr, wr**2])
    Wf = control.tf([w.windage_gain * wf], [1, wf])
    for om in (2e3, 3e4, 6e4):
        s = 1j * om
        F = P.nominal(s)
        g = G(s)
        np.testing.assert_allclose(F[4, 3:], g[0], rtol=1e-9)  # u -> pes is G
        np.testing.assert_allclose(F[4, 0], Wr(s), rtol=1e-9)  # runout
        np.testing.assert_allclose(F[4, 1], g[0, 0] * Wf(s), rtol=1e-9)  # windage at VCM
        np.testing.assert_allclose(F[4, 2], w.noise)
        np.testing.assert_allclose(F[3, 4], w.stroke * g[0, 1], rtol=1e-9)  # PZT stroke
        np.testing.assert_allclose(F[3, 3], 0.0, atol=1e-12)
        np.testing.assert_allclose(F[1:3, 3:], np.diag([w.vcm_effort, w.pzt_effort]))


def test_weights_override_and_validation(uss):
    P, _, _ = track_following_problem(uss, TrackFollowingWeights(stroke=0.0))
    assert P.shape == (13, 4, 5)
    with pytest.raises(ValueError, match="noise"):
        TrackFollowingWeights(noise=0.0)
    with pytest.raises(ValueError, match="stroke"):
        TrackFollowingWeights(stroke=-1.0)
    with pytest.raises(ValueError, match="weights"):
        track_following_problem(uss, {"noise": 1.0})
    with pytest.raises(ValueError, match="plant"):
        track_following_problem(control.ss(-1.0, 1.0, 1.0, 0.0))
