"""Measurement settings (ctrl_uncertain.measurement) and their FRFBatch / file round trips."""

import warnings

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.measurement import Measurement, zoh_response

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
    with pytest.raises(ValueError, match="hold_divisions"):
        Measurement(TS, hold_divisions=4)
    with pytest.raises(ValueError, match="delay"):
        Measurement(TS, delay=np.nan)
    with pytest.raises(ValueError, match="delay"):
        Measurement(TS, delay=-1e-6)


def test_json_round_trip_exact():
    m = Measurement(sample_time=TS, delay=TS / 7)
    back = Measurement.from_json(m.to_json())
    assert back == m and back.sample_time == TS and back.delay == TS / 7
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


def test_zoh_response_matches_c2d_and_dataset():
    b, truth = cu.datasets.dual_stage_hdd(n_plants=1, noise=0.0, n_freq=50, sampled=True)
    m = Measurement(truth.sample_time, delay=truth.delay)
    sys = truth.plants[0].statespace()
    g = zoh_response(sys, b.omega, m)
    np.testing.assert_allclose(g, b.frf[0], rtol=1e-9)
    sysd = control.c2d(sys, TS, "zoh")
    ref = sysd(np.exp(1j * b.omega * TS)) * np.exp(-1j * b.omega * truth.delay)
    np.testing.assert_allclose(g, ref, rtol=2e-6)  # c2d on raw HDD units loses digits
    # continuous measurement: G(jw) e^{-jw tau}
    gc = zoh_response(sys, b.omega, Measurement(delay=1e-6))
    np.testing.assert_allclose(gc, sys(1j * b.omega) * np.exp(-1j * b.omega * 1e-6), rtol=1e-10)
    with pytest.raises(ValueError, match="measurement"):
        zoh_response(sys, b.omega, {"sample_time": TS})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match="sys"):
            zoh_response(sysd, b.omega, m)
