"""Expected 3σ of the sampled loop: exact periodic covariance vs independent computations."""

import warnings

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.reduction.h2 import h2_norm
from ctrl_uncertain.robust.disturbances import Disturbance, PeriodicDisturbance
from ctrl_uncertain.robust.intersample import sampled_pes
from ctrl_uncertain.robust.sampled_loop import noise_gramian
from ctrl_uncertain.robust.simulate import simulate_sampled_loop
from ctrl_uncertain.robust.spectral import psd_of
from ctrl_uncertain.uncertainty import c2d_delay

W = 2 * np.pi
T = 1e-4
S = control.tf("s")


@pytest.fixture(scope="module")
def small_loop():
    """Rigid body + a mode on the VCM, a PZT with a mode and a feedthrough, a controller."""
    wn, z = W * 3000, 0.02
    A = np.array([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [0, 0, -(wn**2), -2 * z * wn]])
    B = np.array([[0, 0], [1e6, 0], [0, 0], [2e5, 1e7]])
    g = control.ss(A, B, [[1.0, 0, 1, 0]], [[0, 0.3]], inputs=["vcm", "pzt"])
    wc = W * 300
    kv = -(wc**2 / 1e6) * 3 * (S + wc / 3) / (S + 3 * wc) * (S + wc / 10) / S / (1 + S / (W * 2e3))
    kp = -0.3 * (S + wc / 2) / (S + W * 1500)
    Kc = control.ss(control.tf([[kv.num[0][0]], [kp.num[0][0]]], [[kv.den[0][0]], [kp.den[0][0]]]))
    return g, control.c2d(Kc, T, "tustin")


def _dists(corner_r=1000.0, corner_f=2000.0):
    wr, wf = W * corner_r, W * corner_f
    return [
        Disturbance(
            "runout", "position", control.ss(control.tf([wr**2], [1.0, np.sqrt(2) * wr, wr**2]))
        ),
        Disturbance("f", "vcm", control.ss(control.tf([0.1 * wf], [1.0, wf]))),
        Disturbance.white_noise(1e-4),
    ]


def _sampled_closed_loop_variance(g, K, delay, H, entry):
    """Independent: the plant and the filter sampled together by c2d_delay, the continuous
    noise by its one-sample covariance, the loop closed by hand; discrete H2 at the samples."""
    nG, nH = g.nstates, H.nstates
    A = np.zeros((nG + nH,) * 2)
    A[:nG, :nG], A[nG:, nG:] = g.A, H.A
    Ca = np.hstack([g.C, H.C if entry == "position" else np.zeros((1, nH))])
    if entry == "vcm":
        A[:nG, nG:] = g.B[:, [0]] @ H.C
    aug = c2d_delay(control.ss(A, np.vstack([g.B, np.zeros((nH, 2))]), Ca, g.D), T, delay)
    if delay == 0:  # the sample is taken before the update: y_k sees D u_{k−1}, not D u_k
        n = aug.nstates
        aug = control.ss(
            np.block([[aug.A, np.zeros((n, 2))], [np.zeros((2, n + 2))]]),
            np.vstack([aug.B, np.eye(2)]),
            np.hstack([aug.C, aug.D]),
            np.zeros((1, 2)),
            T,
        )
    Wn = noise_gramian(A, np.vstack([np.zeros((nG, 1)), H.B]), T)
    Lw = np.zeros((aug.nstates, nG + nH))
    ev, V = np.linalg.eigh(Wn)
    Lw[: nG + nH] = V * np.sqrt(np.clip(ev, 0.0, None))  # Lw Lwᵀ = W
    Ad, Bd, Cd, Dd = aug.A, aug.B, aug.C, aug.D
    AK, BK, CK, DK = (np.asarray(m) for m in (K.A, K.B, K.C, K.D))
    M = np.linalg.inv(np.eye(1) - Dd @ DK)  # y = C x + D u, u = CK xk + DK y
    yx, yk = M @ Cd, M @ Dd @ CK
    Acl = np.block([[Ad + Bd @ DK @ yx, Bd @ (CK + DK @ yk)], [BK @ yx, AK + BK @ yk]])
    Bcl = np.vstack([Lw, np.zeros((AK.shape[0], nG + nH))])
    e_row = np.hstack([yx, yk])  # e(kT⁻) = y_k without the sensor noise
    return h2_norm(control.ss(Acl, Bcl, e_row, np.zeros((1, nG + nH)), T)) ** 2


