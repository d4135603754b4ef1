"""Model-free loop checks on measured FRFs: Nyquist count vs closed-loop poles, margins, PES."""

import warnings

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.data.measurement import Measurement
from ctrl_uncertain.robust.disturbances import Disturbance, PeriodicDisturbance
from ctrl_uncertain.robust.frf_checks import frf_loop_checks
from ctrl_uncertain.robust.nyquist import loop_margins, low_grid, nyquist_count
from ctrl_uncertain.uncertainty import c2d_delay

S = control.tf("s")
W = 2 * np.pi


def _negative_feedback_controller(fc=1200.0, fh=300.0, unstable_pole=None, gain=1.0):
    """A parallel dual-stage controller for u = −K y, built independently of the package."""
    wc, wh = W * fc, W * fh
    lp_p = (W * 6 * fc) ** 2 / (S**2 + 1.4 * W * 6 * fc * S + (W * 6 * fc) ** 2)
    notch = (S**2 + 2 * 0.03 * W * 6100 * S + (W * 6100) ** 2) / (
        S**2 + 2 * 0.4 * W * 6100 * S + (W * 6100) ** 2
    )
    kp = gain * wc / 2.5 / S * lp_p * notch  # the PZT gain is about 2.5
    lp_v = (W * 3 * fh) ** 2 / (S**2 + 1.4 * W * 3 * fh * S + (W * 3 * fh) ** 2)
    kv = gain * 0.5 * wh**2 / 2e9 * wc / wh * (S + wh / 4) / S * lp_v
    if unstable_pole is not None:
        a = W * unstable_pole
        kp = kp * (S + a) / (S - a)
    return control.ss(
        control.tf([[kv.num[0][0]], [kp.num[0][0]]], [[kv.den[0][0]], [kp.den[0][0]]])
    )


def _closed_loop_unstable(G, K, sign):
    poles = control.feedback(G, K, sign=sign).poles()
    return (
        int(np.sum(np.abs(poles) > 1 + 1e-9))
        if G.isdtime(strict=True)
        else int(np.sum(poles.real > 0))
    )


@pytest.fixture(scope="module")
def continuous_truth():
    _, truth = cu.datasets.dual_stage_hdd(n_plants=4, seed=1)
    omega = W * np.geomspace(50.0, 3e5, 8000)
    frf = truth.frequency_response(omega)
    batch = cu.FRFBatch(omega, frf, inputs=("vcm", "pzt"), outputs=("y",))
    return batch, [p.statespace() for p in truth.plants]


@pytest.fixture(scope="module")
def sampled_truth():
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=4, seed=1, sampled=True)
    T, tau = batch.measurement.sample_time, batch.measurement.delay
    gd = [c2d_delay(p.statespace(), T, tau) for p in truth.plants]
    z = np.exp(1j * batch.omega * T)
    frf = np.stack([g(z) for g in gd])  # the exact sampled response (modified z-transform)
    exact = cu.FRFBatch(
        batch.omega, frf, batch.inputs, batch.outputs, measurement=Measurement(T, delay=tau)
    )
    return exact, gd, T


@pytest.mark.parametrize("gain", [0.5, 1.0, 2.0, 4.0, 8.0])
@pytest.mark.parametrize("unstable", [None, 150.0])
def test_nyquist_count_equals_closed_loop_poles_continuous(continuous_truth, gain, unstable):
    batch, plants = continuous_truth
    Kn = _negative_feedback_controller(gain=gain, unstable_pole=unstable)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chk = frf_loop_checks(batch, Kn, sign=-1)
        chk_pkg = frf_loop_checks(batch, -Kn, sign=1)  # the package's u = +K y, same loop
    true = [_closed_loop_unstable(g, Kn, -1) for g in plants]
    np.testing.assert_array_equal(chk.unstable_poles, true)
    np.testing.assert_array_equal(chk_pkg.unstable_poles, true)
    np.testing.assert_allclose(chk_pkg.loop, chk.loop, rtol=1e-12)
    assert all(c.open_loop_unstable == (unstable is not None) for c in chk.nyquist)
    assert all(c.integrators == 3 for c in chk.nyquist)  # rigid body + the controller's
    assert max(c.residual for c in chk.nyquist) < 1e-6


