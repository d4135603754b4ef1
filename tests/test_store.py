"""FRFStore: folders of files, chunked stores, atomic writes, bounded memory."""

import json
import pickle
import tracemalloc

import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.data import store as store_mod
from ctrl_uncertain.data.parallel import map_plants
from ctrl_uncertain.data.store import MANIFEST_NAME, FRFStore


@pytest.fixture(scope="module")
def batch():
    b, _ = cu.datasets.dual_stage_hdd(n_plants=10, n_freq=200, seed=3)
    return b


def _renamed(batch, prefix, start=0):
    names = [f"{prefix}{k:05d}" for k in range(start, start + batch.n_plants)]
    return cu.FRFBatch(batch.omega, batch.frf, batch.inputs, batch.outputs, names)


def _generate(n_chunks, per_chunk, n_freq=200):
    for k in range(n_chunks):
        b, _ = cu.datasets.dual_stage_hdd(n_plants=per_chunk, n_freq=n_freq, seed=k)
        yield _renamed(b, "d", k * per_chunk)


def test_chunked_round_trip(tmp_path, batch):
    store = FRFStore.write(batch, tmp_path / "s", chunk_size=4)
    assert store.chunked and len(store) == 10 and store.n_chunks == 3
    assert store.chunk_bounds == ((0, 4), (4, 8), (8, 10))
    assert store.plants == batch.plants
    assert np.array_equal(store.omega, batch.omega)  # exact through the JSON manifest
    assert (store.inputs, store.outputs) == (batch.inputs, batch.outputs)
    assert store.to_batch().equals(batch)
    assert store.load_chunk(1).equals(batch[4:8])
    assert store.load_chunk(-1).equals(batch[8:])
    assert [c.n_plants for c in store.chunks()] == [4, 4, 2]
    assert [c.n_plants for c in store.chunks(3)] == [3, 3, 3, 1]
    assert cu.FRFBatch.load(tmp_path / "s" / "chunk-000002.npz").equals(batch[8:])
    # reopening reads the manifest only
    again = FRFStore(tmp_path / "s")
    assert again.plants == store.plants and again.chunk_bounds == store.chunk_bounds
    # no temporary folder left beside the store
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]


def test_indexing(tmp_path, batch):
    store = FRFStore.write(batch, tmp_path / "s", chunk_size=3)
    assert store[5].equals(batch[5])
    assert store[-1].equals(batch[9])
    assert store[batch.plants[7]].equals(batch[7])
    assert store[2:7].equals(batch[2:7])  # spans three chunk files
    assert store[[0, 2, 3, 9]].equals(batch[[0, 2, 3, 9]])
    assert store.plant_index(batch.plants[4]) == 4
    with pytest.raises(ValueError, match="plant: unknown name"):
        store["nope"]
    with pytest.raises(ValueError, match="plant: index 10 out of range"):
        store[10]
    with pytest.raises(ValueError, match="k: chunk 4 out of range"):
        store.load_chunk(4)
    with pytest.raises(ValueError, match="start, stop"):
        store.slice(3, 3)


def test_write_rechunks_a_generator(tmp_path):
    store = FRFStore.write(_generate(4, 3), tmp_path / "s", chunk_size=5)
    assert store.chunk_bounds == ((0, 5), (5, 10), (10, 12))
    whole = cu.FRFBatch(
        store.omega,
        np.concatenate([b.frf for b in _generate(4, 3)]),
        store.inputs,
        store.outputs,
        [f"d{k:05d}" for k in range(12)],
    )
    assert store.to_batch().equals(whole)
    manifest = json.loads((tmp_path / "s" / MANIFEST_NAME).read_text())
    assert manifest["format"] == "ctrl_uncertain.FRFStore/1"
    assert manifest["chunk_size"] == 5


def test_write_without_chunk_size_keeps_batches(tmp_path):
    store = FRFStore.write(_generate(3, 2), tmp_path / "s")
    assert store.chunk_bounds == ((0, 2), (2, 4), (4, 6))