@pytest.mark.parametrize("delay", [0.0, T / 2, 1.5 * T])
def test_variance_at_the_samples_equals_an_independent_discrete_computation(small_loop, delay):
    g, K = small_loop
    dists = _dists()
    r = sampled_pes(g, K, T, delay, dists)
    assert r.stable
    for d in dists[:2]:
        ref = _sampled_closed_loop_variance(g, K, delay, d.filter, d.entry)
        assert r.variance_samples[d.name] == pytest.approx(ref, rel=1e-8), d.name
    # white sensor noise, variance psd/(2T) per sample: e = −T n through the discrete loop
    gd = c2d_delay(g, T, delay)
    if delay == 0:  # D u_{k−1} (the sample before the update)
        gd = control.ss(gd.A, gd.B, gd.C, 0 * gd.D, T) + control.ss(
            np.zeros((2, 2)), np.eye(2), gd.D, np.zeros((1, 2)), T
        )
    Tn = control.feedback(gd * K, 1, sign=1)  # L/(1 − L) with L = G K, u = +K y
    ref = h2_norm(control.minreal(Tn, verbose=False)) ** 2 * 1e-4 / 2 / T
    assert r.variance_samples["noise"] == pytest.approx(ref, rel=1e-8)
    # the loop's radius is that of the exactly sampled closed loop
    rho = np.max(np.abs(control.feedback(gd, K, sign=1).poles()))
    assert r.spectral_radius == pytest.approx(rho, rel=1e-9)


def test_rro_at_the_samples_is_the_discrete_sensitivity_sum(small_loop):
    g, K = small_loop
    rro = PeriodicDisturbance(60.0, [1.0, 0.5, 0.2, 0.3], harmonics=[1, 2, 3, 40])
    r = sampled_pes(g, K, T, T / 2, [rro, Disturbance.white_noise(1e-12)])
    gd = c2d_delay(g, T, T / 2)
    Sd = control.feedback(control.ss([], [], [], [[1.0]], T), gd * K, sign=1)
    ref = sum(
        a**2 / 2 * abs(Sd(np.exp(1j * W * f * T))) ** 2
        for a, f in zip(rro.amplitudes, rro.frequencies_hz, strict=True)
    )
    assert r.rro_mean_square_samples == pytest.approx(ref, rel=1e-5)
    assert r.rro_mean_square != pytest.approx(ref, rel=1e-3)  # the intersample part differs


@pytest.mark.parametrize(("delay", "N"), [(T / 2, 1), (T / 4, 2)])
def test_covariance_matches_a_long_simulation(small_loop, delay, N):
    g, K = small_loop
    dists = [*_dists(), PeriodicDisturbance(60.0, [0.5, 0.3], harmonics=[1, 7])]
    r = sampled_pes(g, K, T, delay, dists, hold_divisions=N)
    sim = simulate_sampled_loop(
        g, K, T, delay, dists, hold_divisions=N, n_samples=80_000, substeps=8, seed=3
    )
    # statistical error of the simulation ~0.6 % on σ here
    assert r.three_sigma == pytest.approx(sim.three_sigma, rel=0.02)
    assert r.three_sigma_samples == pytest.approx(sim.three_sigma_samples, rel=0.02)
    assert r.stroke_three_sigma == pytest.approx(3 * np.sqrt(sim.stroke_mean_square), rel=0.02)


def test_sign_convention_and_instability(small_loop):
    g, K = small_loop
    a = sampled_pes(g, K, T, T / 2, _dists())
    b = sampled_pes(g, -K, T, T / 2, _dists(), sign=-1)
    assert a.three_sigma == pytest.approx(b.three_sigma, rel=1e-12)
    bad = sampled_pes(g, 30 * K, T, T / 2, _dists())
    gd = c2d_delay(g, T, T / 2)
    assert np.max(np.abs(control.feedback(gd, 30 * K, sign=1).poles())) > 1
    assert not bad.stable and bad.three_sigma == np.inf
    with pytest.raises(ValueError, match="dt"):
        sampled_pes(
            g,
            control.c2d(
                control.ss(control.tf([[[1.0]], [[1.0]]], [[[1.0, 1.0]], [[1.0, 1.0]]])), 2 * T
            ),
            T,
        )
    with pytest.raises(ValueError, match="delay"):
        simulate_sampled_loop(g, K, T, T / 3, _dists(), substeps=8, n_samples=10)
    with pytest.raises(ValueError, match="sign"):
        sampled_pes(g, K, T, 0.0, _dists(), sign=2)


