"""Benchmark: end-to-end uncertainty characterisation, 15 plants x 20 parameters.

Scalar box (eq. 36), normalisation (eq. 44), SVD (eqs. 39-43) and the log-det SDP
(eqs. 37-38, 45) on the reduced coordinates, timed end to end; then the SDP alone with
CLARABEL and with SCS on the same data.  Target: under 0.2 s end to end.  Prints
times and ratios; never gates on time.  Run: ``python benchmarks/characterize.py``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ctrl_uncertain.uncertainty import characterize, vectorial_characterization


def parameters(n: int, m: int, seed: int = 0) -> np.ndarray:
    """HDD-like parameter vectors: magnitudes 1e-2 ... 1e10, two common factors, scatter."""
    rng = np.random.default_rng(seed)
    nominal = 10.0 ** rng.uniform(-2, 10, m) * rng.choice([-1, 1], m)
    loads = rng.normal(size=(2, m)) * 0.05
    return nominal * (1 + rng.uniform(-1, 1, (n, 2)) @ loads + 0.003 * rng.normal(size=(n, m)))


def best_of(fn, repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plants", type=int, default=15)
    parser.add_argument("--params", type=int, default=20)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    V = parameters(args.plants, args.params)

    ch = characterize(V)  # warm-up (imports, cvxpy caches)
    total = best_of(lambda: characterize(V), args.repeat)
    print(
        f"{args.plants} plants x {args.params} parameters: rank {ch.rank}, "
        f"kept {ch.n_params}, max |delta_j| {np.abs(ch.deltas).max():.12f}"
    )
    rel = np.max(np.abs(ch(ch.deltas) - V) / np.abs(V))
    print(
        f"characterize (scalar + SVD + SDP) end to end: {total * 1e3:.1f} ms "
        f"(target < 200 ms); max relative reproduction error {rel:.1e}"
    )

    V2 = ch.reduction.project(
        (V[:, ~ch.fixed] - ch.scalar.qbar[~ch.fixed]) / np.diag(ch.scalar.M)[~ch.fixed]
    )
    times = {}
    for solver in ("CLARABEL", "SCS"):
        runs = [
            vectorial_characterization(V2, solver=solver, normalize=False)
            for _ in range(args.repeat)
        ]
        wall = best_of(
            lambda s=solver: vectorial_characterization(V2, solver=s, normalize=False),
            args.repeat,
        )
        solve = min(r.solve_time for r in runs)
        times[solver] = solve
        res = runs[0]
        print(
            f"SDP {solver:8s} ({V2.shape[0]} points in {V2.shape[1]} dims): "
            f"cvxpy compile + solve {solve * 1e3:7.1f} ms, whole call {wall * 1e3:7.1f} ms, "
            f"log det M = {res.log_volume:.6f}, violation {res.max_violation:.1e}"
        )
    print(f"SCS / CLARABEL SDP time ratio: {times['SCS'] / times['CLARABEL']:.2f}")
    for k in (1, 3, 5):
        t = best_of(lambda k=k: characterize(V, n_params=k), args.repeat)
        print(f"characterize(n_params={k}): {t * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
