"""Chunked per-plant work: serial, processes and Dask give identical fits."""

import concurrent.futures as cf
import pickle
import warnings

import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.app.executors import executor_from_config
from ctrl_uncertain.data.parallel import (
    default_chunk_size,
    map_plants,
    plant_ranges,
    run_chunk,
)
from ctrl_uncertain.data.store import FRFStore
from ctrl_uncertain.modal.fit import ModalFit

MODES = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)


@pytest.fixture(scope="module")
def batch():
    b, _ = cu.datasets.dual_stage_hdd(n_plants=3, n_freq=1500, seed=1)
    return b


@pytest.fixture(scope="module")
def serial(batch):
    return cu.fit_modal(batch, MODES, progress=False)


@pytest.fixture(scope="module")
def broken(batch):
    """Plant 1's VCM data in the coil band replaced by a flat line: its circle fit raises."""
    frf = np.array(batch.frf)
    hz = batch.freq_hz
    band = (hz >= 4050) & (hz <= 4900)
    frf[1, 0, 0, band] = frf[1, 0, 0, band][0]
    return cu.FRFBatch(batch.omega, frf, batch.inputs, batch.outputs, batch.plants)


def assert_identical(a, b):
    """Every parameter of every plant equal bit for bit."""
    assert a.plant_indices == b.plant_indices
    assert a.errors == b.errors
    assert len(a.models) == len(b.models)
    for ma, mb in zip(a.models, b.models, strict=True):
        assert ma.name == mb.name
        assert np.array_equal(ma.feedthrough, mb.feedthrough)
        assert [m.name for m in ma.modes] == [m.name for m in mb.modes]
        for x, y in zip(ma.modes, mb.modes, strict=True):
            assert np.array_equal([x.wn, x.zeta], [y.wn, y.zeta]), x.name
            assert np.array_equal(x.residues, y.residues), x.name
        assert len(ma.nuisance) == len(mb.nuisance)
        for x, y in zip(ma.nuisance, mb.nuisance, strict=True):
            assert np.array_equal([x.wn, x.zeta, *x.numerator], [y.wn, y.zeta, *y.numerator])
    names_a, table_a = a.parameters()
    names_b, table_b = b.parameters()
    assert names_a == names_b
    assert np.array_equal(table_a, table_b)


def test_chunking_does_not_change_the_serial_result(batch, serial):
    assert serial.plant_indices == (0, 1, 2) and serial.errors == {}
    # a plant's fit does not depend on the other plants of its chunk
    alone = cu.fit_modal(batch[1], MODES, progress=False)
    assert_identical(
        ModalFit(serial.models[1:2], serial.modes, True, True),
        ModalFit(alone.models, alone.modes, True, True),
    )


def test_process_pool_equals_serial(batch, serial, tmp_path):
    store = FRFStore.write(batch, tmp_path / "s", chunk_size=3)
    with cf.ProcessPoolExecutor(2) as pool:
        assert_identical(serial, cu.fit_modal(batch, MODES, progress=False, executor=pool))
        # workers read their own chunk of the store from disk
        assert_identical(serial, cu.fit_modal(store, MODES, progress=False, executor=pool))


@pytest.fixture(scope="module")
def dask_cluster():
    """A real two-process LocalCluster on loopback, shared by the Dask tests."""
    distributed = pytest.importorskip(
        "distributed", reason="dask.distributed not installed (pip install 'dask[distributed]')"
    )
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        yield cluster


def test_dask_local_cluster_equals_serial(batch, serial, tmp_path, dask_cluster):
    import distributed

    store = FRFStore.write(batch, tmp_path / "s", chunk_size=1)
    with distributed.Client(dask_cluster) as client:
        executor = client.get_executor()
        # one plant per task; workers read their own chunk of the store from disk
        assert_identical(serial, cu.fit_modal(store, MODES, progress=False, executor=executor))
        # in-memory batch: each task carries its one-chunk FRFBatch slice
        first = cu.fit_modal(batch[:2], MODES, progress=False, executor=executor, chunk_size=1)
        assert_identical(ModalFit(serial.models[:2], serial.modes, True, True), first)


