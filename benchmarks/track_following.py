"""From noisy sampled FRFs to track-following controllers, judged on the true plants.

Run::

    python benchmarks/track_following.py [--quick] [--plants 15] [--hard-seeds 0 1 2 3 4]

For the bundled batch (``cu.datasets.dual_stage_hdd(sampled=True)``) and the hard
family (``cu.datasets.hard_dual_stage_hdd(sampled=True)``: unlisted neighbours, modes
above the Nyquist frequency aliased into the band), in one run, with the public API:

1. ``fit_modal`` → ``ModalFit.statespaces(data=batch)`` (the nuisance terms as states,
   matched over the batch, issue 15.1) → ``UncertainStateSpace.from_models(n_params=3)``
   (re-exported with ``nuisance="certain"`` when it warns that its box holds open-loop
   unstable plants);
   the fit's residual over the data-only noise (``unmodelled_bound``, issue 15.2) for
   that model and for the listed modes alone;
2. designs: ``sampled_problem`` + ``nominal_h2syn`` (feedthrough) and + ``robust_h2syn``
   on the exact sampled scenarios (no data margins); the package's route
   ``servo_design(uss, batch)``: servo rate, intersample 3σ, the batch's margins kept
   during the design (``FRFMargins``, eqs. M1, M2), on a model above 60 states (the hard
   family) with a 16-state controller and no stroke output — with its default
   disturbances and given the judge's (``disturbances=``, issue 15.4: what a user who
   measured them would pass); with ``--w-unm`` the robust
   design with the effort weight of the measured unmodelled bound
   (``with_effort_weight``); the package's ``classical_design`` from the FRFs and the
   identified modes;
3. evaluation with the tools of ``benchmarks/evaluate_controllers.py`` (its judging
   disturbances; ``frf_loop_checks`` on the measured FRFs; the generator's true
   full-order plants exactly sampled with the delay: closed-loop poles, ``sampled_pes``
   expected 3σ with the intersample covariance and RRO, PZT stroke), the small-gain
   margin against the measured bound, the time of design + checks and with the
   identification (fit + export + uncertain model) added;
4. the issue's targets for both ``servo_design`` rows, printed beside the numbers: stable on every
   true plant, data GM ≥ 4 dB, PM ≥ 30°, max |S| ≤ 6 dB, worst 3σ ≤ 0.9 × classical,
   design + checks ≤ 60 s.

BLAS is limited to one thread (threadpoolctl); the robust designs run with
``n_jobs=2`` (``--n-jobs 1`` for one process: the same designs, bit for bit). Times are
printed, never gated on.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import control
import numpy as np
from threadpoolctl import threadpool_limits

import ctrl_uncertain as cu
from ctrl_uncertain.data.measurement import Measurement
from ctrl_uncertain.robust import (
    TrackFollowingWeights,
    classical_design,
    nominal_h2syn,
    robust_h2syn,
    sampled_problem,
    servo_design,
)
from ctrl_uncertain.uncertainty import c2d_delay, unmodelled_bound, with_effort_weight

sys.path.insert(0, str(Path(__file__).resolve().parent))
from evaluate_controllers import disturbances, evaluate_sampled  # noqa: E402

TARGETS = {"gm": 4.0, "pm": 30.0, "smax": 6.0, "ratio": 0.9, "time": 60.0}
SERVO = "servo_design"
SERVO_D = "servo_design + dists"  # given the judge's disturbances (issue 15.4)
#: generalised plants above this order get a reduced-order controller
MAX_FULL_ORDER = 60
CONTROLLER_ORDER = 16


def _exact_batch(batch, truth):
    """The true plants' exact sampled responses on the data grid (for the model-free check)."""
    Ts, tau = batch.measurement.sample_time, batch.measurement.delay
    z = np.exp(1j * batch.omega * Ts)
    frf = np.stack([c2d_delay(p.statespace(), Ts, tau)(z) for p in truth.plants])
    return cu.FRFBatch(
        batch.omega, frf, batch.inputs, batch.outputs, measurement=Measurement(Ts, delay=tau)
    )


def _effort_weight(bound, Ts):
    """The measured additive bound of each input as a discrete effort weight (Tustin)."""
    W = control.append(*(bound.weight((0, j)) for j in range(2)))
    return control.c2d(control.ss(W), Ts, method="tustin")


