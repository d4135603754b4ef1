"""Measurement settings (ctrl_uncertain.data.measurement) and their FRFBatch / file round trips."""

import warnings

import control
import numpy as np
import pytest
import scipy.linalg

import ctrl_uncertain as cu
from ctrl_uncertain.data.measurement import Measurement, zoh_response

TS = np.pi / 1.26e5


@pytest.fixture
def batch():
    b, _ = cu.datasets.dual_stage_hdd(n_plants=2, n_freq=60, seed=3)
    m = Measurement(sample_time=TS, delay=TS / 3)
    return cu.FRFBatch(b.omega, b.frf, b.inputs, b.outputs, b.plants, measurement=m)


def test_defaults_and_validation():
    m = Measurement()
    assert m.sample_time is None and not m.sampled and m.nyquist == np.inf and m.delay == 0.0
    assert Measurement(TS).nyquist == pytest.approx(1.26e5, rel=1e-14)
    with pytest.raises(ValueError, match="sample_time"):
        Measurement(sample_time=-1.0)
    with pytest.raises(ValueError, match="sample_time"):
        Measurement(sample_time="1e-5")
    with pytest.raises(ValueError, match="hold.*only 'zoh'"):
        Measurement(TS, hold="multirate")
    for bad in (0, 2.5, True, -1, "4"):
        with pytest.raises(ValueError, match="hold_divisions"):
            Measurement(TS, hold_divisions=bad)
    m4 = Measurement(TS, hold_divisions=np.int64(4))
    assert m4.hold_divisions == 4 and type(m4.hold_divisions) is int
    assert m4.hold_time == TS / 4 and m4.nyquist == Measurement(TS).nyquist
    assert Measurement(TS).hold_time == TS and Measurement().hold_time is None
    with pytest.raises(ValueError, match="delay"):
        Measurement(TS, delay=np.nan)
    with pytest.raises(ValueError, match="delay"):
        Measurement(TS, delay=-1e-6)


def test_json_round_trip_exact():
    m = Measurement(sample_time=TS, delay=TS / 7)
    back = Measurement.from_json(m.to_json())
    assert back == m and back.sample_time == TS and back.delay == TS / 7
    m4 = Measurement(sample_time=TS, hold_divisions=4, delay=TS / 7)
    back = Measurement.from_json(m4.to_json())
    assert back == m4 and back.hold_divisions == 4 and back != m
    with pytest.raises(ValueError, match="hold_divisions"):
        Measurement.from_json(m4.to_json().replace('"hold_divisions":4', '"hold_divisions":0'))
    with pytest.raises(ValueError, match="doc"):
        Measurement.from_dict({"sample_time": TS, "bogus": 1})
    with pytest.raises(ValueError, match="text"):
        Measurement.from_json("{not json")


def test_batch_carries_measurement(batch):
    m = batch.measurement
    assert m.sample_time == TS
    assert batch[0].measurement == m
    assert batch[[1, 0]].measurement == m
    assert batch.select(inputs=["pzt"]).measurement == m
    assert batch.band(1e3, 5e3, hz=True).measurement == m
    assert cu.FRFBatch.concat([batch[0], batch[1]]).measurement == m
    other = cu.FRFBatch(batch.omega, batch.frf[:1], batch.inputs, batch.outputs, ["x"])
    with pytest.raises(ValueError, match=r"batches\[1\].*measurement"):
        cu.FRFBatch.concat([batch[0], other])
    with pytest.raises(ValueError, match="measurement"):
        cu.FRFBatch(batch.omega, batch.frf, measurement={"sample_time": TS})
    assert not batch.equals(other)


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".csv"])
def test_file_round_trip_exact(batch, tmp_path, suffix):
    path = tmp_path / f"b{suffix}"
    batch.save(path)
    back = cu.FRFBatch.load(path)
    assert back.equals(batch)
    assert back.measurement == batch.measurement
    # without a measurement the file is as before and loads with None
    plain = cu.FRFBatch(batch.omega, batch.frf, batch.inputs, batch.outputs, batch.plants)
    plain.save(tmp_path / f"p{suffix}")
    assert cu.FRFBatch.load(tmp_path / f"p{suffix}").measurement is None
    if suffix == ".csv":
        assert not (tmp_path / "p.csv").read_text().startswith("#")