def test_write_is_atomic(tmp_path):
    def broken():
        yield from _generate(2, 3)
        raise RuntimeError("generator died")

    with pytest.raises(RuntimeError, match="generator died"):
        FRFStore.write(broken(), tmp_path / "s", chunk_size=2)
    assert list(tmp_path.iterdir()) == []  # neither the store nor a temp folder


def test_write_refuses_and_overwrites(tmp_path, batch):
    FRFStore.write(batch[:4], tmp_path / "s")
    with pytest.raises(ValueError, match="path: .* exists; pass overwrite=True"):
        FRFStore.write(batch, tmp_path / "s")
    store = FRFStore.write(batch, tmp_path / "s", chunk_size=5, overwrite=True)
    assert len(FRFStore(tmp_path / "s")) == 10 and store.n_chunks == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]
    (tmp_path / "empty").mkdir()
    assert len(FRFStore.write(batch, tmp_path / "empty")) == 10


def test_write_validates(tmp_path, batch):
    with pytest.raises(ValueError, match="chunk_size"):
        FRFStore.write(batch, tmp_path / "a", chunk_size=0)
    with pytest.raises(ValueError, match="plant name .* repeated"):
        FRFStore.write([batch, batch], tmp_path / "b")
    other = batch.band(200.0, 10_000.0, hz=True)
    with pytest.raises(ValueError, match=r"batches\[1\]: frequency grid"):
        FRFStore.write([batch[:2], _renamed(other, "x")], tmp_path / "c")
    with pytest.raises(ValueError, match="batches: no plant"):
        FRFStore.write([], tmp_path / "d")
    with pytest.raises(ValueError, match=r"batches\[0\]: expected an FRFBatch"):
        FRFStore.write([np.zeros(3)], tmp_path / "e")
    with pytest.raises(ValueError, match="parent folder"):
        FRFStore.write(batch, tmp_path / "no" / "such")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_folder_of_files(tmp_path, batch):
    folder = tmp_path / "drives"
    folder.mkdir()
    batch[0:2].save(folder / "a.npz")  # a few plants in one file
    batch[2].save(folder / "b.mat")
    batch[3].save(folder / "c.csv")
    for k in range(4, 10):  # one drive per file
        batch[k].save(folder / f"d{k:02d}.npz")
    (folder / "notes.txt").write_text("ignored")
    store = FRFStore(folder)
    assert not store.chunked and len(store) == 10 and store.n_chunks == 9
    assert store.plants == batch.plants
    assert store.to_batch().equals(batch)
    assert store.load_chunk(1).equals(batch[2])
    assert [c.n_plants for c in store.chunks(4)] == [4, 4, 2]
    assert store[1:4].equals(batch[1:4])


def test_folder_errors(tmp_path, batch):
    with pytest.raises(ValueError, match="path: no such folder"):
        FRFStore(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no frfstore.json and no FRF file"):
        FRFStore(tmp_path / "empty")
    dup = tmp_path / "dup"
    dup.mkdir()
    batch[0].save(dup / "a.npz")
    batch[0].save(dup / "b.npz")
    with pytest.raises(ValueError, match=r"b.npz: plant .* already in a.npz"):
        FRFStore(dup)
    grid = tmp_path / "grid"
    grid.mkdir()
    batch[0].save(grid / "a.npz")
    batch[1].band(200.0, 10_000.0, hz=True).save(grid / "b.npz")
    with pytest.raises(ValueError, match="b.npz: frequency grid differs"):
        FRFStore(grid)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / MANIFEST_NAME).write_text("{not json")
    with pytest.raises(ValueError, match="corrupt manifest"):
        FRFStore(bad)


def test_changed_files_are_detected(tmp_path, batch):
    folder = tmp_path / "drives"
    folder.mkdir()
    batch[0].save(folder / "a.npz")
    batch[1].save(folder / "b.npz")
    store = FRFStore(folder)
    batch[5].save(folder / "b.npz")
    with pytest.raises(ValueError, match="files changed on disk"):
        store[1]


def test_slice_is_a_small_picklable_reference(tmp_path, batch):
    store = FRFStore.write(batch, tmp_path / "s", chunk_size=4)
    ref = store.slice(3, 9)
    blob = pickle.dumps(ref)
    assert len(blob) < 1000  # paths and names, no data
    assert pickle.loads(blob).load().equals(batch[3:9])