def test_the_cases_above_include_unstable_loops(continuous_truth):
    batch, plants = continuous_truth
    counts = {
        _closed_loop_unstable(plants[0], _negative_feedback_controller(gain=g), -1)
        for g in (0.5, 1.0, 8.0)
    }
    assert 0 in counts and max(counts) >= 2


@pytest.mark.parametrize("gain", [0.5, 1.0, 3.0, 6.0])
@pytest.mark.parametrize("unstable", [None, 150.0])
def test_nyquist_count_equals_closed_loop_poles_discrete(sampled_truth, gain, unstable):
    batch, plants, T = sampled_truth
    Kn = control.c2d(_negative_feedback_controller(gain=gain, unstable_pole=unstable), T, "tustin")
    K = -Kn  # package convention
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chk = frf_loop_checks(batch, K, sign=1)
    true = [_closed_loop_unstable(g, K, +1) for g in plants]
    np.testing.assert_array_equal(chk.unstable_poles, true)
    assert all(c.integrators == 3 for c in chk.nyquist)


@pytest.mark.parametrize("kp", [0.2, 0.6])
def test_discrete_count_with_loop_gain_above_one_at_the_band_top(sampled_truth, kp):
    # a static PZT gain keeps |L| large up to Nyquist: the count closes the locus to the
    # real axis there (odd counts: a real pole beyond z = −1), and says so when |L| ≥ 1
    batch, plants, T = sampled_truth
    Kc = _negative_feedback_controller()
    Kn = control.ss(
        Kc.A,
        Kc.B,
        np.vstack([Kc.C[[0]], np.zeros((1, Kc.nstates))]),
        np.vstack([Kc.D[[0]], [[kp]]]),
    )
    K = -control.c2d(Kn, T, "tustin")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chk = frf_loop_checks(batch, K, sign=1)
    true = [_closed_loop_unstable(g, K, +1) for g in plants]
    np.testing.assert_array_equal(chk.unstable_poles, true)
    assert any(z % 2 for z in true) == (kp > 0.4)
    top = [any("top of the band" in n for n in c.notes) for c in chk.nyquist]
    assert all(top) == (kp > 0.4)
    assert np.all(chk.reliable == ~np.array(top))
    assert np.all((chk.top_gain_db >= 0) == np.array(top))


def test_sensitivity_convention(continuous_truth):
    batch, plants = continuous_truth
    Kn = _negative_feedback_controller()
    chk = frf_loop_checks(batch, -Kn, sign=1, warn=False)
    # u = +K y with K = −Kn: S = 1/(1 − G K) = 1/(1 + G Kn); G and Kn evaluated apart
    # (python-control's evaluation of the 23-state series G Kn at HDD scale is off by
    # orders of magnitude: the resolvent's condition number is ~1e22)
    i = [100, 3000, 6000]
    for p, g in enumerate(plants):
        GK = np.array([np.asarray(g(1j * w)) @ np.asarray(Kn(1j * w)) for w in batch.omega[i]])
        np.testing.assert_allclose(chk.sensitivity[p, i], 1.0 / (1.0 + GK.ravel()), rtol=1e-8)
        np.testing.assert_allclose(chk.loop[p, i], GK.ravel(), rtol=1e-8)


def test_margins_closed_form():
    w = np.logspace(-2, 2, 4001)
    for k in (0.5, 1.0, 1.5):
        m = loop_margins(w, k / (1j * w * (1j * w + 1.0) ** 2))  # k / (s (s + 1)²)
        assert m.gain_margin == pytest.approx(20 * np.log10(2.0 / k), abs=1e-4)
        np.testing.assert_allclose(m.phase_crossovers, [1.0], rtol=1e-5)
        # phase margin: |L(jωc)| = 1 → ωc (1 + ωc²) = k
        wc = np.real(np.roots([1.0, 0.0, 1.0, -k])[np.isreal(np.roots([1.0, 0.0, 1.0, -k]))])[0]
        pm = 180 - 90 - 2 * np.degrees(np.arctan(wc))
        assert m.phase_margin == pytest.approx(pm, abs=1e-3)
    # a conditionally stable loop: a crossing with |L| > 1 gives a negative (reduction) margin
    L = 4.0 * (1j * w + 0.5) ** 2 / (1j * w) ** 3 / (1j * w / 10 + 1) ** 2
    m = loop_margins(w, L)
    assert np.any(m.gain_margins < 0) and np.any(m.gain_margins > 0)
    assert m.gain_margin == pytest.approx(np.min(np.abs(m.gain_margins)))