def test_uff_drops_measurement_with_warning(batch, tmp_path):
    pytest.importorskip("pyuff")
    with pytest.warns(UserWarning, match="UFF"):
        batch.save(tmp_path / "b.uff")
    back = cu.FRFBatch.load(tmp_path / "b.uff")
    assert back.measurement is None
    np.testing.assert_array_equal(back.frf, batch.frf)


def test_bad_stored_measurement(tmp_path, batch):
    path = tmp_path / "b.csv"
    batch.save(path)
    text = path.read_text().replace('"hold":"zoh"', '"hold":"foh"')
    path.write_text(text)
    with pytest.raises(ValueError, match="measurement"):
        cu.FRFBatch.load(path)


def _zoh_per_mode(plant, omega, ts, delay):
    """Independent, well-conditioned reference of eq. M1: each mode on its own, in time
    scaled by Ts.

    A ZOH discretisation is invariant under time scaling: r / (s² + 2ζωn s + ωn²) with
    period Ts is r Ts² / (σ² + 2ζa σ + a²), a = ωn Ts, with period 1. Per mode the
    3x3 exponentials of [[0, 1, 0], [-a², -2ζa, 1], [0, 0, 0]] t (entries O(1..100)) at
    t = 1 and t = 1 − e (e = ε/Ts, the fraction of the delay τ = d Ts + ε) give Φ, Γ and
    Γ₀ = Γ(1 − e), Γ₁ = Γ − Γ₀, and the 2x2 resolvent is written out; no raw HDD-unit
    matrix (cond ~ 1e11) is ever formed, unlike control.c2d + tb05ad.
    """
    d = int(np.floor(delay / ts + 1e-9))
    e = delay / ts - d
    e = 0.0 if e < 1e-9 else e
    z = np.exp(1j * omega * ts)
    g = np.asarray(plant.feedthrough, complex)[..., None] * (1 / z if e else 1.0)
    for m in plant.modes:
        a = m.wn * ts
        block = np.array([[0.0, 1.0, 0.0], [-a * a, -2.0 * m.zeta * a, 1.0], [0.0, 0.0, 0.0]])
        phi = scipy.linalg.expm(block)
        ad, gam = phi[:2, :2], phi[:2, 2]
        g0 = scipy.linalg.expm(block * (1.0 - e))[:2, 2]
        v = g0[:, None] + (gam - g0)[:, None] / z  # Γ₀ + Γ₁ z⁻¹
        det = (z - ad[0, 0]) * (z - ad[1, 1]) - ad[0, 1] * ad[1, 0]
        x1 = ((z - ad[1, 1]) * v[0] + ad[0, 1] * v[1]) / det  # first row of (zI - Φ)^-1 v
        g = g + np.asarray(m.residues)[..., None] * ts**2 * x1
    return g * z**-d


@pytest.mark.parametrize("seed", range(3))
def test_zoh_response_matches_an_independent_reference_and_dataset(seed):
    b, truth = cu.datasets.dual_stage_hdd(
        n_plants=1, noise=0.0, n_freq=50, sampled=True, seed=seed
    )
    m = Measurement(truth.sample_time, delay=truth.delay)
    sys = truth.plants[0].statespace()
    g = zoh_response(sys, b.omega, m)
    np.testing.assert_allclose(g, b.frf[0], rtol=1e-9)
    # not control.c2d: through slycot's tb05ad on raw HDD units it loses up to ~5e-6
    # near 10 kHz (cond ~ 3e11), depending on the backend python-control picks
    ref = _zoh_per_mode(truth.plants[0], b.omega, truth.sample_time, truth.delay)
    np.testing.assert_allclose(g, ref, rtol=1e-10)  # observed 2e-13
    # continuous measurement: G(jw) e^{-jw tau}, against the closed-form modal sum
    gc = zoh_response(sys, b.omega, Measurement(delay=1e-6))
    gref = truth.plants[0].frequency_response(b.omega) * np.exp(-1j * b.omega * 1e-6)
    np.testing.assert_allclose(gc, gref, rtol=1e-10)
    sysd = control.c2d(sys, TS, "zoh")  # only as a discrete-time model to refuse
    with pytest.raises(ValueError, match="measurement"):
        zoh_response(sys, b.omega, {"sample_time": TS})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match="sys"):
            zoh_response(sysd, b.omega, m)


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".csv"])
def test_file_round_trip_keeps_hold_divisions(batch, tmp_path, suffix):
    m = Measurement(sample_time=TS, hold_divisions=4, delay=TS / 3)
    b4 = cu.FRFBatch(
        batch.omega, batch.frf, batch.inputs, batch.outputs, batch.plants, measurement=m
    )
    b4.save(tmp_path / f"b{suffix}")
    back = cu.FRFBatch.load(tmp_path / f"b{suffix}")
    assert back.equals(b4) and back.measurement.hold_divisions == 4