def run_dataset(
    label, batch, truth, modes, kw, robust: bool = True, w_unm: bool = False
) -> list[dict]:
    """Identify, design and evaluate on one dataset; print its table; return the rows."""
    Ts, tau = batch.measurement.sample_time, batch.measurement.delay
    t0 = time.perf_counter()
    fit = cu.fit_modal(batch, modes, progress=False)
    models = fit.statespaces(data=batch)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        uss = cu.UncertainStateSpace.from_models(models, n_params=3)
    export = "spread"
    if any("open-loop unstable" in str(w.message) for w in caught):
        # the package's advice when the box holds unstable plants: certain nuisance terms
        export = "certain"
        models = fit.statespaces(nuisance=export, data=batch)
        uss = cu.UncertainStateSpace.from_models(models, n_params=3)
    t_model = time.perf_counter() - t0
    bound = unmodelled_bound(batch, models)
    listed = unmodelled_bound(batch, fit.statespaces(nuisance=False))
    r_full, r_listed = bound.misfit_to_noise(), listed.misfit_to_noise()
    print(
        f"\n== {label}: {batch.n_plants} plants, Ts = {Ts:.4g} s (Nyquist "
        f"{0.5 / Ts:.0f} Hz), delay {tau / Ts:g} Ts; model {models[0].nstates} states "
        f"({fit.models[0].to_statespace().nstates} listed, nuisance terms {export}), fit + "
        f"export + uncertain model {t_model:.1f} s"
    )
    print(
        f"   RMS misfit / data-only noise over the band: exported model "
        f"{np.nanmin(r_full):.3f}-{np.nanmax(r_full):.3f}, listed modes alone "
        f"{np.nanmin(r_listed):.3g}-{np.nanmax(r_listed):.3g}"
    )
    dists = disturbances(batch)
    exact = _exact_batch(batch, truth)
    designs, times = {}, {}
    t = time.perf_counter()
    sp = sampled_problem(uss, Ts, tau)
    designs["nominal H2"] = nominal_h2syn(sp.P, sp.nmeas, sp.ncon, feedthrough=True)
    times["nominal H2"] = time.perf_counter() - t
    if robust:
        # a large model (the hard family's 68 states): a reduced controller and no
        # stroke output (its copy of the PZT states); the stroke is still judged below
        large = sp.P.nominal.nstates > MAX_FULL_ORDER
        weights = TrackFollowingWeights(stroke=0.0) if large else None
        order = CONTROLLER_ORDER if large else None
        t = time.perf_counter()
        spr = sampled_problem(uss, Ts, tau, weights) if large else sp
        rd = robust_h2syn(
            spr.P, spr.nmeas, spr.ncon, order, feedthrough=True, scenarios=spr.matrices, **kw
        )
        designs["robust H2, no margins"] = rd.K
        times["robust H2, no margins"] = time.perf_counter() - t
        t = time.perf_counter()
        # the package's route: servo rate, intersample 3σ, the data's margins (eq. M2)
        rs = servo_design(uss, batch, weights=weights, order=order, **kw)
        designs[SERVO] = rs.K
        times[SERVO] = time.perf_counter() - t
        # what item 4 says a user would do: pass the disturbances they measured (here
        # the judge's: fan PSD fit, band-pass RV, RRO, noise)
        t = time.perf_counter()
        rs = servo_design(uss, batch, weights=weights, order=order, disturbances=dists, **kw)
        designs[SERVO_D] = rs.K
        times[SERVO_D] = time.perf_counter() - t
        if w_unm:
            t = time.perf_counter()
            W = _effort_weight(bound, Ts)
            Pw, scen = with_effort_weight(sp.P, W, sp.ncon, sp.nmeas, sp.matrices)
            rw = robust_h2syn(Pw, sp.nmeas, sp.ncon, feedthrough=True, scenarios=scen, **kw)
            designs["robust H2 + W_unm"] = rw.K
            times["robust H2 + W_unm"] = time.perf_counter() - t
    else:
        print(
            f"   robust designs not run (--skip-hard-robust; {sp.P.nominal.nstates}-state "
            "generalised plant)"
        )
    t = time.perf_counter()
    cl = classical_design(batch, fit, disturbances=dists)
    designs["classical"] = cl.K
    times["classical"] = time.perf_counter() - t
    rows = []
    for name, K in designs.items():
        r = evaluate_sampled(name, K, batch, exact, truth, dists)
        r["sgm"] = float(np.min(bound.small_gain_margin(K)))
        r["t_design"] = times[name] + r["t_check"]  # design + checks (the target)
        r["t_total"] = t_model + r["t_design"]  # with the identification
        rows.append(r)
    _print_rows(rows, batch.n_plants)
    return rows


