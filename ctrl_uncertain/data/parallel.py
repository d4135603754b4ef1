"""Per-plant work in chunks, serially, on local processes or on a Dask cluster.

:func:`map_plants` applies a function ``func(batch, p, *args)`` to every plant of
an :class:`~ctrl_uncertain.data.frf.FRFBatch` or an
:class:`~ctrl_uncertain.data.store.FRFStore`, through any
:class:`concurrent.futures.Executor`:

- ``executor=None``: in this process, one chunk after the other;
- a :class:`concurrent.futures.ProcessPoolExecutor`: on the local cores;
- ``client.get_executor()`` of a :class:`dask.distributed.Client`: on a cluster
  (``pip install "dask[distributed]"``).

How the work is cut and sent
----------------------------
The plants are cut into chunks of consecutive plants. Each task receives only its
chunk: a one-chunk :class:`FRFBatch` slice when the data are in memory, or, for
an :class:`FRFStore`, a :class:`~ctrl_uncertain.data.store.StoreSlice` (file names and
plant ranges, no data) from which the worker reads its plants itself. At most a
few tasks per worker are in flight at any time, so the memory held for pending
tasks stays bounded by a few chunks, whatever the batch size. The worker function
:func:`run_chunk` is a module-level function (picklable by reference); it limits
BLAS to one thread (:mod:`threadpoolctl`), since the per-plant problems are small
dense ones and the parallelism is across plants. Because BLAS limits and warning
capture are process-wide, chunks run one at a time within a process (a lock):
parallelism comes from processes, so thread pools and Dask workers with several
threads each gain nothing (use ``threads_per_worker=1``).

Results are put back in plant order. A plant's result depends only on its own
data, never on the chunk it was in, the worker or the order of completion, so
parallel results equal serial ones bit for bit (same library builds on every
worker assumed).

Errors
------
With ``errors="raise"`` the first failure found stops the run (pending tasks are
cancelled) and raises :class:`ValueError` naming the plant index and name,
chained to the original exception (whose remote traceback, if any, is attached
as its ``__cause__``). With ``errors="collect"`` every other plant completes and
:attr:`PlantResults.errors` maps plant index → ``"ExceptionType: message"``.
Failures of the executor itself — a ``submit`` that raises, a future that fails, a
worker that dies (``BrokenProcessPool``) — count as failures of every plant of the
task concerned, whose message says the task was lost: collected like any other.

Warnings raised while processing a plant are recorded in the worker and re-issued
in the calling process (with their original category, module and line), so they
are seen the same way serially and in parallel.

Configuration
-------------
:func:`ctrl_uncertain.app.executors.executor_from_config` turns the ``[compute]``
table of a run configuration into an executor (``serial``, ``processes``, ``dask``).

Dask workers and ``MALLOC_TRIM_THRESHOLD_``
-------------------------------------------
By default the Dask nanny starts workers with ``MALLOC_TRIM_THRESHOLD_=65536``.
Setting that variable also freezes glibc's mmap threshold, so every NumPy
temporary above 128 kB is a fresh ``mmap`` (about 27,000 page faults per plant
here): the per-plant CPU cost roughly doubles. The local cluster started by
:func:`~ctrl_uncertain.app.executors.executor_from_config` unsets it; for a cluster
of your own, start the workers with the Dask config
``distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_: null``
(and without the variable in their environment).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import math
import os
import pickle
import sys
import threading
import traceback
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from .frf import FRFBatch
from .store import FRFStore, StoreSlice

__all__ = [
    "PlantResults",
    "PlantFailure",
    "ChunkResult",
    "map_plants",
    "run_chunk",
    "plant_ranges",
    "default_chunk_size",
]

_ERRORS = ("raise", "collect")
_MAX_CHUNK = 32
# BLAS limits and warning capture are process-wide: one chunk at a time per process
_PROCESS_LOCK = threading.RLock()


@dataclass(frozen=True)
class PlantFailure:
    """A plant whose processing raised.

    Parameters
    ----------
    index : int
        Plant index in the whole batch or store.
    name : str
        Plant name.
    message : str
        ``"ExceptionType: message"``.
    traceback : str
        The formatted traceback, as seen in the worker.
    exception : BaseException or None
        The exception itself (None if it could not be pickled).
    """

    index: int
    name: str
    message: str
    traceback: str
    exception: BaseException | None = field(default=None, compare=False)


@dataclass(frozen=True)
class ChunkResult:
    """What a worker sends back for one chunk.

    Parameters
    ----------
    start : int
        Index of the chunk's first plant.
    indices : tuple of int
        Indices of the plants that succeeded.
    values : tuple
        Their results, in the same order.
    failures : tuple of PlantFailure
        The plants that raised.
    warnings : tuple of tuple
        ``(category, message, filename, lineno, module)`` of every warning issued.
    n_plants : int
        Plants in the chunk.
    """

    start: int
    indices: tuple[int, ...]
    values: tuple
    failures: tuple[PlantFailure, ...]
    warnings: tuple[tuple, ...]
    n_plants: int


@dataclass(frozen=True)
class PlantResults:
    """Results of :func:`map_plants`, in plant order.

    Parameters
    ----------
    indices : tuple of int
        Indices of the plants that succeeded, increasing.
    values : tuple
        ``func``'s result for each of them.
    errors : dict of int to str
        Failed plant index → ``"ExceptionType: message"`` (empty with
        ``errors="raise"``).
    plants : tuple of str
        Names of every plant of the input, failed or not.
    """

    indices: tuple[int, ...]
    values: tuple
    errors: dict[int, str]
    plants: tuple[str, ...]


def _module_of(filename: str) -> str:
    """Module name owning ``filename`` (so re-issued warnings match filters)."""
    for name, module in list(sys.modules.items()):
        if getattr(module, "__file__", None) == filename:
            return name
    return os.path.splitext(os.path.basename(filename))[0]


def _picklable(exc: BaseException) -> BaseException | None:
    try:
        pickle.loads(pickle.dumps(exc))
    except (pickle.PicklingError, TypeError, AttributeError, ValueError, RecursionError):
        return None
    return exc


def run_chunk(
    func: Callable[..., Any],
    source: FRFBatch | StoreSlice,
    start: int,
    args: tuple = (),
    errors: str = "raise",
) -> ChunkResult:
    """Worker: apply ``func`` to every plant of one chunk (BLAS limited to 1 thread).

    Parameters
    ----------
    func : callable
        ``func(batch, p, *args)`` for the chunk's batch and local plant index ``p``;
        must be picklable (module-level, or a :func:`functools.partial` of one).
    source : FRFBatch or StoreSlice
        The chunk's data, or a reference the worker reads from disk.
    start : int
        Index of the chunk's first plant in the whole batch.
    args : tuple, optional
        Extra positional arguments of ``func``.
    errors : {"raise", "collect"}, optional
        ``"raise"`` stops at the chunk's first failing plant.

    Returns
    -------
    ChunkResult
        Results, failures and recorded warnings. If the chunk cannot be read
        from disk, every plant of it fails with that error.

    Notes
    -----
    Holds a process-wide lock while it runs: BLAS thread limits and warning
    capture are process state, so two chunks never run at once in one process.
    """
    with _PROCESS_LOCK, threadpool_limits(limits=1, user_api="blas"):
        try:
            batch = source if isinstance(source, FRFBatch) else source.load()
        except Exception as exc:  # unreadable file: every plant of the chunk fails
            return _unreadable(source, start, exc, errors)
        indices, values, failures = [], [], []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for p in range(batch.n_plants):
                try:
                    value = func(batch, p, *args)
                except Exception as exc:  # reported per plant, by index and name
                    failures.append(_failure(start + p, batch.plants[p], exc))
                    if errors == "raise":
                        break
                    continue
                indices.append(start + p)
                values.append(value)
    recorded = tuple(
        (w.category, str(w.message), w.filename, w.lineno, _module_of(w.filename)) for w in caught
    )
    return ChunkResult(
        start, tuple(indices), tuple(values), tuple(failures), recorded, batch.n_plants
    )


def _failure(index: int, name: str, exc: Exception) -> PlantFailure:
    return PlantFailure(
        index,
        name,
        f"{type(exc).__name__}: {exc}",
        "".join(traceback.format_exception(type(exc), exc, exc.__traceback__)),
        _picklable(exc),
    )


def _unreadable(source: StoreSlice, start: int, exc: Exception, errors: str) -> ChunkResult:
    names = source.plants if errors == "collect" else source.plants[:1]
    failures = tuple(_failure(start + k, name, exc) for k, name in enumerate(names))
    return ChunkResult(start, (), (), failures, (), len(source.plants))


class _RemoteTraceback(Exception):
    def __init__(self, tb: str) -> None:
        super().__init__(tb)
        self.tb = tb

    def __str__(self) -> str:
        return f'\n"""\n{self.tb}"""'


def _raise_failure(failure: PlantFailure) -> None:
    exc = failure.exception
    if exc is None:
        exc = RuntimeError(failure.message)
        exc.__cause__ = _RemoteTraceback(failure.traceback)
    elif exc.__traceback__ is None and exc.__cause__ is None:
        exc.__cause__ = _RemoteTraceback(failure.traceback)
    raise ValueError(f"plant {failure.index} ({failure.name!r}): {failure.message}") from exc


def _n_workers(executor: cf.Executor | None) -> int:
    """Best guess of the number of parallel workers behind ``executor``."""
    if executor is None:
        return 1
    n = getattr(executor, "_max_workers", None)
    if isinstance(n, int) and n > 0:
        return n
    client = getattr(executor, "_client", None)  # dask.distributed.cfexecutor.ClientExecutor
    if client is not None:
        with contextlib.suppress(Exception):  # any failure: fall back to the CPU count
            total = sum(client.nthreads().values())
            if total > 0:
                return total
    return os.cpu_count() or 1


def default_chunk_size(n_plants: int, n_workers: int = 1) -> int:
    """Plants per task: about four tasks per worker, at most 32 plants.

    Parameters
    ----------
    n_plants : int
        Plants to process.
    n_workers : int, optional
        Parallel workers.

    Returns
    -------
    int
        ``clip(ceil(n_plants / (4 n_workers)), 1, 32)``: enough tasks to balance
        the load, small enough to bound a task's memory and update the progress
        bar often.
    """
    return max(1, min(_MAX_CHUNK, math.ceil(n_plants / (4 * max(1, n_workers)))))


def plant_ranges(
    data: FRFBatch | FRFStore, chunk_size: int | None = None, n_workers: int = 1
) -> list[tuple[int, int]]:
    """``(start, stop)`` plant ranges of the chunks :func:`map_plants` sends.

    Parameters
    ----------
    data : FRFBatch or FRFStore
        The plants.
    chunk_size : int, optional
        Plants per chunk. Default: the stored chunks of a store written by
        :meth:`FRFStore.write`, else :func:`default_chunk_size`.
    n_workers : int, optional
        Workers, for the default chunk size.

    Returns
    -------
    list of (int, int)
        Consecutive ranges covering every plant.

    Raises
    ------
    ValueError
        If ``chunk_size`` is not a positive integer or ``data`` has the wrong type.
    """
    if isinstance(data, FRFStore):
        if chunk_size is None and data.chunked:
            return data.ranges(None)
        n = data.n_plants
    elif isinstance(data, FRFBatch):
        n = data.n_plants
    else:
        raise ValueError(f"data: expected an FRFBatch or an FRFStore, got {type(data).__name__}")
    if chunk_size is None:
        chunk_size = default_chunk_size(n, n_workers)
    if (
        isinstance(chunk_size, bool)
        or not isinstance(chunk_size, (int, np.integer))
        or chunk_size < 1
    ):
        raise ValueError(f"chunk_size: expected a positive integer, got {chunk_size!r}")
    chunk_size = int(chunk_size)
    return [(s, min(s + chunk_size, n)) for s in range(0, n, chunk_size)]


def _reissue(recorded: Sequence[tuple]) -> None:
    for category, message, filename, lineno, module in recorded:
        warnings.warn_explicit(message, category, filename, lineno, module=module)


def map_plants(
    func: Callable[..., Any],
    data: FRFBatch | FRFStore,
    *,
    args: tuple = (),
    executor: cf.Executor | None = None,
    chunk_size: int | None = None,
    errors: str = "raise",
    progress: bool = True,
    desc: str = "plants",
) -> PlantResults:
    """Apply ``func`` to every plant, in chunks, through an executor.

    Parameters
    ----------
    func : callable
        ``func(batch, p, *args) -> value``: ``batch`` is a chunk (an
        :class:`FRFBatch`), ``p`` the plant's index inside it. It must be
        picklable for a process or Dask executor (a module-level function or a
        :func:`functools.partial` of one) and must use only plant ``p`` of the
        chunk, so that results do not depend on the chunking.
    data : FRFBatch or FRFStore
        The plants. With a store, workers read their own chunk from disk.
    args : tuple, optional
        Extra positional arguments of ``func`` (sent with every task).
    executor : concurrent.futures.Executor, optional
        ``None`` runs in this process; otherwise e.g. a
        :class:`~concurrent.futures.ProcessPoolExecutor` or a Dask client's
        ``get_executor()``. The executor is not shut down.
    chunk_size : int, optional
        Plants per task; default see :func:`plant_ranges`.
    errors : {"raise", "collect"}, optional
        ``"raise"``: the first failure found raises :class:`ValueError` naming the
        plant (index and name), chained to the original error. ``"collect"``:
        the other plants complete; failures are listed in
        :attr:`PlantResults.errors`.
    progress : bool, optional
        Progress bar (:mod:`tqdm`) over plants, advanced as chunks complete.
    desc : str, optional
        Label of the progress bar.

    Returns
    -------
    PlantResults
        Values of the successful plants in plant order, their indices, and the
        failures.

    Raises
    ------
    ValueError
        If an argument is invalid, or (``errors="raise"``) a plant fails.

    Examples
    --------
    >>> import numpy as np
    >>> import ctrl_uncertain as cu
    >>> from ctrl_uncertain.data.parallel import map_plants
    >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=5, n_freq=50)
    >>> peak = lambda chunk, p: float(np.abs(chunk.frf[p]).max())  # serial: needn't pickle
    >>> res = map_plants(peak, batch, chunk_size=2, progress=False)
    >>> res.indices, len(res.values)
    ((0, 1, 2, 3, 4), 5)
    """
    if not callable(func):
        raise ValueError(f"func: expected a callable, got {type(func).__name__}")
    if errors not in _ERRORS:
        raise ValueError(f"errors: expected 'raise' or 'collect', got {errors!r}")
    if executor is not None and not isinstance(executor, cf.Executor):
        raise ValueError(
            f"executor: expected a concurrent.futures.Executor or None, "
            f"got {type(executor).__name__}"
        )
    if not isinstance(args, tuple):
        raise ValueError(f"args: expected a tuple, got {type(args).__name__}")
    n_workers = _n_workers(executor)
    ranges = plant_ranges(data, chunk_size, n_workers)
    plants = tuple(data.plants)

    def task(start: int, stop: int):
        if isinstance(data, FRFStore):
            return data.slice(start, stop)
        return data[start:stop]

    results: list[ChunkResult] = []
    failures: list[PlantFailure] = []
    bar = tqdm(total=len(plants), desc=desc, disable=not progress, unit="plant")
    chunks = _chunk_results(func, task, ranges, args, errors, executor, n_workers, plants)
    try:
        for chunk in chunks:
            _reissue(chunk.warnings)
            results.append(chunk)
            failures.extend(chunk.failures)
            if failures and errors == "raise":
                _raise_failure(min(failures, key=lambda f: f.index))
            bar.update(chunk.n_plants)
    finally:
        chunks.close()  # cancels the tasks still pending after a failure
        bar.close()
    results.sort(key=lambda r: r.start)
    return PlantResults(
        tuple(i for r in results for i in r.indices),
        tuple(v for r in results for v in r.values),
        {f.index: f.message for f in sorted(failures, key=lambda f: f.index)},
        plants,
    )


def _lost(plants: tuple[str, ...], start: int, stop: int, exc: Exception) -> ChunkResult:
    """Every plant of a task the executor lost (a dead worker, a failed future or submit)."""
    where = f"the task of plants {start}..{stop - 1} was lost"
    failures = []
    for k in range(start, stop):
        failure = _failure(k, plants[k], exc)
        failures.append(
            PlantFailure(
                k, plants[k], f"{failure.message} ({where})", failure.traceback, failure.exception
            )
        )
    return ChunkResult(start, (), (), tuple(failures), (), stop - start)


def _chunk_results(
    func, task, ranges, args, errors, executor, n_workers, plants
) -> Iterator[ChunkResult]:
    """Chunk results as they complete, with a bounded number of tasks in flight.

    A task the executor cannot run (``submit`` raises, the future fails, e.g.
    ``BrokenProcessPool`` after a worker died) yields a result in which each of its
    plants failed with that error, so ``errors="collect"`` reports exactly which
    plants were lost and ``errors="raise"`` names them.
    """
    if executor is None:
        for start, stop in ranges:
            yield run_chunk(func, task(start, stop), start, args, errors)
        return
    window = max(2, 2 * n_workers)
    todo = iter(ranges)
    pending: dict[cf.Future, tuple[int, int]] = {}
    try:
        while True:
            while len(pending) < window:
                nxt = next(todo, None)
                if nxt is None:
                    break
                start, stop = nxt
                try:
                    chunk = task(start, stop)
                    future = executor.submit(run_chunk, func, chunk, start, args, errors)
                except Exception as exc:  # broken or shut-down executor: the task is lost
                    yield _lost(plants, start, stop, exc)
                    continue
                pending[future] = (start, stop)
            if not pending:
                return
            done, _ = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for future in done:
                start, stop = pending.pop(future)
                try:
                    result = future.result()
                except Exception as exc:  # the worker died or the future failed
                    result = _lost(plants, start, stop, exc)
                yield result
    finally:
        for future in pending:
            future.cancel()