def test_margins_agree_with_python_control():
    # a conditionally stable loop with several crossings, of moderate scale
    L = 40.0 * (S + 2.0) ** 2 / (S**3 * (S / 60 + 1) ** 2 * (S**2 / 400 + 0.02 * S / 20 + 1))
    w = np.geomspace(0.05, 500.0, 20000)
    m = loop_margins(w, np.asarray(L(1j * w)).ravel())
    gm, pm, _, wpc, wgc, _ = control.stability_margins(L, returnall=True)
    np.testing.assert_allclose(np.sort(m.gain_crossovers), np.sort(wgc), rtol=1e-5)
    np.testing.assert_allclose(np.sort(m.phase_crossovers), np.sort(wpc), rtol=1e-5)
    assert m.phase_margin == pytest.approx(np.min(np.abs(pm)), abs=1e-3)
    assert m.gain_margin == pytest.approx(np.min(np.abs(20 * np.log10(gm))), abs=1e-3)
    assert len(wpc) >= 2


def test_predicted_pes_matches_the_exact_continuous_closed_loop(continuous_truth):
    from ctrl_uncertain.reduction.h2 import h2_norm
    from ctrl_uncertain.robust.problem import TrackFollowingWeights, track_following_problem

    batch, plants = continuous_truth
    Kn = _negative_feedback_controller()
    noise_filter = control.ss(control.tf([0.02 * W * 8000], [1.0, W * 8000]))  # coloured
    dists = [
        Disturbance(
            "runout",
            "position",
            control.ss(
                control.tf([10.0 * (W * 300) ** 2], [1.0, np.sqrt(2) * W * 300, (W * 300) ** 2])
            ),
        ),
        Disturbance("rv", "vcm", control.ss(control.tf([0.05 * W * 500], [1.0, W * 500]))),
        Disturbance("noise", "noise", noise_filter),
    ]
    chk = frf_loop_checks(batch, Kn, sign=-1, disturbances=dists, warn=False)
    for p, g in enumerate(plants):
        P, _, _ = track_following_problem(
            g,
            TrackFollowingWeights(stroke=0.0),
            disturbances=[*dists, Disturbance.white_noise(1e-30, name="white")],
        )
        cl = P.nominal.lft(-Kn)  # the LFT convention is u = +K y
        for j, d in enumerate(dists):
            sub = control.ss(cl.A, cl.B[:, [j]], cl.C[[0]], 0.0)
            assert chk.variances[d.name][p] == pytest.approx(h2_norm(sub) ** 2, rel=5e-3), d.name
    rro = PeriodicDisturbance(120.0, [3.0, 1.0, 0.5])
    chk = frf_loop_checks(batch, Kn, sign=-1, disturbances=[rro], warn=False)
    for p, g in enumerate(plants):
        exact = 0.0
        for a, f in zip(rro.amplitudes, rro.frequencies_hz, strict=True):
            gk = (np.asarray(g(1j * W * f)) @ np.asarray(Kn(1j * W * f))).item()
            exact += a**2 / 2 * abs(1.0 / (1.0 + gk)) ** 2
        assert chk.variances["rro"][p] == pytest.approx(exact, rel=1e-3)