def test_store_source_serial(batch, serial, tmp_path):
    folder = tmp_path / "drives"
    folder.mkdir()
    for p in range(batch.n_plants):
        batch[p].save(folder / f"{batch.plants[p]}.npz")
    assert_identical(serial, cu.fit_modal(FRFStore(folder), MODES, progress=False))


def test_errors_raise_names_the_plant(broken):
    with pytest.raises(ValueError, match=r"plant 1 \('drive1'\): ValueError: mode 'coil'") as info:
        cu.fit_modal(broken, MODES, progress=False, polish=False)
    assert isinstance(info.value.__cause__, ValueError)
    assert "no resonance inside the band" in str(info.value.__cause__)


def test_errors_collect(broken):
    serial = cu.fit_modal(broken, MODES, progress=False, polish=False, errors="collect")
    assert serial.plant_indices == (0, 2)
    assert list(serial.errors) == [1]
    assert "mode 'coil' (plant 'drive1')" in serial.errors[1]
    assert [m.name for m in serial.models] == ["drive0", "drive2"]
    names, table = serial.parameters()
    assert table.shape == (2, len(names))
    ch = cu.characterize(table)  # characterisation needs only the parameter table
    assert ch.deltas.shape[0] == 2
    with cf.ProcessPoolExecutor(2) as pool:
        parallel = cu.fit_modal(
            broken, MODES, progress=False, polish=False, errors="collect", executor=pool
        )
        assert_identical(serial, parallel)
        with pytest.raises(ValueError, match=r"plant 1 \('drive1'\)") as info:
            cu.fit_modal(broken[:2], MODES, progress=False, polish=False, executor=pool)
        assert "no resonance" in str(info.value.__cause__)


def test_diagnostics_false_keeps_parameters_drops_weight(batch, serial):
    light = cu.fit_modal(batch[:2], MODES, progress=False, diagnostics=False)
    assert np.array_equal(light.parameters()[1], serial.parameters()[1][:2])
    assert len(pickle.dumps(light.models[0])) < 0.05 * len(pickle.dumps(serial.models[0]))
    assert "arc_span_deg" in light.models[0].mode("coil").diagnostics["y/vcm"]


def test_fit_modal_validates(batch):
    with pytest.raises(ValueError, match="batch: expected an FRFBatch or an FRFStore"):
        cu.fit_modal(np.zeros(3), MODES)
    with pytest.raises(ValueError, match="errors: expected"):
        cu.fit_modal(batch, MODES, errors="ignore", progress=False)
    with pytest.raises(ValueError, match="executor: expected a concurrent.futures.Executor"):
        cu.fit_modal(batch, MODES, executor="processes", progress=False)
    with pytest.raises(ValueError, match="chunk_size"):
        cu.fit_modal(batch, MODES, chunk_size=0, progress=False)
    with pytest.raises(ValueError, match="diagnostics"):
        cu.fit_modal(batch, MODES, diagnostics="no", progress=False)


# ---------------------------------------------------------------------------- map_plants
def _peak(batch, p, scale=1.0):
    return scale * float(np.abs(batch.frf[p]).max())


def _warn_and_fail(batch, p):
    warnings.warn(f"looked at {batch.plants[p]}", UserWarning, stacklevel=1)
    if batch.plants[p] == "drive2":
        raise KeyError("bad drive")
    return p


class _ShuffledExecutor(cf.Executor):
    """Runs at submit time; the futures then complete in no particular order."""

    _max_workers = 4

    def submit(self, fn, /, *args, **kwargs):
        future = cf.Future()
        future.set_result(fn(*args, **kwargs))
        return future