def test_harmonics_aliasing_onto_each_other_warn(small_loop):
    g, K = small_loop
    f_spin = 1.0 / (100 * T)  # 100 samples a revolution: harmonics h and 100 − h alias
    rro = PeriodicDisturbance(f_spin, [1.0, 1.0], harmonics=[3, 97])
    with pytest.warns(UserWarning, match="alias"):
        sampled_pes(g, K, T, 0.0, [rro, Disturbance.white_noise(1e-6)])


@pytest.mark.slow
def test_hdd_loop_covariance_matches_simulation_intersample():
    """Full-order truth (modes above Nyquist ring between the samples) and the classical
    controller designed from the batch: the exact 3σ and a long fine-step simulation."""
    from ctrl_uncertain.robust.classical import classical_design

    batch, truth = cu.datasets.dual_stage_hdd(n_plants=2, seed=0, sampled=True)
    Ts, tau = batch.measurement.sample_time, batch.measurement.delay
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        K = classical_design(
            batch, crossover_hz=[1100.0], handoff_ratios=[3.0], lowpass_ratios=[8.0]
        ).K
    wr = W * 800
    f = np.geomspace(50.0, 2e4, 300)
    fan = control.tf([2e3, 0.0], [1.0, 0.8 * W * 2500, (W * 2500) ** 2])
    accel = control.tf([3e7 * W * 300, 0.0], [1.0, W * 310, W**2 * 3000])  # nm/s²
    dists = [
        Disturbance(
            "runout",
            "position",
            control.ss(control.tf([3.0 * wr**2], [1.0, np.sqrt(2) * wr, wr**2])),
        ),
        Disturbance("windage", "vcm", control.ss(control.tf([0.02 * W * 1500], [1.0, W * 1500]))),
        Disturbance.from_acceleration(accel, 2e9),
        Disturbance.from_psd(f, psd_of(fan, f), "position", "fan"),
        Disturbance.white_noise(2 * Ts * 1.0),
        PeriodicDisturbance(120.0, [2.0, 1.0, 0.5]),
    ]
    g = truth.plants[0].statespace()
    r = sampled_pes(g, K, Ts, tau, dists)
    sim = simulate_sampled_loop(g, K, Ts, tau, dists, n_samples=400_000, substeps=16, seed=0)
    assert r.three_sigma == pytest.approx(sim.three_sigma, rel=0.02)
    assert r.three_sigma_samples == pytest.approx(sim.three_sigma_samples, rel=0.02)
    assert r.stroke_three_sigma == pytest.approx(3 * np.sqrt(sim.stroke_mean_square), rel=0.02)


def test_simulation_noise_keeps_sources_of_very_different_scale():
    """The fine-step noise factor must reproduce every source's covariance, equilibrated:
    a VCM disturbance in V (through a rigid body of 2e9) next to runout in nm differ by many
    orders in state covariance, and a joint eigendecomposition loses the small one."""
    from ctrl_uncertain.robust.sampled_loop import build_loop
    from ctrl_uncertain.robust.simulate import _noise_factor

    _, truth = cu.datasets.dual_stage_hdd(n_plants=1, seed=0)
    g = truth.plants[0].statespace()
    accel = control.tf([3e7 * W * 300, 0.0], [1.0, W * 310, W**2 * 3000])  # nm/s², band-pass
    dists = [
        Disturbance("runout", "position", control.ss(control.tf([6e4], [1.0, 2e3]))),
        Disturbance.from_acceleration(accel, 2e9),
        Disturbance.white_noise(1e-4),
    ]
    K = control.ss(np.zeros((1, 1)), [[1.0]], [[0.0], [0.0]], [[0.0], [0.0]], T)
    lp = build_loop(g, K, T, 0.0, dists, 1, 1, False)
    delta = T / 16
    L = _noise_factor(lp.A, lp.Bw, delta, [s.columns for s in lp.sources])
    Q = sum(noise_gramian(lp.A, lp.Bw[:, s.columns], delta) for s in lp.sources if len(s.columns))
    d = np.sqrt(np.diag(Q))
    on = d > 0
    err = (L @ L.T - Q)[np.ix_(on, on)] / np.outer(d[on], d[on])
    assert np.max(np.abs(err)) < 1e-9