def test_fragile_loops_warn_and_bad_input_raises(continuous_truth, sampled_truth):
    batch, _ = continuous_truth
    with pytest.warns(UserWarning, match="fragile"):
        chk = frf_loop_checks(batch, _negative_feedback_controller(gain=8.0), sign=-1)
    assert np.all(chk.fragile)
    ok = frf_loop_checks(batch, _negative_feedback_controller(), sign=-1, warn=False)
    assert not np.any(ok.fragile)
    assert "worst" in ok.summary()
    Kd = control.c2d(_negative_feedback_controller(), 2.5e-5, "tustin")
    with pytest.raises(ValueError, match="discrete controller needs sampled data"):
        frf_loop_checks(batch, Kd)
    sbatch, _, T = sampled_truth
    with pytest.raises(ValueError, match="dt"):
        frf_loop_checks(sbatch, control.c2d(_negative_feedback_controller(), 2 * T, "tustin"))
    with pytest.raises(ValueError, match="sign"):
        frf_loop_checks(batch, _negative_feedback_controller(), sign=0)
    with pytest.raises(ValueError, match="outputs"):
        frf_loop_checks(batch, control.ss(-1.0, 1.0, 1.0, 0.0))


def test_nyquist_count_on_a_band_limited_loop_and_notes():
    w = np.logspace(-1, 1, 300)
    lo = low_grid(1e-5, w[0])

    def loop(x, k):
        return k / (1j * x * (1j * x + 1.0) ** 2)

    assert nyquist_count(loop(w, 1.0), lo, loop(lo, 1.0)).unstable == 0
    assert nyquist_count(loop(w, 4.0), lo, loop(lo, 4.0)).unstable == 2  # GM < 0
    c = nyquist_count(loop(w[:100], 1.0), lo, loop(lo, 1.0))  # the band stops at |L| > 1
    assert any("top of the band" in n for n in c.notes)
    with pytest.raises(ValueError, match="low_omega"):
        nyquist_count(loop(w, 1.0), lo[::-1], loop(lo, 1.0))


def _free_chain(seed):
    """A free 3-mass chain with non-proportional damping (not the generator's model form):
    position of mass 3 per force on masses 1 and 3; state space and its response."""
    rng = np.random.default_rng(seed)
    m = np.array([1.0, 0.5, 0.2])
    c = np.array([0.0, 0.6, 0.3])
    k = np.array([0.0, 2e4, 1.5e4]) * (1 + 0.02 * rng.standard_normal(3))

    def chain(v):
        return np.array([[v[0] + v[1], -v[1], 0], [-v[1], v[1] + v[2], -v[2]], [0, -v[2], v[2]]])

    Minv = np.diag(1 / m)
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Minv @ chain(k), -Minv @ chain(c)]])
    B = np.vstack([np.zeros((3, 2)), Minv[:, [0, 2]]])
    C = np.array([[0, 0, 1.0, 0, 0, 0]])
    return control.ss(A, B, C, np.zeros((1, 2)))


@pytest.mark.parametrize(("gain", "expected"), [(0.3, 2), (3.0, 2), (10.0, 0)])
def test_nyquist_count_on_a_mass_spring_chain_not_from_the_generator(gain, expected):
    plants = [_free_chain(seed) for seed in range(3)]
    omega = np.geomspace(0.5, 3000.0, 6000)
    frf = np.stack([np.asarray(g(1j * omega)).reshape(1, 2, -1) for g in plants])
    batch = cu.FRFBatch(omega, frf, inputs=("f1", "f3"), outputs=("x3",))
    # PID-like on the force at mass 1, a low-passed gain on mass 3 (u = −K y)
    k1 = gain * 60.0 * (S + 3.0) * (S + 10.0) / (S * (S + 100.0)) / (1 + S / 300.0)
    k3 = gain * 2.0 / (1 + S / 50.0)
    Kn = control.ss(control.tf([[k1.num[0][0]], [k3.num[0][0]]], [[k1.den[0][0]], [k3.den[0][0]]]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chk = frf_loop_checks(batch, Kn, sign=-1)
    true = [_closed_loop_unstable(g, Kn, -1) for g in plants]
    np.testing.assert_array_equal(chk.unstable_poles, true)
    assert true == [expected] * 3  # the cases hold stable and unstable loops
    assert all(c.integrators == 3 for c in chk.nyquist)  # the free chain's rigid body + 1