def test_map_plants_order_and_args(batch):
    expected = tuple(3.0 * float(np.abs(batch.frf[p]).max()) for p in range(3))
    for executor in (None, _ShuffledExecutor()):
        for size in (1, 3):
            res = map_plants(
                _peak, batch, args=(3.0,), executor=executor, chunk_size=size, progress=False
            )
            assert res.indices == (0, 1, 2) and res.values == expected
            assert res.plants == batch.plants and res.errors == {}


def test_map_plants_warnings_and_collect(batch):
    for executor in (None, _ShuffledExecutor()):
        with pytest.warns(UserWarning) as record:
            res = map_plants(
                _warn_and_fail,
                batch,
                executor=executor,
                chunk_size=2,
                errors="collect",
                progress=False,
            )
        assert sorted(str(w.message) for w in record) == [f"looked at drive{k}" for k in range(3)]
        assert res.indices == (0, 1) and res.values == (0, 1)
        assert res.errors == {2: "KeyError: 'bad drive'"}


def test_run_chunk_reports_failures_by_global_index(batch):
    chunk = run_chunk(_warn_and_fail, batch[1:3], 1, (), "collect")
    assert chunk.indices == (1,) and chunk.values == (0,)
    (failure,) = chunk.failures
    assert (failure.index, failure.name) == (2, "drive2")
    assert "KeyError" in failure.traceback
    assert len(chunk.warnings) == 2
    stop = run_chunk(_warn_and_fail, batch, 0, (), "raise")
    assert stop.indices == (0, 1) and len(stop.failures) == 1  # stops at the first failure


def test_map_plants_validates(batch):
    with pytest.raises(ValueError, match="func: expected a callable"):
        map_plants(3, batch)
    with pytest.raises(ValueError, match="data: expected an FRFBatch or an FRFStore"):
        map_plants(_peak, [1, 2])
    with pytest.raises(ValueError, match="args: expected a tuple"):
        map_plants(_peak, batch, args=[1.0])


def test_plant_ranges_and_default_chunk_size(batch, tmp_path):
    assert default_chunk_size(10_000, 2) == 32
    assert default_chunk_size(10, 2) == 2
    assert default_chunk_size(1) == 1
    assert plant_ranges(batch, 2) == [(0, 2), (2, 3)]
    store = FRFStore.write(batch, tmp_path / "s", chunk_size=2)
    assert plant_ranges(store) == [(0, 2), (2, 3)]  # the stored chunks
    assert plant_ranges(store, 1) == [(0, 1), (1, 2), (2, 3)]


# ---------------------------------------------------------------------------- [compute]
def test_executor_from_config_serial_and_processes(batch):
    for table in (None, {}, {"mode": "serial"}):
        with executor_from_config(table) as ex:
            assert ex is None
    with executor_from_config({"mode": "processes", "workers": 2}) as ex:
        assert isinstance(ex, cf.ProcessPoolExecutor)
        res = map_plants(_peak, batch, executor=ex, progress=False)
        assert res.indices == (0, 1, 2)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"mode": "cluster"}, "compute.mode: expected one of"),
        ({"mode": "serial", "workers": 2}, "compute.workers: unknown key for mode 'serial'"),
        ({"mode": "processes", "workers": 0}, "compute.workers: expected a positive integer"),
        ({"mode": "processes", "workers": "2"}, "compute.workers: expected a positive integer"),
        ({"mode": "processes", "start_method": "x"}, "compute.start_method"),
        ({"mode": "processes", "scheduler": "local"}, "compute.scheduler: unknown key"),
        ({"mode": "dask", "scheduler": "127.0.0.1:8786"}, "compute.scheduler: expected 'local'"),
        ({"mode": "dask", "scheduler": 8786}, "compute.scheduler: expected 'local'"),
        ({"mode": "dask", "scheduler": "tcp://h:1", "workers": 2}, "compute.workers: only for"),
        ({"mode": "dask", "threads": 2}, "compute.threads: unknown key"),
        ([("mode", "serial")], "compute: expected a table"),
    ],
)
def test_executor_from_config_validates(table, message):
    with pytest.raises(ValueError, match=message), executor_from_config(table):
        pass