def _scaled_plant(rigid: bool = True):
    """(Rigid body +) three modes + D in units where Ts = 1 (well conditioned for c2d)."""
    sys = control.tf([0.05], [1.0])
    if rigid:
        sys = sys + control.tf([0.3], [1.0, 0.0, 0.0])
    for w, z, r in ((0.7, 0.02, 0.4), (2.6, 0.01, 3.0), (5.0, 0.03, 8.0)):  # 5 > pi: aliased
        sys = sys + control.tf([r], [1.0, 2 * z * w, w**2])
    return control.ss(sys)


def _lifted_c2d(sys, h, d, p, q, omega):
    """Independent truth of eq. M1 at hold time h with the delay τ = (d + p/q) h.

    ``control.c2d`` samples the plant at the fast rate h/q; one hold period is q fast
    steps, the delayed held input being u_{k−d−1} for the first p of them and u_{k−d}
    for the rest, so lifting the fast model over one period gives
    ``x_{k+1} = A_f^q x_k + Σ_{j≥p} A_f^{q−1−j} B_f u_{k−d} + Σ_{j<p} A_f^{q−1−j} B_f u_{k−d−1}``
    and ``y_k = C x_k + D u_{k−d−1}`` (p > 0): matrix powers of python-control's ZOH
    model, no matrix exponential at h − ε.
    """
    fast = control.c2d(sys, h / q, "zoh")
    af, bf, c, dd = (np.asarray(x, float) for x in (fast.A, fast.B, fast.C, fast.D))
    pw = [np.linalg.matrix_power(af, q - 1 - j) @ bf for j in range(q)]
    phi = np.linalg.matrix_power(af, q)
    g0, g1 = sum(pw[p:]), sum(pw[:p]) if p else np.zeros_like(bf)
    z = np.exp(1j * omega * h)
    n = phi.shape[0]
    out = []
    for zk in z:
        r = np.linalg.solve(zk * np.eye(n) - phi, g0 + g1 / zk)
        out.append((c @ r + (dd / zk if p else dd)) * zk**-d)
    return np.moveaxis(np.array(out), 0, -1)


@pytest.mark.parametrize("n", [2, 4, 7])
def test_zoh_response_multirate_matches_lifted_c2d_at_hold_time(n):
    """Eq. M2 with τ = 0.4 = (0.8, 1.6, 2.8) h: against a lifted fast-rate control.c2d."""
    ts, tau = 1.0, 0.4
    sys = _scaled_plant()
    omega = np.linspace(0.01, 0.99 * np.pi / ts, 200)
    m = Measurement(ts, hold_divisions=n, delay=tau)
    g = zoh_response(sys, omega, m)
    h = ts / n
    whole, frac = divmod(round(tau / h * 5), 5)  # τ/h is a multiple of 1/5 for these n
    ref = _lifted_c2d(sys, h, whole, frac, 5, omega)
    np.testing.assert_allclose(g, ref, rtol=1e-9, atol=0)
    # the model before issue 15, G_h e^{−jωτ}, is wrong in the aliases by far more
    old = control.c2d(sys, h, "zoh")(np.exp(1j * omega * h), squeeze=False)
    old = old * np.exp(-1j * omega * tau)
    assert np.max(np.abs(old / ref - 1)) > 1e-3
    # the hold shrinks with N: the multirate response is closer to the continuous one
    cont = sys(1j * omega, squeeze=False)
    plain = zoh_response(sys, omega, Measurement(ts, delay=tau))
    err_n = np.abs(g * np.exp(1j * omega * tau) / cont - 1)
    err_1 = np.abs(plain * np.exp(1j * omega * tau) / cont - 1)
    assert np.median(err_n) < 0.5 * np.median(err_1)


