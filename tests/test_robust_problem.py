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


# ---------------------------------------------------------------- disturbances (issue 15)
def _custom_disturbances():
    from ctrl_uncertain.robust.disturbances import Disturbance, PeriodicDisturbance

    w = 2 * np.pi
    Hr = control.tf([20.0 * (w * 200) ** 2], [1.0, np.sqrt(2) * w * 200, (w * 200) ** 2])
    Ha = control.tf([4e8 * w * 300], [1.0, w * 300])  # nm/s²
    f = np.geomspace(50.0, 2e4, 400)
    fan = control.tf([2e3, 0.0], [1.0, 2 * 0.2 * w * 2000, (w * 2000) ** 2])
    from ctrl_uncertain.robust.spectral import psd_of

    return [
        Disturbance("runout", "position", control.ss(Hr), unit="nm"),
        Disturbance.from_acceleration(Ha, 2e9),
        Disturbance.from_psd(f, psd_of(fan, f) + 1e-12, "position", "fan", unit="nm"),
        PeriodicDisturbance(120.0, [5.0, 2.0], unit="nm"),
        Disturbance.white_noise(1e-4, unit="nm"),
    ]


def test_default_disturbances_give_the_default_problem_bit_for_bit(uss):
    from ctrl_uncertain.robust.problem import default_disturbances
    from ctrl_uncertain.uncertainty import c2d_uncertain

    w = TrackFollowingWeights(noise=0.2, windage_gain=0.3)
    for plant in (uss, c2d_uncertain(uss, 2.5e-5, 1.25e-5)):
        P0, _, _ = track_following_problem(plant, w)
        P1, _, _ = track_following_problem(plant, w, disturbances=default_disturbances(w))
        for m in "ABCD":
            np.testing.assert_array_equal(getattr(P0.nominal, m), getattr(P1.nominal, m))
        np.testing.assert_array_equal(P0.basis, P1.basis)
        assert list(P0.nominal.input_labels) == list(P1.nominal.input_labels)


def test_user_disturbances_enter_where_they_say(uss):
    dists = _custom_disturbances()
    w = TrackFollowingWeights(stroke=0.0)
    P, nmeas, ncon = track_following_problem(uss, w, disturbances=dists)
    labels = list(P.nominal.input_labels)
    assert labels == [
        "w_runout",
        "w_rv",
        "w_fan",
        "w_rro[0]",
        "w_rro[1]",
        "w_noise",
        "u_vcm",
        "u_pzt",
    ]
    G = uss.nominal
    nb = dists[3].narrowband().filter
    for om in (2 * np.pi * 120.0, 2e3, 3e4):
        s = 1j * om
        F = P.nominal(s)
        g = np.asarray(G(s)).reshape(1, 2)
        pes = list(P.nominal.output_labels).index("pes")
        np.testing.assert_allclose(F[pes, 0], dists[0].filter(s), rtol=1e-9)
        np.testing.assert_allclose(F[pes, 1], g[0, 0] * dists[1].filter(s), rtol=1e-9)
        np.testing.assert_allclose(F[pes, 2], dists[2].filter(s), rtol=1e-9)
        np.testing.assert_allclose(F[pes, 3:5], np.asarray(nb(s)).ravel(), rtol=1e-9)
        np.testing.assert_allclose(F[pes, 5], np.sqrt(1e-4 / 2))
        np.testing.assert_allclose(F[0, :5], F[pes, :5], rtol=1e-12)  # e has no noise
        np.testing.assert_allclose(F[0, 5], 0.0, atol=1e-15)
    # the acceleration acts through the rigid body: G_vcm f ≈ a / s² at low frequency
    s = 1j * 2 * np.pi * 30.0
    a = control.tf([4e8 * 2 * np.pi * 300], [1.0, 2 * np.pi * 300])(s)
    assert abs(P.nominal(s)[-1, 1] * s**2 / a - G(s)[0, 0] * s**2 / 2e9) < 1e-9
    # a regular problem: the nominal H2 controller exists and stabilises it
    K = nominal_h2syn(P, nmeas, ncon)
    assert np.all(P.nominal.lft(K).poles().real < 0)


def test_user_disturbances_in_discrete_time(uss):
    from ctrl_uncertain.uncertainty import c2d_uncertain

    T = 2.5e-5
    dists = _custom_disturbances()
    ud = c2d_uncertain(uss, T, T / 2)
    P, _, _ = track_following_problem(ud, disturbances=dists)
    for om in (1e3, 3e4):
        z = np.exp(1j * om * T)
        F = P.nominal(z)
        pes = list(P.nominal.output_labels).index("pes")
        ref = control.c2d(dists[0].filter, T, "zoh")(z) / np.sqrt(T)
        np.testing.assert_allclose(F[pes, 0], ref, rtol=1e-9)
        np.testing.assert_allclose(F[pes, 5], np.sqrt(1e-4 / 2) / np.sqrt(T))


def test_stroke_limit_and_disturbance_validation(uss):
    from ctrl_uncertain.robust.disturbances import Disturbance

    dists = _custom_disturbances()
    P, _, _ = track_following_problem(uss, disturbances=dists, stroke_limit=30.0)
    i = list(P.nominal.output_labels).index("z_stroke")
    s = 1j * 5e3
    np.testing.assert_allclose(P.nominal(s)[i, -1], 3.0 / 30.0 * uss.nominal(s)[0, 1], rtol=1e-9)
    with pytest.raises(ValueError, match="stroke_limit"):
        track_following_problem(uss, disturbances=dists, stroke_limit=0.0)
    with pytest.raises(ValueError, match="sensor noise"):
        track_following_problem(uss, disturbances=dists[:4])
    with pytest.raises(ValueError, match="unique"):
        track_following_problem(uss, disturbances=[*dists, dists[0]])
    with pytest.raises(ValueError, match=r"disturbances\[1\]"):
        track_following_problem(uss, disturbances=[dists[0], "runout"])
    with pytest.warns(UserWarning, match="VCM input"):
        track_following_problem(uss, disturbances=[dists[0], Disturbance.white_noise(1.0)])
