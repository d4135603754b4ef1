"""Benchmark: modal identification of a production batch, serial vs processes vs Dask.

For each size N (plants), synthetic dual-stage drives (``cu.datasets.dual_stage_hdd``)
are generated chunk by chunk straight into an on-disk :class:`~ctrl_uncertain.data.store.FRFStore`
(so generation never holds the batch in memory either), then ``cu.fit_modal(store, ...)``
runs

- ``serial``: ``executor=None`` (in this process, one chunk at a time);
- ``processes``: ``concurrent.futures.ProcessPoolExecutor(workers)``;
- ``dask``: a ``dask.distributed.LocalCluster(workers, threads_per_worker=1)`` on
  loopback, through ``client.get_executor()`` (``MALLOC_TRIM_THRESHOLD_`` unset in the
  workers unless ``--dask-trim``; see :mod:`ctrl_uncertain.data.parallel`).

Workers read their own chunk (10 plants, one file) from disk. Printed per size and
executor: wall time, plants per second, wall and CPU time per plant (linearity: flat in
N), the workers' peak RSS, the parent's peak RSS so far (a high-water mark: it would
jump if a whole batch were ever loaded), the traced peak memory of the generation, and
whether the parameter table equals the serial one bit for bit (``numpy.array_equal``).
Above ``--serial-max`` plants serial runs on an evenly spaced 1 % subsample only
(bit-equality is then checked on those rows). ``--stage read`` replaces the fit by a
trivial per-plant function: the cost of the machinery alone (reading, chunking,
dispatch, ordering).

Run from the repository root::

    python benchmarks/scale.py                       # 100 and 1000 drives
    python benchmarks/scale.py --sizes 100 1000 10000 --executors serial processes
    python benchmarks/scale.py --n-freq 2000 --polish   # closer to the full pipeline

Defaults are a *scale* configuration, chosen for time: 500 frequencies per FRF (the
package default is 4000) and ``polish=False`` (circle fit + fusion; the joint polish
costs about 4x more per plant), ``diagnostics=False`` (about 2 kB kept per plant). They
scale the time per plant only, not the machinery.

Measured
--------
Machine: 2 cores shared with three other agents' jobs (load average 3-12, mostly 7-11),
so wall times are dominated by contention and noisy: *CPU ms per plant* is the
load-independent figure, and wall-clock speed-ups of the parallel runs could not show
(each of our processes got 15-40 % of a core). Python 3.11, numpy 2.4, dask 2026.11,
2 workers, n_freq=500, polish=False.

Bit for bit: processes and Dask equal serial exactly (``array_equal`` of the whole
parameter table) at 100 and 1000 plants, and processes on the 100 serial rows at 10,000.

Runs at different times (loads differ; compare CPU ms/plant, and wall times only
within one run). CPU is the workers' (for serial: this process); "+x" is the
parent's own CPU per plant in a parallel run.

=========  =====  ========  ========  ============  =====================================
executor   N      wall s    plants/s  CPU ms/plant  memory (peak RSS), load average
=========  =====  ========  ========  ============  =====================================
serial     100    36.3      2.76      82.3          parent 172 MB; load 9.7
processes  100    32.5      3.08      72.0 (+10.8)  workers 163 MB, parent 172 MB; 10.5
dask*      100    61.8      1.62      184 (+22.6)   workers 178 MB; 10.8
serial     1000   75.1      13.3      71.8          parent 180 MB; load 3.4
processes  1000   75.0      13.3      73.5 (+3.1)   workers 163 MB, parent 181 MB; 6.5
dask       1000   80.4      12.4      76.3 (+3.5)   workers 182 MB, parent 183 MB; 8.1
serial     100**  11.8      8.49      65.2          parent 154 MB; 11.4
processes  10000  1043.8    9.58      79.5 (+0.3)   workers 120 MB, parent 243 MB; 7.6
=========  =====  ========  ========  ============  =====================================

``**``: the 1 % subsample of the 10,000-drive store (bit-equality reference).
``dask*``: workers with the nanny's default ``MALLOC_TRIM_THRESHOLD_=65536``. That
variable makes every NumPy temporary above 128 kB a fresh mmap (27,000 page faults per
plant instead of 86): on 12 plants, one worker, CPU per plant was 163 ms with it,
106 ms without it, 80 ms serial; at 1000 plants with it unset (the ``dask`` row) Dask
costs the same CPU per plant as processes. An earlier 1000-plant run with the default
took 673 s against 261 s for processes at the same load.

Linearity: CPU per plant is flat in N: serial 82, 72 ms (100, 1000 plants), processes
72, 74, 80 ms (100, 1000, 10,000 plants), within the noise of a shared machine; no
per-plant cost grows with the batch (the parent's CPU per plant falls with N). Machinery
alone (``--stage read``, 10,000 plants, 158.6 MB on disk): processes 0.9 ms/plant wall
(0.4 ms CPU), Dask 1.8 ms/plant (0.8 ms CPU), about 1 % of a plant's fit.

Memory: generating the 10,000-drive store (158.6 MB on disk, 1000 files) peaked at
3 MB traced. The parent's peak RSS: 172-183 MB at 100 and 1000 plants with every
executor, 243 MB after fitting 10,000 (the growth is the results, about 9 kB per plant
with ``diagnostics=False``; the data never are: in ``--stage read`` at 10,000 it stayed
at 173-184 MB); workers 120-182 MB whatever N. (Before the diagnostics were dropped in
the worker, the parent held every full model until the end: 981 MB at 1000 plants.)

Speed-up: not measurable here: the two cores were shared with three other agents' jobs
throughout, so 2 workers got about as much CPU as 1 serial process (processes and serial
walls are equal within a run). On an idle 2-core machine expect close to 2x: the
machinery costs about 1 % and the parent 3 ms CPU per plant.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import importlib
import math
import os
import resource
import shutil
import sys
import tempfile
import time
import tracemalloc
import warnings
from pathlib import Path

import numpy as np

import ctrl_uncertain as cu
from ctrl_uncertain.data.parallel import map_plants
from ctrl_uncertain.data.store import FRFStore

_STORE_CHUNK = 10  # plants per chunk file (and per task)
_TRIM_KEY = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"


def _maxrss_mb() -> float:
    """Peak resident set size of this process, MB (Linux reports kB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _children_cpu() -> float:
    """User + system CPU seconds of the waited-for child processes so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _children_maxrss_mb() -> float:
    """Peak RSS of the largest waited-for child process so far, MB."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def generate(folder: Path, n: int, n_freq: int, seed: int = 0) -> tuple[FRFStore, float, float]:
    """Write ``n`` synthetic drives chunk-wise into a store; return it, seconds, peak MB."""

    def chunks():
        for k in range(math.ceil(n / _STORE_CHUNK)):
            m = min(_STORE_CHUNK, n - k * _STORE_CHUNK)
            b, _ = cu.datasets.dual_stage_hdd(n_plants=m, n_freq=n_freq, seed=seed + k)
            names = [f"drive{k * _STORE_CHUNK + j:06d}" for j in range(m)]
            yield cu.FRFBatch(b.omega, b.frf, b.inputs, b.outputs, names)

    tracemalloc.start()
    t0 = time.perf_counter()
    store = FRFStore.write(chunks(), folder, chunk_size=_STORE_CHUNK, overwrite=True)
    seconds = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return store, seconds, peak


def _peak(batch, p: int) -> np.ndarray:
    """The ``--stage read`` work: peak magnitude per channel (machinery cost only)."""
    return np.abs(batch.frf[p]).max(axis=-1).ravel()


def fit(data, modes, polish: bool, executor, progress: bool = False, stage: str = "fit"):
    """Run the stage; return the result table and seconds (no tracing: it would slow serial)."""
    t0 = time.perf_counter()
    if stage == "read":
        res = map_plants(_peak, data, executor=executor, progress=progress, desc="read")
        return np.array(res.values), time.perf_counter() - t0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # per-plant quality warnings: not what is timed
        result = cu.fit_modal(
            data, modes, polish=polish, progress=progress, executor=executor, diagnostics=False
        )
    seconds = time.perf_counter() - t0
    if result.errors:
        print(f"    {len(result.errors)} plants failed, e.g. {next(iter(result.errors.items()))}")
    return result.parameters()[1], seconds


def _trim_env() -> str | None:
    return os.environ.get("MALLOC_TRIM_THRESHOLD_")


def _dask_worker_maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 1000])
    parser.add_argument(
        "--executors",
        nargs="+",
        default=["serial", "processes", "dask"],
        choices=["serial", "processes", "dask"],
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--n-freq", type=int, default=500)
    parser.add_argument("--polish", action="store_true", help="joint polish (about 4x slower)")
    parser.add_argument("--serial-max", type=int, default=1000)
    parser.add_argument("--folder", type=Path, default=None, help="where to write the stores")
    parser.add_argument("--progress", action="store_true", help="progress bars on stderr")
    parser.add_argument(
        "--dask-trim",
        dest="dask_no_trim",
        action="store_false",
        help="keep the Dask nanny's default MALLOC_TRIM_THRESHOLD_=65536 in the workers "
        "(about 2x the CPU per plant; by default the benchmark unsets it)",
    )
    parser.add_argument(
        "--stage",
        choices=["fit", "read"],
        default="fit",
        help="fit: cu.fit_modal; read: map_plants of a trivial per-plant function "
        "(the chunking, reading and dispatch machinery alone)",
    )
    args = parser.parse_args()

    modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    root = args.folder or Path(tempfile.mkdtemp(prefix="cu-scale-"))
    root.mkdir(parents=True, exist_ok=True)
    print(
        f"stage {args.stage}: {args.workers} workers, n_freq={args.n_freq}, polish={args.polish}, "
        f"store chunks of {_STORE_CHUNK} plants, stores in {root}"
    )
    rows = []
    with contextlib.ExitStack() as stack:
        client = None
        if "dask" in args.executors:
            import dask
            from distributed import Client, LocalCluster

            t0 = time.perf_counter()
            trim = None if args.dask_no_trim else 65536  # see ctrl_uncertain.data.parallel
            with dask.config.set({_TRIM_KEY: trim}):
                cluster = stack.enter_context(
                    LocalCluster(
                        n_workers=args.workers,
                        threads_per_worker=1,
                        processes=True,
                        host="127.0.0.1",
                        dashboard_address=None,
                    )
                )
            client = stack.enter_context(Client(cluster))
            client.run(importlib.import_module, "ctrl_uncertain.modal.fit")  # warm workers
            print(
                f"dask LocalCluster start + worker imports: {time.perf_counter() - t0:.1f} s; "
                f"MALLOC_TRIM_THRESHOLD_ in workers: {set(client.run(_trim_env).values())}"
            )
        for n in args.sizes:
            store, gen_s, gen_peak = generate(root / f"hdd{n}", n, args.n_freq)
            size_mb = sum(f.stat().st_size for f in store.path.iterdir()) / 2**20
            print(
                f"\n{n} drives: generated {size_mb:.1f} MB on disk in {gen_s:.1f} s "
                f"(traced peak {gen_peak:.1f} MB)"
            )
            tables = {}
            for name in args.executors:
                data, subset = store, None
                if name == "serial" and n > args.serial_max:
                    subset = np.linspace(0, n - 1, max(1, n // 100)).astype(int)
                    data = store[list(subset)]
                cpu0, kids0 = time.process_time(), _children_cpu()
                if name == "serial":
                    table, sec = fit(data, modes, args.polish, None, args.progress, args.stage)
                    workers_mb, work_cpu = float("nan"), time.process_time() - cpu0
                elif name == "processes":
                    with cf.ProcessPoolExecutor(args.workers) as pool:
                        table, sec = fit(data, modes, args.polish, pool, args.progress, args.stage)
                    workers_mb, work_cpu = _children_maxrss_mb(), _children_cpu() - kids0
                else:
                    before = sum(client.run(time.process_time).values())
                    executor = client.get_executor()
                    table, sec = fit(data, modes, args.polish, executor, args.progress, args.stage)
                    work_cpu = sum(client.run(time.process_time).values()) - before
                    workers_mb = max(client.run(_dask_worker_maxrss_mb).values())
                parent_cpu = time.process_time() - cpu0
                tables[name] = (table, subset)
                count = n if subset is None else subset.size
                rows.append((n, name, count, sec, work_cpu))
                print(
                    f"  {name:9s} {count:6d} plants {sec:8.1f} s  {count / sec:7.2f} plants/s  "
                    f"{1e3 * sec / count:7.1f} ms/plant  "
                    f"CPU {1e3 * work_cpu / count:6.1f} ms/plant "
                    f"(parent {1e3 * parent_cpu / count:5.1f})  "
                    f"worker peak RSS {workers_mb:5.0f} MB  "
                    f"parent peak RSS so far {_maxrss_mb():5.0f} MB  "
                    f"load avg {os.getloadavg()[0]:.1f}",
                    flush=True,
                )
            _check_equal(tables)
            shutil.rmtree(store.path)
    _summary(rows)
    if args.folder is None:
        shutil.rmtree(root, ignore_errors=True)


def _check_equal(tables: dict) -> None:
    names = list(tables)
    ref_name = "serial" if "serial" in tables else names[0]
    ref, ref_subset = tables[ref_name]
    for name in names:
        if name == ref_name:
            continue
        table, subset = tables[name]
        if ref_subset is not None:
            table = table[ref_subset]
        same = table.shape == ref.shape and np.array_equal(table, ref)
        rows = "" if ref_subset is None else f" (on the {ref_subset.size} serial rows)"
        print(f"  {name} == {ref_name} bit for bit{rows}: {same}")
        if not same:
            sys.exit(f"{name}: results differ from {ref_name}")


def _summary(rows: list) -> None:
    sizes = sorted({r[0] for r in rows})
    execs = list(dict.fromkeys(r[1] for r in rows))
    for title, col in (("wall ms per plant", 3), ("CPU ms per plant (workers)", 4)):
        print(f"\nsummary: {title} (linear cost: flat along a row)")
        print(f"  {'executor':9s}" + "".join(f"{n:>10d}" for n in sizes))
        for name in execs:
            cells = []
            for n in sizes:
                match = [r for r in rows if r[0] == n and r[1] == name]
                cell = f"{1e3 * match[0][col] / match[0][2]:10.1f}" if match else f"{'-':>10s}"
                cells.append(cell)
            print(f"  {name:9s}" + "".join(cells))


if __name__ == "__main__":
    main()
