"""Benchmark: Bode responses of many samples of an uncertain modal model.

10,000 samples x 1,000 frequencies of a 10-state, 2-input modal model (rigid body +
4 flexible modes) through ``UncertainStateSpace.frequency_response`` (closed-form 2x2
resolvents in real arithmetic: the numpy path, one matmul per L2-sized chunk, chunks on
threads; and, with numba installed, the compiled kernel, one fused pass per sample)
against the baseline, a loop of ``control.frequency_response`` over ``sample()`` in
the same run (the loop is timed on a subset and extrapolated).  Prints both times,
the ratio and the largest relative difference on the common samples; never gates on
time.  Run: ``python benchmarks/sampling.py [--samples N] [--loop M]``.
"""

from __future__ import annotations

import argparse
import os
import time

import control
import numpy as np

from ctrl_uncertain.uncertainty import UncertainStateSpace, modal_kernel

F_HZ = np.array([4.4e3, 6.1e3, 10.3e3, 14.8e3])
ZETA = np.array([0.03, 0.015, 0.008, 0.02])
B0 = np.array([[2e9, 0.0], [4e8, 1e7], [-1.2e8, 1.5e9], [-3e8, 3e7], [5e8, 4e9]])


def hdd_batch(n_plants: int = 15, seed: int = 0) -> list[control.StateSpace]:
    """Canonical modal dual-stage plants with correlated variation (see tests/test_uss.py)."""
    rng = np.random.default_rng(seed)
    plants = []
    for _ in range(n_plants):
        c1, c2 = rng.uniform(-1, 1, 2)
        wn = 2 * np.pi * F_HZ * (1 + 0.04 * c1 + 0.005 * rng.standard_normal(4))
        zeta = ZETA * (1 + 0.2 * c1 + 0.02 * rng.standard_normal(4))
        b = B0 * (1 + 0.05 * c2 + 0.01 * rng.standard_normal(B0.shape))
        A, B, C = np.zeros((10, 10)), np.zeros((10, 2)), np.zeros((1, 10))
        A[0, 1], B[1], C[0, 0] = 1.0, b[0], 1.0
        for k in range(4):
            i = 2 + 2 * k
            A[i, i + 1], A[i + 1, i], A[i + 1, i + 1] = 1.0, -(wn[k] ** 2), -2 * zeta[k] * wn[k]
            B[i + 1], C[0, i] = b[k + 1], 1.0
        D = np.array([[-0.01, 0.4]]) * (1 + 0.01 * rng.standard_normal((1, 2)))
        plants.append(control.ss(A, B, C, D))
    return plants


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000)
    parser.add_argument("--freqs", type=int, default=1_000)
    parser.add_argument("--loop", type=int, default=200, help="samples timed in the loop")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()

    uss = UncertainStateSpace.from_models(hdd_batch())
    # rigid-body mode at 0: the grid starts above 0
    omega = np.linspace(2 * np.pi * 100, 2 * np.pi * 25e3, args.freqs)
    print(f"model: {uss}")
    print(f"grid: {args.freqs} frequencies, {args.samples} samples")

    cores = len(os.sched_getaffinity(0))
    timings, cpus = {}, {}
    for path in ("numpy", "compiled"):
        os.environ["CTRL_UNCERTAIN_NUMBA"] = "1" if path == "compiled" else "0"
        if path == "compiled" and not modal_kernel.available():
            print("compiled kernel: numba not installed (pip install numba), not measured")
            continue
        t0 = time.perf_counter()
        frf = uss.frequency_response(omega, n=args.samples, seed=0)  # first call (compiles)
        first = time.perf_counter() - t0
        best, cpu = np.inf, np.inf
        for _ in range(args.repeat):
            del frf  # each call writes a fresh output array, as a user's call does
            t0, c0 = time.perf_counter(), time.process_time()
            frf = uss.frequency_response(omega, n=args.samples, seed=0)
            wall = time.perf_counter() - t0
            if wall < best:
                best, cpu = wall, time.process_time() - c0
        timings[path], cpus[path] = best, cpu
        print(
            f"{path} path: {best:.3f} s wall, {cpu:.3f} s CPU (best of {args.repeat}, {cores} "
            f"cores; first call {first:.2f} s), output {frf.nbytes / 1e6:.0f} MB"
        )
    os.environ.pop("CTRL_UNCERTAIN_NUMBA")

    systems = uss.sample(args.loop, seed=0)
    t0, c0 = time.perf_counter(), time.process_time()
    ref = np.stack([control.frequency_response(s, omega).frdata for s in systems])
    loop, loop_cpu = time.perf_counter() - t0, time.process_time() - c0
    per = loop / args.loop
    full, full_cpu = per * args.samples, loop_cpu / args.loop * args.samples
    print(
        f"loop of control.frequency_response: {per * 1e3:.2f} ms/sample "
        f"({loop_cpu / args.loop * 1e3:.2f} ms CPU), {loop:.2f} s for {args.loop} -> "
        f"{full:.1f} s wall, {full_cpu:.1f} s CPU extrapolated to {args.samples}"
    )
    err = np.max(np.abs(frf[: args.loop] - ref) / np.abs(ref))
    print(f"max relative difference on the common samples: {err:.2e}")
    # wall times depend on the load of a shared machine; CPU times much less so
    for path, best in timings.items():
        print(
            f"speed-up, {path} path: {full / best:.0f}x wall, "
            f"{full_cpu / cpus[path]:.0f}x CPU  (target >= 600x)"
        )


if __name__ == "__main__":
    main()