def _print_rows(rows, n_plants) -> None:
    hdr = (
        f"   {'design':20s} {'true unst':>9s} {'max|z|':>7s} {'data unst':>9s} {'GM dB':>6s} "
        f"{'PM deg':>6s} {'|S| dB':>6s} {'true 3σ':>8s} {'/class':>6s} {'stroke':>8s} "
        f"{'SG marg':>7s} {'design s':>8s} {'+ fit s':>7s}"
    )
    print(hdr)
    print("   " + "-" * (len(hdr) - 3))
    ref = next(r for r in rows if r["design"] == "classical")["true_3s"]
    for r in rows:
        ratio = r["true_3s"] / ref if np.isfinite(r["true_3s"]) else np.inf
        r["ratio"] = ratio
        print(
            f"   {r['design']:20s} {r['true_unstable']:6d}/{n_plants:<2d} {r['rho']:7.4f} "
            f"{r['data_unstable']:9d} {r['gm']:6.2f} {r['pm']:6.1f} {r['smax']:6.2f} "
            f"{_f(r['true_3s'])} {_f(ratio, '6.3f')} {_f(r['stroke_3s'])} "
            f"{r['sgm']:7.3g} {r['t_design']:8.1f} {r['t_total']:7.1f}"
        )


def _f(x, fmt="8.2f"):
    return f"{'unstable':>8s}" if not np.isfinite(x) else format(x, fmt)


def _verdict(rows_by_set) -> None:
    print(f"\ntargets ({SERVO} with and without the judge's disturbances, every dataset):")
    for design in (SERVO, SERVO_D, "robust H2 + W_unm"):
        checks = []
        for label, rows in rows_by_set.items():
            r = next((x for x in rows if x["design"] == design), None)
            if r is None:
                if design == SERVO:
                    checks.append(f"{label}: not run")
                continue
            met = {
                "stable on every true plant": r["true_unstable"] == 0,
                f"GM >= {TARGETS['gm']} dB": r["gm"] >= TARGETS["gm"],
                f"PM >= {TARGETS['pm']} deg": r["pm"] >= TARGETS["pm"],
                f"|S| <= {TARGETS['smax']} dB": r["smax"] <= TARGETS["smax"],
                f"3σ <= {TARGETS['ratio']} classical": r["ratio"] <= TARGETS["ratio"],
                f"design + checks <= {TARGETS['time']:.0f} s": r["t_design"] <= TARGETS["time"],
            }
            missed = [k for k, v in met.items() if not v]
            checks.append(f"{label}: {'all met' if not missed else 'missed ' + ', '.join(missed)}")
        if checks:
            print(f"  {design}: " + "; ".join(checks))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer design iterations")
    ap.add_argument("--plants", type=int, default=15, help="plants of the bundled batch")
    ap.add_argument("--hard-plants", type=int, default=9)
    ap.add_argument("--hard-seeds", type=int, nargs="*", default=[0])
    ap.add_argument(
        "--skip-hard-robust", action="store_true", help="no robust designs on the hard family"
    )
    ap.add_argument("--no-bundled", action="store_true", help="only the hard family")
    ap.add_argument("--w-unm", action="store_true", help="also the W_unm effort-weight design")
    ap.add_argument(
        "--n-jobs", type=int, default=2, choices=(1, 2), help="robust_h2syn(n_jobs=): processes"
    )
    args = ap.parse_args(argv)
    iters = 10 if args.quick else 30
    kw = {"max_iter": iters, "n_samples": 100, "analysis_samples": 200, "progress": False}
    kw["n_jobs"] = args.n_jobs
    print(f"robust designs with n_jobs={args.n_jobs} (one BLAS thread per process)")
    warnings.simplefilter("ignore", UserWarning)
    t0 = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        rows = {}
        if not args.no_bundled:
            batch, truth = cu.datasets.dual_stage_hdd(n_plants=args.plants, seed=0, sampled=True)
            modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
            label = "bundled batch (dual_stage_hdd)"
            rows["bundled"] = run_dataset(label, batch, truth, modes, kw, True, args.w_unm)
        for seed in args.hard_seeds:
            batch, truth, table = cu.datasets.hard_dual_stage_hdd(
                n_plants=args.hard_plants, seed=seed, sampled=True
            )
            modes = [cu.ModeSpec(**m) for m in table]
            label = f"hard family, seed {seed}"
            rows[f"hard {seed}"] = run_dataset(
                label, batch, truth, modes, kw, not args.skip_hard_robust, args.w_unm
            )
        _verdict(rows)
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
