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
    3x3 exponential of [[0, 1, 0], [-a², -2ζa, 1], [0, 0, 0]] (entries O(1..100))
    gives Ad, Bd, and the 2x2 resolvent is written out; no raw HDD-unit matrix
    (cond ~ 1e11) is ever formed, unlike control.c2d + tb05ad.
    """
    z = np.exp(1j * omega * ts)
    g = np.asarray(plant.feedthrough, complex)[..., None] * np.ones(omega.size)
    for m in plant.modes:
        a = m.wn * ts
        block = np.array([[0.0, 1.0, 0.0], [-a * a, -2.0 * m.zeta * a, 1.0], [0.0, 0.0, 0.0]])
        phi = scipy.linalg.expm(block)
        ad, bd = phi[:2, :2], phi[:2, 2]
        det = (z - ad[0, 0]) * (z - ad[1, 1]) - ad[0, 1] * ad[1, 0]
        x1 = ((z - ad[1, 1]) * bd[0] + ad[0, 1] * bd[1]) / det  # first row of (zI - Ad)^-1 Bd
        g = g + np.asarray(m.residues)[..., None] * ts**2 * x1
    return g * np.exp(-1j * omega * delay)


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


@pytest.mark.parametrize("n", [2, 4, 7])
def test_zoh_response_multirate_matches_c2d_at_hold_time(n):
    """Eq. M2: G_h(e^{jwh}) e^{-jw tau}, h = Ts/N, against control.c2d(G, h, 'zoh')."""
    ts, tau = 1.0, 0.4
    sys = _scaled_plant()
    omega = np.linspace(0.01, 0.99 * np.pi / ts, 200)
    m = Measurement(ts, hold_divisions=n, delay=tau)
    g = zoh_response(sys, omega, m)
    h = ts / n
    sysd = control.c2d(sys, h, "zoh")
    ref = sysd(np.exp(1j * omega * h), squeeze=False) * np.exp(-1j * omega * tau)
    np.testing.assert_allclose(g, ref, rtol=1e-10, atol=0)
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


def test_zoh_response_plain_hold_unchanged():
    """N = 1 is eq. M1 exactly: bit-identical to the single-rate computation."""
    import scipy.linalg

    b, truth = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.0, n_freq=50, sampled=True)
    sys = truth.plants[0].statespace()
    m = Measurement(truth.sample_time, delay=truth.delay)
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
    np.testing.assert_array_equal(zoh_response(sys, b.omega, m), old)
    np.testing.assert_array_equal(b.frf[0], old)
    again, _ = cu.datasets.dual_stage_hdd(
        n_plants=1, noise=0.0, n_freq=50, sampled=True, hold_divisions=1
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
