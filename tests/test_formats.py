import os

import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.atomic import atomic_write


@pytest.fixture
def batch():
    b, _ = cu.datasets.dual_stage_hdd(n_plants=3, n_freq=200, seed=3)
    return b


@pytest.mark.parametrize("suffix", [".npz", ".mat", ".csv"])
def test_round_trip_exact(batch, tmp_path, suffix):
    path = tmp_path / f"batch{suffix}"
    batch.save(path)
    back = cu.FRFBatch.load(path)
    assert back.equals(batch)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temp file left


def test_round_trip_uff(batch, tmp_path):
    pytest.importorskip("pyuff")
    path = tmp_path / "batch.uff"
    batch.save(path)
    back = cu.FRFBatch.load(path)
    np.testing.assert_array_equal(back.frf, batch.frf)
    np.testing.assert_allclose(back.omega, batch.omega, rtol=4e-16, atol=0)
    assert (back.plants, back.outputs, back.inputs) == (batch.plants, batch.outputs, batch.inputs)


def test_single_io_mat_shape(tmp_path):
    b = cu.FRFBatch([1.0, 2.0, 3.0], np.ones((1, 1, 1, 3)) * (1 + 2j))
    b.save(tmp_path / "one.mat")
    assert cu.FRFBatch.load(tmp_path / "one.mat").equals(b)


def test_csv_hz_header(tmp_path):
    path = tmp_path / "hz.csv"
    path.write_text("frequency [Hz],a|y|u|re,a|y|u|im\n1,1.5,-2\n2,3,4\n")
    b = cu.FRFBatch.load(path)
    np.testing.assert_allclose(b.omega, 2 * np.pi * np.array([1.0, 2.0]))
    np.testing.assert_array_equal(b.frf[0, 0, 0], [1.5 - 2j, 3 + 4j])


@pytest.mark.parametrize(
    ("content", "match"),
    [
        ("time [s],a|y|u|re,a|y|u|im\n1,1,2\n", "first CSV column"),
        ("omega [rad/s],a|y|u|re\n1,1\n", "lacks some re/im"),
        ("omega [rad/s],a|y|u|re,a|y|u|im\n1,x,2\n", "non-numeric"),
        ("omega [rad/s],a|y|re,a|y|im\n1,1,2\n", "PLANT|OUTPUT|INPUT"),
        ("omega [rad/s],a|y|u|re,a|y|u|im\n", "at least one data row"),
        ("omega [rad/s],a|y|u|re,a|y|u|im\n2,1,2\n1,1,2\n", "strictly increasing"),
    ],
)
def test_bad_csv(tmp_path, content, match):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(ValueError, match=match):
        cu.FRFBatch.load(path)


def test_corrupt_files(tmp_path, batch):
    for suffix in (".npz", ".mat"):
        path = tmp_path / f"bad{suffix}"
        path.write_bytes(b"not a real file at all" * 10)
        with pytest.raises(ValueError, match="corrupt|unreadable|bad"):
            cu.FRFBatch.load(path)
    # a valid npz that is not an FRF batch
    path = tmp_path / "other.npz"
    np.savez(path, x=np.arange(3))
    with pytest.raises(ValueError, match="missing field"):
        cu.FRFBatch.load(path)
    with pytest.raises(ValueError, match="no such file"):
        cu.FRFBatch.load(tmp_path / "absent.npz")
    with pytest.raises(ValueError, match="suffix"):
        batch.save(tmp_path / "batch.xyz")


def test_mislabelled_npz(tmp_path, batch):
    path = tmp_path / "tagged.npz"
    np.savez(path, format=np.array("something/else"), omega=batch.omega)
    with pytest.raises(ValueError, match="format tag"):
        cu.FRFBatch.load(path)


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "x.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError), atomic_write(target) as (handle, _):
        handle.write(b"half")
        raise RuntimeError("crash")
    assert target.read_bytes() == b"old"
    assert sorted(os.listdir(tmp_path)) == ["x.bin"]


def test_csv_rejects_bad_names(tmp_path):
    b = cu.FRFBatch([1.0, 2.0], np.ones((1, 1, 1, 2)), plants=("a|b",))
    with pytest.raises(ValueError, match="cannot be written to CSV"):
        b.save(tmp_path / "x.csv")
    assert not list(tmp_path.iterdir())