def test_chunks_bound_memory(tmp_path, monkeypatch):
    """400 plants x 2 channels x 2000 frequencies (25.6 MB): chunks of 10 never hold it all."""
    store = FRFStore.write(_generate(20, 20, n_freq=2000), tmp_path / "s", chunk_size=10)
    total = 400 * 2 * 2000 * 16
    loaded = []
    read = store_mod._read

    def counting(path):
        batch = read(path)
        loaded.append(batch.n_plants)
        return batch

    monkeypatch.setattr(store_mod, "_read", counting)
    tracemalloc.start()
    try:
        sums = [float(np.abs(c.frf).sum()) for c in store.chunks()]
        _, peak_iter = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        res = map_plants(lambda b, p: float(np.abs(b.frf[p]).sum()), store, progress=False)
        _, peak_map = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(sums) == 40 and len(res.values) == 400
    assert max(loaded) == 10  # never more than one chunk file's plants per read
    # a chunk is 0.64 MB; the peak is a few chunks (file buffer, copies), not the store
    assert peak_iter < 0.25 * total, peak_iter
    assert peak_map < 0.25 * total, peak_map


def test_unreadable_chunk_fails_its_plants(tmp_path, batch):
    folder = tmp_path / "drives"
    folder.mkdir()
    batch[0].save(folder / "a.npz")
    batch[1:3].save(folder / "b.npz")
    batch[3].save(folder / "c.npz")
    store = FRFStore(folder)
    (folder / "b.npz").write_bytes(b"garbage")  # damaged after the store was opened

    def peak(b, p):
        return float(np.abs(b.frf[p]).max())

    res = map_plants(peak, store, chunk_size=1, errors="collect", progress=False)
    assert res.indices == (0, 3)
    assert sorted(res.errors) == [1, 2]
    assert res.errors[1].startswith("ValueError: b.npz")
    with pytest.raises(ValueError, match=r"plant 1 \('drive1'\): ValueError: b.npz"):
        map_plants(peak, store, progress=False)


def test_write_refuses_a_file(tmp_path, batch):
    (tmp_path / "f").write_text("x")
    with pytest.raises(ValueError, match="exists and is not a folder"):
        FRFStore.write(batch, tmp_path / "f", overwrite=True)


def test_measurement_is_kept(tmp_path, batch):
    from ctrl_uncertain.data.measurement import Measurement

    m = Measurement(sample_time=np.pi / 1.26e5, delay=1e-6)
    sampled = cu.FRFBatch(
        batch.omega, batch.frf, batch.inputs, batch.outputs, batch.plants, measurement=m
    )
    store = FRFStore.write(sampled, tmp_path / "s", chunk_size=4)
    assert FRFStore(tmp_path / "s").measurement == m
    assert store[2:7].equals(sampled[2:7]) and store[5].measurement == m
    folder = tmp_path / "drives"
    folder.mkdir()
    sampled[:3].save(folder / "a.npz")
    sampled[3:].save(folder / "b.csv")
    assert FRFStore(folder).measurement == m
    assert FRFStore(folder).to_batch().equals(sampled)
    batch[:1].save(folder / "c.npz")  # continuous: does not match
    with pytest.raises(ValueError, match="c.npz: measurement None differs"):
        FRFStore(folder)
    with pytest.raises(ValueError, match=r"batches\[1\]: measurement settings differ"):
        FRFStore.write([sampled[:2], batch[2:]], tmp_path / "t")
    assert FRFStore.write(batch, tmp_path / "u").measurement is None


# ---------------------------------------------------------------------------- issue 16
def _tamper(folder, **changes):
    doc = json.loads((folder / MANIFEST_NAME).read_text(encoding="utf-8"))
    for key, change in changes.items():
        doc[key] = change(doc[key])
    (folder / MANIFEST_NAME).write_text(json.dumps(doc), encoding="utf-8")


