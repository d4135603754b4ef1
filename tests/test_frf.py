import control
import numpy as np
import pytest

import ctrl_uncertain as cu


def _batch(n_plants=3, ny=1, nu=2, n_freq=50):
    omega = np.linspace(100.0, 1.0e4, n_freq)
    rng = np.random.default_rng(1)
    shape = (n_plants, ny, nu, n_freq)
    frf = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
    return cu.FRFBatch(omega, frf, inputs=("vcm", "pzt")[:nu], outputs=("y",) * ny)


def test_construction_and_properties():
    b = _batch()
    assert (b.n_plants, b.n_outputs, b.n_inputs, b.n_freq) == (3, 1, 2, 50)
    assert b.plants == ("plant0", "plant1", "plant2")
    np.testing.assert_allclose(b.freq_hz * 2 * np.pi, b.omega)
    with pytest.raises(ValueError):
        b.frf[0, 0, 0, 0] = 0  # read-only


def test_single_plant_3d_input():
    omega = np.array([1.0, 2.0, 3.0])
    b = cu.FRFBatch(omega, np.ones((1, 1, 3)))
    assert b.frf.shape == (1, 1, 1, 3)


@pytest.mark.parametrize(
    ("omega", "match"),
    [
        ([1.0, 3.0, 2.0], "strictly increasing"),
        ([1.0, 2.0, 2.0], "duplicate frequency"),
        ([0.0, 1.0, 2.0], "positive"),
        ([-1.0, 1.0, 2.0], "positive"),
        ([1.0, np.nan, 2.0], "non-finite"),
        ([[1.0, 2.0, 3.0]], "1-d"),
    ],
)
def test_bad_omega(omega, match):
    with pytest.raises(ValueError, match=match):
        cu.FRFBatch(omega, np.ones((1, 1, 1, 3)))


def test_non_finite_frf_names_location():
    frf = np.ones((2, 1, 2, 4), complex)
    frf[1, 0, 1, 2] = np.inf
    with pytest.raises(ValueError, match=r"plant 1, output 0, input 1, frequency index 2"):
        cu.FRFBatch([1.0, 2.0, 3.0, 4.0], frf)


def test_shape_mismatch_and_conversion():
    with pytest.raises(ValueError, match="omega has 3"):
        cu.FRFBatch([1.0, 2.0, 3.0], np.ones((1, 1, 1, 4)))
    with pytest.raises(ValueError, match="expected shape"):
        cu.FRFBatch([1.0, 2.0], np.ones((2, 2)))
    with pytest.raises(ValueError, match="cannot convert"):
        cu.FRFBatch([1.0, 2.0], [[["a", "b"]]])
    with pytest.raises(ValueError, match="inputs: expected 1 names"):
        cu.FRFBatch([1.0, 2.0], np.ones((1, 1, 1, 2)), inputs=("a", "b"))
    with pytest.raises(ValueError, match="unique"):
        cu.FRFBatch([1.0, 2.0], np.ones((2, 1, 1, 2)), plants=("a", "a"))


def test_selection_helpers():
    b = _batch()
    one = b[1]
    assert one.n_plants == 1 and one.plants == ("plant1",)
    np.testing.assert_array_equal(one.frf[0], b.frf[1])
    assert b["plant2"].plants == ("plant2",)
    assert b[0:2].n_plants == 2
    pzt = b.select(inputs=["pzt"])
    np.testing.assert_array_equal(pzt.frf[:, :, 0], b.frf[:, :, 1])
    assert pzt.inputs == ("pzt",)
    band = b.band(1000.0, 2000.0)
    assert band.omega.min() >= 1000.0 and band.omega.max() <= 2000.0
    np.testing.assert_array_equal(band.frf, b.frf[..., (b.omega >= 1000) & (b.omega <= 2000)])
    assert b.band(100 / (2 * np.pi), 1e4 / (2 * np.pi), hz=True).n_freq == b.n_freq
    with pytest.raises(ValueError, match="contains no measured frequency"):
        b.band(2.0e4, 3.0e4)
    with pytest.raises(ValueError, match="lo < hi"):
        b.band(2000.0, 1000.0)
    with pytest.raises(ValueError, match="unknown name"):
        b.select(inputs=["foo"])
    with pytest.raises(ValueError, match="out of range"):
        b[5]
    assert b.channel_index("y", "pzt") == (0, 1)


def test_frd_round_trip():
    b = _batch()
    frds = [b.to_frd(p) for p in range(b.n_plants)]
    assert isinstance(frds[0], control.FrequencyResponseData)
    np.testing.assert_array_equal(frds[2].frdata, b.frf[2])
    np.testing.assert_array_equal(frds[0].omega, b.omega)
    assert list(frds[0].input_labels) == ["vcm", "pzt"]
    back = cu.FRFBatch.from_frd(frds)
    assert back.equals(b)


def test_from_frd_mismatch():
    b = _batch()
    other = _batch(n_freq=40)
    with pytest.raises(ValueError, match="frds\\[1\\]"):
        cu.FRFBatch.from_frd([b.to_frd(0), other.to_frd(0)])
    with pytest.raises(ValueError, match="at least one"):
        cu.FRFBatch.from_frd([])
