"""Nominal h2syn vs robust H2 design on the identified dual-stage HDD batch.

Run ``python benchmarks/robust_h2.py`` (``--quick`` for a short run).  Steps:

1. synthetic batch (15 drives) -> ``fit_modal`` -> 15 identified modal models;
2. ``UncertainStateSpace.from_models`` with 3 parameters and with all of them;
3. for each: the track-following problem, the nominal ``h2syn`` controller and
   the robust design; worst-case closed-loop H2 over the vertices, over 1,000
   samples and over every identified plant, the guaranteed whole-box bound of the
   robust design (k = 3 only; ``--bound none`` skips it), and times;
4. the effect of k: each controller is also evaluated on the other model's box.

The bound is the piecewise Taylor certificate (``method="taylor"``, the default),
printed beside its baseline, the ``split=2`` route of affine parameter-dependent SDP
certificates (``method="pdlf"``, rank 24, 2^k sub-boxes of half width 1/2, two
processes).  The baseline takes 20-40 minutes, so it runs only with ``--baseline``;
otherwise its figures recorded on this 2-core machine (issue 18) are printed and
marked as recorded.  Prints one table with the ratios robust / nominal, and
bound / worst point found and time and bound ratios to the baseline.  Not a test;
no timing gates.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import os
import time
import warnings

import numpy as np

import ctrl_uncertain as cu
from ctrl_uncertain.reduction.h2 import h2_norm
from ctrl_uncertain.robust import (
    guaranteed_h2_bound,
    robust_h2_analysis,
    robust_h2syn,
    track_following_problem,
)

#: split=2 pdlf route on the k=3 robust loop, measured on this 2-core machine (issue 18)
RECORDED_BASELINE = {"bound": 65.18, "wall": 1278.0, "worst_sample": 62.59}

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def _modes_path() -> str:
    for p in (
        os.path.join(ROOT, "ctrl_uncertain", "data", "dual_stage_hdd_modes.toml"),
        os.path.join(ROOT, "examples", "dual_stage_hdd_modes.toml"),
    ):
        if os.path.exists(p):
            return p
    raise FileNotFoundError("dual_stage_hdd_modes.toml not found")


def _plant_h2(models, K) -> np.ndarray:
    """Closed-loop H2 of K on every identified plant (inf where unstable)."""
    out = []
    for g in models:
        P, _, _ = track_following_problem(g)
        cl = P.nominal.lft(K)
        if np.max(cl.poles().real) >= 0:
            out.append(np.inf)
            continue
        out.append(h2_norm(cl.__class__(cl.A, cl.B, cl.C, 0 * cl.D)))
    return np.array(out)


def _fmt(x: float) -> str:
    return "unstable" if not np.isfinite(x) else f"{x:9.3f}"


def _ratio(a: float, b: float) -> str:
    if not np.isfinite(b):
        return "  (nom. unstable)"
    return f"{a / b:6.3f}"


def _bound_beside_baseline(label, res, run_baseline: bool):
    """Taylor bound of the robust closed loop, printed beside the split=2 pdlf baseline."""
    cl = res.analysis.closed_loop
    worst = max(res.analysis.worst_vertex[0], res.analysis.worst_sample[0])
    t = time.perf_counter()
    gb = guaranteed_h2_bound(cl, progress=True)
    t_new = time.perf_counter() - t
    print(
        f"{label}: guaranteed whole-box bound (taylor, {gb.status}): {_fmt(gb.bound)} "
        f"certified {gb.certified} in {t_new:.1f} s; worst vertex/sample {worst:.3f}, "
        f"bound / worst = {gb.bound / worst:.4f}"
    )
    if run_baseline:
        t = time.perf_counter()
        with cf.ProcessPoolExecutor(2) as pool:  # the sub-box SDPs in parallel
            base = guaranteed_h2_bound(cl, method="pdlf", split=2, progress=True, executor=pool)
        b_bound, b_wall, tag = base.bound, time.perf_counter() - t, "run now"
    else:
        b_bound, b_wall = RECORDED_BASELINE["bound"], RECORDED_BASELINE["wall"]
        tag = "recorded on this machine (issue 18), not run: --baseline runs it"
    print(
        f"{label}: baseline split=2 pdlf ({tag}): bound {b_bound:.3f}, {b_wall:.0f} s wall, "
        f"bound / worst = {b_bound / worst:.4f}"
    )
    print(
        f"{label}: taylor vs baseline: {b_wall / t_new:.0f}x faster, "
        f"bound ratio {gb.bound / b_bound:.4f}"
    )
    return gb


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer iterations and samples")
    ap.add_argument(
        "--bound",
        choices=("full", "none"),
        default="full",
        help="guaranteed whole-box bound of the robust k=3 design (taylor, seconds) or none",
    )
    ap.add_argument(
        "--baseline",
        action="store_true",
        help="also run the split=2 pdlf SDP route (~20-40 min) instead of printing its "
        "recorded figures",
    )
    args = ap.parse_args(argv)
    n_an = 200 if args.quick else 1000
    iters = 15 if args.quick else 30
    warnings.simplefilter("ignore", UserWarning)

    t0 = time.perf_counter()
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=15, seed=0)
    fit = cu.fit_modal(batch, cu.load_modes(_modes_path()))
    models = fit.statespaces()
    t_fit = time.perf_counter() - t0
    print(f"identified {len(models)} plants with fit_modal in {t_fit:.1f} s")

    rows, designs = [], {}
    for label, k in (("k=3", 3), ("k=all", None)):
        uss = cu.UncertainStateSpace.from_models(models, n_params=k)
        P, nm, nc = track_following_problem(uss)
        kk = uss.n_params
        t = time.perf_counter()
        res = robust_h2syn(
            P,
            nm,
            nc,
            max_iter=iters,
            n_samples=100,
            analysis_samples=n_an,
            bound=False,
        )
        t_all = time.perf_counter() - t
        designs[label] = (P, res)
        gb = None
        if kk <= 6 and args.bound != "none":
            gb = _bound_beside_baseline(label, res, args.baseline)
        for name, K, an in (
            ("nominal h2syn", res.K_nominal, res.analysis_nominal),
            ("robust", res.K, res.analysis),
        ):
            ph = _plant_h2(models, K)
            full = name == "robust" and gb is not None
            b = gb.bound if full and gb.certified else np.nan
            bt = gb.solve_time if full else np.nan
            rows.append(
                {
                    "model": f"{label} ({kk} params)",
                    "design": name,
                    "nominal": an.nominal,
                    "vertex": an.worst_vertex[0],
                    "sample": an.worst_sample[0],
                    "plants": float(np.max(ph)),
                    "bound": b,
                    "t_syn": res.time if name == "robust" else np.nan,
                    "t_sdp": bt,
                    "stable": an.robustly_stable and bool(np.all(np.isfinite(ph))),
                }
            )
        print(f"{label}: done in {t_all:.1f} s (stages alpha = {res.history['stage_alpha']})")

    print()
    hdr = (
        f"{'model':18s} {'design':14s} {'H2 nominal':>10s} {'worst vtx':>10s} "
        f"{'worst smp':>10s} {'worst plant':>11s} {'bound':>9s} {'t_syn s':>8s} "
        f"{'t_bnd s':>8s}  all stable"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(
            f"{r['model']:18s} {r['design']:14s} {_fmt(r['nominal']):>10s} "
            f"{_fmt(r['vertex']):>10s} {_fmt(r['sample']):>10s} {_fmt(r['plants']):>11s} "
            f"{_fmt(r['bound']) if np.isfinite(r['bound']) else '      n/a':>9s} "
            f"{r['t_syn']:8.1f} {r['t_sdp']:8.1f}  {r['stable']}"
        )
    print()
    print("ratios robust / nominal design (same model):")
    for i in range(0, len(rows), 2):
        nom, rob = rows[i], rows[i + 1]
        print(
            f"  {nom['model']:18s} nominal-point {_ratio(rob['nominal'], nom['nominal'])}  "
            f"worst vertex {_ratio(rob['vertex'], nom['vertex'])}  "
            f"worst sample {_ratio(rob['sample'], nom['sample'])}  "
            f"worst plant {_ratio(rob['plants'], nom['plants'])}"
        )
    # effect of k: each robust controller on the other model's box
    print()
    print("effect of k (robust controllers cross-evaluated, worst vertex / worst sample):")
    for design in designs:
        K = designs[design][1].K
        for box in designs:
            P = designs[box][0]
            an = robust_h2_analysis(P, K, n_samples=n_an, bound=False, vertices=P.n_params <= 16)
            print(
                f"  K designed on {design:6s} evaluated on {box:6s} box: "
                f"{_fmt(an.worst_vertex[0])} / {_fmt(an.worst_sample[0])}"
            )
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