@pytest.mark.parametrize(
    ("key", "change", "match"),
    [
        ("omega", lambda w: [2 * v for v in w], "omega differs from that of chunk chunk-000000"),
        ("inputs", lambda v: ["pzt", "vcm"], r"channels .* differ from chunk chunk-000000"),
        ("plants", lambda v: v[1:] + v[:1], r"plants 0:4 differ from those of chunk chunk-000000"),
        ("plants", lambda v: "abc", "plants is not a list of strings"),
        ("omega", lambda v: {"a": 1}, "omega is not a list of numbers"),
        ("chunks", lambda v: [{**v[0], "file": "../outside.npz"}, *v[1:]], "not a file name"),
        ("chunks", lambda v: [{**v[0], "file": "/etc/passwd"}, *v[1:]], "not a file name"),
        ("chunks", lambda v: 5, "chunks is not a list"),
        ("chunks", lambda v: [{**v[0], "start": 0.5}, *v[1:]], "must be integers"),
    ],
)
def test_manifest_is_cross_checked_and_confined(tmp_path, batch, key, change, match):
    """A manifest that disagrees with the chunks, or points outside, is refused (item 11)."""
    FRFStore.write(batch, tmp_path / "s", chunk_size=4)
    _tamper(tmp_path / "s", **{key: change})
    with pytest.raises(ValueError, match=match):
        FRFStore(tmp_path / "s")


def test_chunk_symlink_outside_the_store_is_refused(tmp_path, batch):
    FRFStore.write(batch, tmp_path / "s", chunk_size=5)
    outside = tmp_path / "elsewhere.npz"
    (tmp_path / "s" / "chunk-000001.npz").rename(outside)
    (tmp_path / "s" / "chunk-000001.npz").symlink_to(outside)
    with pytest.raises(ValueError, match="chunk-000001.npz' points outside the store folder"):
        FRFStore(tmp_path / "s")


def test_stray_file_in_a_folder_is_named(tmp_path, batch):
    """A stray file that is not an FRF batch: one line naming it (item 12, FRFStore)."""
    folder = tmp_path / "drives"
    folder.mkdir()
    batch[0].save(folder / "a.npz")
    np.save(folder / "b.npy", np.zeros(3))
    (folder / "b.npy").rename(folder / "b.npz")
    with pytest.raises(ValueError, match=r"b.npz: is a single NumPy array"):
        FRFStore(folder)
    (folder / "b.npz").unlink()
    (folder / "c.mat").write_bytes(b"MATLAB 5.0 MAT-file" + b"\x00" * 10)
    with pytest.raises(ValueError, match=r"c.mat: corrupt or unreadable mat file"):
        FRFStore(folder)


def test_overwrite_replaces_only_a_store(tmp_path, batch):
    """overwrite=True never replaces a folder that is not a store (item 1, FRFStore)."""
    user = tmp_path / "results"
    user.mkdir()
    (user / "thesis.tex").write_text("years of work")
    with pytest.raises(ValueError, match=r"results'.*'thesis.tex' and no valid frfstore.json"):
        FRFStore.write(batch, user, overwrite=True)
    assert (user / "thesis.tex").read_text() == "years of work"
    FRFStore.write(batch, tmp_path / "s", chunk_size=5)
    (tmp_path / "s" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match=r"'notes.txt', which no run of ctrl_uncertain wrote"):
        FRFStore.write(batch, tmp_path / "s", chunk_size=2, overwrite=True)
    assert FRFStore(tmp_path / "s").n_chunks == 2
    (tmp_path / "s" / "notes.txt").unlink()
    assert FRFStore.write(batch, tmp_path / "s", chunk_size=2, overwrite=True).n_chunks == 5


def test_store_folder_follows_the_umask(tmp_path, batch):
    """The store folder was left 0700 by mkdtemp (item 21)."""
    import os

    old = os.umask(0o022)
    try:
        FRFStore.write(batch, tmp_path / "s", chunk_size=5)
    finally:
        os.umask(old)
    paths = [tmp_path / "s", *(tmp_path / "s").iterdir()]
    modes = {p.name: p.stat().st_mode & 0o777 for p in paths}
    assert modes == {
        "s": 0o755,
        "chunk-000000.npz": 0o644,
        "chunk-000001.npz": 0o644,
        MANIFEST_NAME: 0o644,
    }