def test_zoh_response_multirate_matches_simulation():
    """Eq. M2 by direct simulation: a tone at the fast rate through the ZOH at h, output
    decimated to Ts; its steady-state complex amplitude is the response."""
    ts, n = 1.0, 4
    h = ts / n
    stable = _scaled_plant(rigid=False)
    sysd = control.c2d(stable, h, "zoh")
    w = 1.3
    k = np.arange(4000 * n)
    y = control.forced_response(sysd, T=k * h, U=np.cos(w * k * h)).outputs
    keep = k[-n * 1000 :: n]  # output samples at Ts, after the transient
    amp = 2 * np.mean(y[keep] * np.exp(-1j * w * keep * h))  # tone amplitude by correlation
    g = zoh_response(stable, [w], Measurement(ts, hold_divisions=n))[0, 0, 0]
    assert abs(amp / g - 1) < 1e-3


@pytest.mark.parametrize("k", [0, 1, 3])
def test_zoh_response_whole_sample_delay_is_the_old_formula(k):
    """τ = k Ts: eq. M1 is G_zoh(e^{jωT}) e^{−jωτ} (the model before issue 15) to 1e-12."""
    import scipy.linalg

    b, truth = cu.datasets.dual_stage_hdd(
        n_plants=1, noise=0.0, n_freq=50, sampled=True, delay=k * TS
    )
    sys = truth.plants[0].statespace()
    m = Measurement(truth.sample_time, delay=truth.delay)
    assert m.delay_split == (k, 0.0)
    a, bb, c, d = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    nx, nu = a.shape[0], bb.shape[1]
    block = np.zeros((nx + nu, nx + nu))
    block[:nx, :nx], block[:nx, nx:] = a, bb
    phi = scipy.linalg.expm(block * truth.sample_time)
    z = np.exp(1j * b.omega * truth.sample_time)
    res = np.linalg.solve(
        z[:, None, None] * np.eye(nx) - phi[:nx, :nx],
        np.broadcast_to(phi[:nx, nx:], (z.size, nx, nu)),
    )
    old = (np.einsum("ik,lkj->ijl", c, res) + d[..., None]) * np.exp(-1j * b.omega * truth.delay)
    np.testing.assert_allclose(zoh_response(sys, b.omega, m), old, rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.frf[0], old, rtol=1e-12, atol=0)
    again, _ = cu.datasets.dual_stage_hdd(
        n_plants=1, noise=0.0, n_freq=50, sampled=True, hold_divisions=1, delay=k * TS
    )
    np.testing.assert_array_equal(again.frf, b.frf)
    assert again.measurement == m


def test_dataset_multirate_hold():
    b, truth = cu.datasets.dual_stage_hdd(
        n_plants=2, noise=0.0, n_freq=50, sampled=True, hold_divisions=4
    )
    m = b.measurement
    assert m.hold_divisions == 4 and truth.hold_divisions == 4 and m.hold_time == TS / 4
    for p, plant in enumerate(truth.plants):
        np.testing.assert_allclose(
            zoh_response(plant.statespace(), b.omega, m), b.frf[p], rtol=1e-9
        )
    np.testing.assert_array_equal(truth.frequency_response(b.omega), b.frf)
    for bad in (0, 2.5, True, -1):
        with pytest.raises(ValueError, match="hold_divisions"):
            cu.datasets.dual_stage_hdd(n_plants=1, n_freq=20, sampled=True, hold_divisions=bad)


