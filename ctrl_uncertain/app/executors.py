"""Executors for :func:`ctrl_uncertain.data.parallel.map_plants` from a run configuration.

The ``[compute]`` table of a run configuration (serial, local processes, Dask) as a
:class:`concurrent.futures.Executor`; re-exported as
:func:`ctrl_uncertain.executor_from_config`.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os
from collections.abc import Iterator

__all__ = ["executor_from_config"]

# ---------------------------------------------------------------------------- configuration
#: Dask config key of the environment variable the nanny sets in workers by default
_TRIM_KEY = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"
_MODES = {
    "serial": {"mode"},
    "processes": {"mode", "workers", "start_method"},
    "dask": {"mode", "scheduler", "workers"},
}


def _connect(client_class, scheduler: str):
    """A client of an existing Dask scheduler, or a ValueError that says which address."""
    try:
        return client_class(scheduler)
    except (OSError, TimeoutError) as exc:  # distributed: OSError("Timed out trying ...")
        raise ValueError(
            f"compute.scheduler: cannot reach the Dask scheduler at {scheduler!r} ({exc}); "
            "start it (dask scheduler), or use scheduler = 'local' for a cluster on this machine"
        ) from exc


def _positive_int(table: dict, key: str, default: int) -> int:
    value = table.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"compute.{key}: expected a positive integer, got {value!r}")
    return value


@contextlib.contextmanager
def executor_from_config(table: dict | None) -> Iterator[cf.Executor | None]:
    """The executor described by a run configuration's ``[compute]`` table.

    Parameters
    ----------
    table : dict or None
        One of (``None`` or ``{}`` mean serial)::

            {mode = "serial"}
            {mode = "processes", workers = 2}          # workers: default all cores;
                                                       # start_method: "fork", "spawn",
                                                       # "forkserver" (default: Python's)
            {mode = "dask", scheduler = "tcp://127.0.0.1:8786"}   # an existing cluster
            {mode = "dask", scheduler = "local", workers = 2}     # a LocalCluster here

    Yields
    ------
    concurrent.futures.Executor or None
        ``None`` for serial; a :class:`~concurrent.futures.ProcessPoolExecutor`;
        or a Dask client's executor. Everything started here is shut down on exit
        (for an existing Dask cluster only the client is closed).

    Raises
    ------
    ValueError
        If the table is not a mapping, the mode is unknown, a key does not belong
        to the mode or a value is invalid; the message names the key
        (``compute.workers``, ...).
    ImportError
        For ``mode = "dask"`` when :mod:`distributed` is not installed.

    Examples
    --------
    >>> from ctrl_uncertain.app.executors import executor_from_config
    >>> with executor_from_config({"mode": "serial"}) as ex:
    ...     print(ex)
    None
    """
    table = {} if table is None else table
    if not isinstance(table, dict):
        raise ValueError(f"compute: expected a table (dict), got {type(table).__name__}")
    mode = table.get("mode", "serial")
    if mode not in _MODES:
        raise ValueError(f"compute.mode: expected one of {sorted(_MODES)}, got {mode!r}")
    unknown = sorted(set(table) - _MODES[mode])
    if unknown:
        raise ValueError(
            f"compute.{unknown[0]}: unknown key for mode {mode!r}; allowed: {sorted(_MODES[mode])}"
        )
    if mode == "serial":
        yield None
        return
    workers = _positive_int(table, "workers", os.cpu_count() or 1)
    if mode == "processes":
        method = table.get("start_method")
        if method is not None and method not in ("fork", "spawn", "forkserver"):
            raise ValueError(
                f"compute.start_method: expected 'fork', 'spawn' or 'forkserver', got {method!r}"
            )
        import multiprocessing

        context = None if method is None else multiprocessing.get_context(method)
        with cf.ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            yield pool
        return
    scheduler = table.get("scheduler", "local")
    if not isinstance(scheduler, str) or not scheduler:
        raise ValueError(
            f"compute.scheduler: expected 'local' or an address such as "
            f"'tcp://127.0.0.1:8786', got {scheduler!r}"
        )
    if scheduler != "local" and "://" not in scheduler:
        raise ValueError(
            f"compute.scheduler: expected 'local' or an address with a protocol "
            f"('tcp://host:port'), got {scheduler!r}"
        )
    if scheduler != "local" and "workers" in table:
        raise ValueError("compute.workers: only for scheduler = 'local' (a cluster has its own)")
    try:
        import dask
        from distributed import Client, LocalCluster
    except ImportError as exc:
        raise ImportError(
            "compute.mode = 'dask' needs dask.distributed: pip install 'ctrl_uncertain[dask]'"
        ) from exc
    with contextlib.ExitStack() as stack:
        if scheduler == "local":
            # the nanny's default MALLOC_TRIM_THRESHOLD_ doubles the CPU cost per plant
            with dask.config.set({_TRIM_KEY: None}):
                cluster = stack.enter_context(
                    LocalCluster(
                        n_workers=workers,
                        threads_per_worker=1,
                        processes=True,
                        host="127.0.0.1",  # loopback only
                        dashboard_address=None,
                    )
                )
            client = stack.enter_context(Client(cluster))
        else:
            client = stack.enter_context(_connect(Client, scheduler))
        # pure=False: tasks are not deduplicated by hashing their (large) arguments
        yield client.get_executor(pure=False)