def test_executor_from_config_dask_address(batch, dask_cluster):
    table = {"mode": "dask", "scheduler": dask_cluster.scheduler_address}
    with executor_from_config(table) as ex:
        res = map_plants(_peak, batch, executor=ex, chunk_size=1, progress=False)
    assert res.values == tuple(float(np.abs(batch.frf[p]).max()) for p in range(3))


@pytest.mark.slow
def test_executor_from_config_dask_local(batch):
    pytest.importorskip("distributed", reason="dask.distributed not installed")
    with executor_from_config({"mode": "dask", "scheduler": "local", "workers": 2}) as ex:
        res = map_plants(_peak, batch, executor=ex, chunk_size=1, progress=False)
    assert res.values == tuple(float(np.abs(batch.frf[p]).max()) for p in range(3))


# ---------------------------------------------------------------------------- issue 16
def _maximum(chunk, p):
    return float(np.abs(chunk.frf[p]).max())


def _die_on_plant_2(chunk, p):
    import os

    if chunk.plants[p] == "drive2":
        os._exit(3)  # the worker process dies: the pool breaks
    return _maximum(chunk, p)


class _RefusingExecutor(cf.Executor):
    """submit raises for the task that starts at plant 1 (e.g. a shut-down client)."""

    def submit(self, fn, /, *args, **kwargs):
        if args[2] == 1:
            raise RuntimeError("cannot schedule new futures after shutdown")
        future = cf.Future()
        future.set_result(fn(*args, **kwargs))
        return future


class _FailingFutureExecutor(cf.Executor):
    """The future of the task that starts at plant 2 fails (e.g. a lost Dask worker)."""

    def submit(self, fn, /, *args, **kwargs):
        future = cf.Future()
        if args[2] == 2:
            future.set_exception(OSError("worker tcp://10.0.0.7:4711 lost"))
        else:
            future.set_result(fn(*args, **kwargs))
        return future


@pytest.mark.parametrize(
    ("executor", "lost", "match"),
    [
        (_RefusingExecutor(), [1], "RuntimeError: cannot schedule"),
        (_FailingFutureExecutor(), [2], "OSError: worker tcp://10.0.0.7:4711 lost"),
    ],
)
def test_executor_failures_are_collected(batch, executor, lost, match):
    """A raising submit or a failed future names the lost plants (item 17)."""
    res = map_plants(
        _maximum, batch, executor=executor, chunk_size=1, errors="collect", progress=False
    )
    assert sorted(res.errors) == lost and res.indices == tuple(sorted({0, 1, 2} - set(lost)))
    assert match in res.errors[lost[0]] and "was lost" in res.errors[lost[0]]
    with pytest.raises(ValueError, match=rf"plant {lost[0]} \('drive{lost[0]}'\): {match}"):
        map_plants(_maximum, batch, executor=executor, chunk_size=1, progress=False)


def test_broken_process_pool_is_collected(batch):
    """A worker that dies breaks the pool; its plants and the rest are reported lost."""
    import multiprocessing

    context = multiprocessing.get_context("fork")
    with cf.ProcessPoolExecutor(1, mp_context=context) as pool:
        res = map_plants(
            _die_on_plant_2, batch, executor=pool, chunk_size=1, errors="collect", progress=False
        )
    assert 2 in res.errors and "BrokenProcessPool" in res.errors[2]
    assert set(res.indices) | set(res.errors) == {0, 1, 2}
    with cf.ProcessPoolExecutor(1, mp_context=context) as pool:
        with pytest.raises(ValueError, match=r"plant \d \('drive\d'\): BrokenProcessPool"):
            map_plants(_die_on_plant_2, batch, executor=pool, chunk_size=1, progress=False)