def _simulated_response(sys, ts, tau, w, n_samples=700, n_fit=120):
    """Steady-state response at ``w`` of the sampled loop, by time-domain simulation.

    The tone ``u_k = cos(w k Ts)`` is held, delayed by τ and fed to the continuous plant,
    integrated by an explicit Runge–Kutta method (no matrix exponential) piece by piece
    between the instants where the delayed held input steps; ``y_k = C x(kTs) +
    D u(kTs − τ)``. The last ``n_fit`` samples are fitted by ``a cos + b sin`` (exact for
    a tone), the response being ``a − j b``.
    """
    import scipy.integrate

    a, b, c, d = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
    k = np.arange(n_samples)
    u = np.cos(w * k * ts)
    steps = tau + ts * np.arange(n_samples)  # u_j is applied on [j Ts + τ, (j + 1) Ts + τ)
    grid = np.unique(np.concatenate([k * ts, steps[steps < k[-1] * ts]]))
    x = np.zeros(a.shape[0])
    y = np.empty(n_samples)
    for t0, t1 in zip(grid[:-1], grid[1:], strict=True):
        j = int(np.floor((t0 - tau) / ts + 1e-9))
        uj = u[j] if j >= 0 else 0.0
        if abs(t0 / ts - round(t0 / ts)) < 1e-9:
            kk = round(t0 / ts)
            y[kk] = c[0] @ x + d[0, 0] * uj
        sol = scipy.integrate.solve_ivp(
            lambda _t, s, v=uj: a @ s + b[:, 0] * v, (t0, t1), x, method="DOP853",
            rtol=1e-12, atol=1e-14,
        )  # fmt: skip
        x = sol.y[:, -1]
    kf = k[-n_fit - 1 : -1]
    lhs = np.column_stack([np.cos(w * kf * ts), np.sin(w * kf * ts)])
    (ca, cb), *_ = np.linalg.lstsq(lhs, y[kf], rcond=None)
    return ca - 1j * cb


@pytest.mark.parametrize("tau", [0.3, 1.5, 2.75])
def test_zoh_response_fractional_delay_matches_time_domain_simulation(tau):
    """Eq. M1 with a fractional delay is what the sampled loop sees at the sample instants."""
    sys = control.tf([0.05], [1.0])  # D ≠ 0: it enters as D z^{-1} z^{-d}
    for w, z, r in ((0.7, 0.1, 0.4), (2.6, 0.08, 3.0), (5.0, 0.1, 8.0)):  # 5 > π: aliased
        sys = sys + control.tf([r], [1.0, 2 * z * w, w**2])
    sys = control.ss(sys)
    omega = np.array([0.4, 1.3, 2.9])
    g = zoh_response(sys, omega, Measurement(1.0, delay=tau))[0, 0]
    sim = np.array([_simulated_response(sys, 1.0, tau, w) for w in omega])
    np.testing.assert_allclose(g, sim, rtol=1e-7)
    old = control.c2d(sys, 1.0, "zoh")(np.exp(1j * omega), squeeze=True) * np.exp(
        -1j * omega * tau
    )
    assert np.max(np.abs(old / sim - 1)) > 1e-2  # the model before issue 15 misses it


@pytest.mark.parametrize("tau", [0.0, 1e-7, 0.3, 1.0, 1.7, 3.0 - 1e-7])
def test_closed_form_modal_image_with_fractional_delay(tau):
    """Eq. ZD of modal_sum (scalar exponentials per mode) against the matrix exponentials
    of zoh_response: rigid body, under-, over-damped modes, s/den terms and D."""
    from ctrl_uncertain.modal_sum import modal_statespace, modal_zoh_response, zoh_basis

    omega = np.linspace(0.05, 3.1, 80)
    z = np.exp(1j * omega)
    wn, zeta = np.array([0.0, 0.7, 2.6, 5.0, 1.5]), np.array([0.0, 0.02, 0.01, 0.03, 1.3])
    res = np.array([0.3, 0.4, 3.0, 8.0, 1.0])[:, None, None]
    feed = np.array([[0.05]])
    m = Measurement(1.0, delay=tau)
    _, eps = m.delay_split
    ref = zoh_response(modal_statespace(wn, zeta, res, feed), omega, m)
    got = modal_zoh_response(z, 1.0, wn, zeta, res, feed, fraction=eps)
    np.testing.assert_allclose(got * np.exp(-1j * omega * tau), ref, rtol=1e-11)
    vel = control.ss(control.tf([1.0, 0.0], [1.0, 2 * 0.02 * 0.7, 0.49]))  # s/den
    _, h_a = zoh_basis(z, [0.7], [0.02], 1.0, eps)
    ref = zoh_response(vel, omega, m)[0, 0]
    np.testing.assert_allclose(h_a[0] * np.exp(-1j * omega * tau), ref, rtol=1e-10)
