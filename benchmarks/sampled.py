"""Sampled data: ZOH-aware identification, and design at the sample rate (issue 9, items 2-5).

Run::

    python benchmarks/sampled.py [--plants 2] [--noise 0.005] [--seed 5]   # identification
    python benchmarks/sampled.py --design            # identification, then the design part
    python benchmarks/sampled.py --design-only [--quick]
    python benchmarks/sampled.py --multirate-only   # issue 18 item 4: N = 4 vs N = 1 fit time

On ``cu.datasets.dual_stage_hdd(sampled=True)`` (exact ZOH discretisation of the full
continuous plant at Ts = π/1.26e5 s with a computation delay Ts/2 of the held input,
eq. M1 of :mod:`ctrl_uncertain.data.measurement`; data up to
20 kHz, Nyquist 20.05 kHz) and on the same batch measured without sampling, in one
run, prints per method the max relative errors over plants of ωn, ζ and b0 per mode
and channel:

- ``unsampled``: ``fit_plant`` on the continuous measurement (the reference);
- ``zoh-aware``: ``fit_plant`` on the sampled batch carrying its
  :class:`~ctrl_uncertain.data.measurement.Measurement` (polish in the z-domain, eqs. Z1-Z4
  of :mod:`ctrl_uncertain.modal.polish`);
- ``ignore-hold``: ``fit_plant(..., delay=τ)`` on the same sampled data without the
  measurement: the current continuous fit, given the known delay (``--fit-delay``:
  ``delay=True``, the fitted delay then absorbs part of the hold; much slower);
- ``ignore-hold circle``: the same with ``polish=False`` (the paper's circle fit + fusion).

Then the paper's Fig. 5 experiment: the identified model refined pointwise
(``refine_pointwise``, weight 1/|F|) against the data (known delay removed), ``J^p_mr``
(eq. 13) and the RMS relative fit error above 0.7 x Nyquist, and the change the
refinement makes to the model there (large = the refinement bends the model to follow the
hold's distortion: spurious dynamics), on sampled data of the listed modes only (+ noise;
the models then hold every mode of the data, so only the hold differs) and on the full
sampled data (where the unlisted, aliased modes also count):

- before: the continuous circle-fit model fitted ignoring the hold (the paper's Fig. 5);
- after: the ZOH-aware continuous model, sampled exactly with its computation delay
  (``c2d_delay``, eq. M1 of :mod:`ctrl_uncertain.data.measurement`: the fraction of a
  sample inside the hold), against the raw data;
- after+nuis: the same with the polish's nuisance terms (which stand in for the unlisted
  and aliased modes) kept as extra states.

Design at the sample rate (``--design``): on the 15-plant batch measured through the
sampled loop (``dual_stage_hdd(15, seed=0, sampled=True)``: Ts = pi/1.26e5 s, computation
delay Ts/2), the ZOH-aware identified plants give ``UncertainStateSpace.from_models(...,
n_params=3)``; then

- the error of the first-order affine discretisation (``c2d_uncertain``) against the exact
  one at every vertex and 1,000 samples (``discretization_error``);
- designs, each evaluated on the *same exactly sampled* plants (``sampled_h2_analysis``:
  exact ZOH + delay of the continuous model at the 8 vertices and 1,000 samples, of every
  identified plant; and of every true plant, its listed modes only and full order with
  the out-of-band modes that alias into the band at this rate): the continuous nominal and
  robust designs (``robust_h2syn`` on the continuous problem, as in
  ``benchmarks/robust_h2.py``) discretised with Tustin, and the same robust design with
  the hold and the delay modelled by a 2nd-order Pade approximant of a Ts delay; the
  discrete nominal (two DAREs) and robust designs (``robust_h2syn`` on the sampled
  problem, scenarios exactly sampled), with a feedthrough D_K (u_k from y_k; the
  computation delay is in the plant) and strictly proper (u_k from y_(k-1)); ratios
  discrete / Tustin, and the frequency of the largest closed-loop pole at δ = 0.

BLAS is limited to one thread in the design part (threadpoolctl): the matrices are small,
and on a shared machine threads only add overhead.  Times are printed, never gated on.
"""

from __future__ import annotations

import argparse
import time
import warnings

import control
import numpy as np
import scipy.linalg

import ctrl_uncertain as cu
from ctrl_uncertain.data.measurement import Measurement, zoh_response
from ctrl_uncertain.modal.fit import fit_plant
from ctrl_uncertain.reduction.pointwise import refine_pointwise

WEAK = ("torsion2", 1)


def mode_errors(models, truth) -> dict:
    """Max relative errors per mode: {name: {"wn", "zeta", "b0": {input: err}}}."""
    out: dict = {}
    for p, model in enumerate(models):
        for mode in model.modes:
            true = truth.plants[p].mode(mode.name)
            e = out.setdefault(mode.name, {"wn": 0.0, "zeta": 0.0, "b0": {}})
            if mode.kind == "resonant":
                e["wn"] = max(e["wn"], abs(mode.wn / true.wn - 1))
                e["zeta"] = max(e["zeta"], abs(mode.zeta / true.zeta - 1))
            for i, j in zip(*np.nonzero(true.residues), strict=True):
                rel = abs(mode.residues[i, j] / true.residues[i, j] - 1)
                e["b0"][j] = max(e["b0"].get(j, 0.0), rel)
    return out


def summary(err: dict) -> dict:
    """Worst ωn, ζ, b0 over the resonant modes, b0 without / with the weak PZT torsion2."""
    res = [v for k, v in err.items() if k != "rigid"]
    strong_b0 = [b for k, v in err.items() for j, b in v["b0"].items() if (k, j) != WEAK]
    return {
        "wn": max(v["wn"] for v in res),
        "zeta": max(v["zeta"] for v in res),
        "b0": max(strong_b0),
        "b0_weak": err[WEAK[0]]["b0"].get(WEAK[1], np.nan),
    }


def fit_all(batch, modes, **kwargs):
    """``fit_plant`` for every plant; returns (models, seconds, warnings)."""
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        models = [fit_plant(batch, p, modes, **kwargs)[0] for p in range(batch.n_plants)]
    return models, time.perf_counter() - t0, caught


def refine_metrics(sys, omega, frf, nyquist) -> dict:
    """Pointwise refinement (weight 1/|F|) and the fit above 0.7 x Nyquist.

    ``sys`` continuous (evaluated at jω) or discrete (at e^{jω dt}); ``frf`` (ny, nu, L).
    """
    res = refine_pointwise(sys, control.frd(frf, omega), weight="inverse")
    hi = omega > 0.7 * nyquist
    x = np.exp(1j * omega * sys.dt) if sys.isdtime(strict=True) else 1j * omega

    def resp(s):
        return s(x)

    before, after = resp(sys), resp(res.sys)
    fit_before = np.sqrt(np.mean(np.abs(before[..., hi] / frf[..., hi] - 1) ** 2))
    fit_after = np.sqrt(np.mean(np.abs(after[..., hi] / frf[..., hi] - 1) ** 2))
    change = np.sqrt(np.mean(np.abs(after[..., hi] / before[..., hi] - 1) ** 2))
    return {
        "J0": float(res.cost[0]),
        "J": float(res.cost[-1]),
        "fit_hi_start": float(fit_before),
        "fit_hi": float(fit_after),
        "change_hi": float(change),
    }


def _fits(batch, truth, modes, labels, fit_delay):
    """The identification variants on one sampled batch (and its measurement)."""
    meas = Measurement(truth.sample_time, delay=truth.delay)
    with_meas = cu.FRFBatch(
        batch.omega,
        batch.frf,
        batch.inputs,
        batch.outputs,
        batch.plants,
        measurement=meas,
    )
    # the same data without the measurement (dual_stage_hdd(sampled=True) attaches it):
    # otherwise fit_plant would model the hold and the "ignore" rows would not ignore it
    plain = cu.FRFBatch(batch.omega, batch.frf, batch.inputs, batch.outputs, batch.plants)
    variants = {
        "zoh-aware": (with_meas, {}),
        "ignore-hold": (plain, {"delay": True if fit_delay else truth.delay}),
        "ignore-hold circle": (plain, {"delay": truth.delay, "polish": False}),
    }
    out = {}
    for label in labels:
        data, kw = variants[label]
        models, secs, caught = fit_all(data, modes, **kw)
        out[label] = {
            "models": models,
            "errors": mode_errors(models, truth),
            "seconds": secs,
            "n_warnings": len(caught),
        }
        print_row(label, out[label])
    return out


def print_row(label, res):
    s = summary(res["errors"])
    print(
        f"{label:19s} {s['wn']:9.2e} {s['zeta']:9.2e} {s['b0']:9.2e} {s['b0_weak']:9.2e} "
        f"{res['seconds']:7.1f}s {res['n_warnings']}",
        flush=True,
    )


def with_nuisance(model) -> control.StateSpace:
    """The model's modes plus its fitting-only nuisance terms ``(a s + b)/den`` and their
    constant: everything the polish fitted (for sampled data, the terms standing in for
    the out-of-band and aliased modes)."""
    sys = model.to_statespace()
    a, b, c = [sys.A], [sys.B], [sys.C]
    ny, nu = sys.noutputs, sys.ninputs
    for term in model.nuisance:
        w, z = term.wn, term.zeta
        na, nb = term.numerator
        bk, ck = np.zeros((2, nu)), np.zeros((ny, 2))
        bk[:, term.channel[1]] = [na, nb - 2 * z * w * na]  # (a s + b)/den with C = [1, 0]
        ck[term.channel[0], 0] = 1.0
        a.append(np.array([[0.0, 1.0], [-(w**2), -2 * z * w]]))
        b.append(bk)
        c.append(ck)
    d = model.nuisance_feedthrough if model.nuisance_feedthrough is not None else sys.D
    return control.ss(scipy.linalg.block_diag(*a), np.vstack(b), np.hstack(c), d)


def print_refine(title, fits, batch, truth):
    print(f"\npointwise refinement (weight 1/|F|) on {title}; above 0.7 x Nyquist, RMS relative:")
    print(f"{'':13s} {'J0':>10s} {'J':>10s} {'fit0':>9s} {'fit':>9s} {'change':>9s}")
    nyq = np.pi / truth.sample_time
    from ctrl_uncertain.uncertainty import c2d_delay

    ts, tau = truth.sample_time, truth.delay
    for p in range(batch.n_plants):
        frf = batch.frf[p] * np.exp(1j * batch.omega * tau)
        before = fits["ignore-hold circle"]["models"][p].to_statespace()
        mz = fits["zoh-aware"]["models"][p]
        # the ZOH-aware model sampled exactly with its delay (eq. M1; a fractional delay
        # sits inside the hold, so it is compared with the raw data, delay included)
        after = c2d_delay(mz.to_statespace(), ts, tau)
        rows = [("before", before, frf), ("after", after, batch.frf[p])]
        if mz.nuisance:
            rows.append(("after+nuis", c2d_delay(with_nuisance(mz), ts, tau), batch.frf[p]))
        for label, sys, data in rows:
            m = refine_metrics(sys, batch.omega, data, nyq)
            print(
                f"{label:10s} {p:2d} {m['J0']:10.3e} {m['J']:10.3e} {m['fit_hi_start']:9.3e} "
                f"{m['fit_hi']:9.3e} {m['change_hi']:9.3e}",
                flush=True,
            )


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--plants", type=int, default=2)
    parser.add_argument("--noise", type=float, default=0.005)
    parser.add_argument("--seed", type=int, default=5)
    parser.add_argument("--fit-delay", action="store_true", help="ignore-hold fits the delay")
    parser.add_argument("--skip-ignore-polish", action="store_true")
    parser.add_argument("--design", action="store_true", help="also the design comparison")
    parser.add_argument("--design-only", action="store_true", help="only the design part")
    parser.add_argument("--quick", action="store_true", help="design part: fewer iterations")
    parser.add_argument("--multirate-only", action="store_true", help="only the multirate times")
    args = parser.parse_args(argv)
    if args.multirate_only:
        multirate(args)
        return
    if not args.design_only:
        identification(args)
    if args.design or args.design_only:
        design(quick=args.quick)


def identification(args) -> None:
    """Issue 9 items 2 and 5 (identification half): see the module docstring."""
    modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    n, noise, seed = args.plants, args.noise, args.seed
    print(f"dual_stage_hdd: {n} plants, noise {noise}, seed {seed}")
    hdr = f"{'method':19s} {'wn':>9s} {'zeta':>9s} {'b0':>9s} {'b0 weak':>9s} {'time':>8s} warn"
    print(hdr)
    plain, truth_c = cu.datasets.dual_stage_hdd(n, noise=noise, seed=seed)
    models, secs, caught = fit_all(plain, modes)
    ref = {
        "models": models,
        "errors": mode_errors(models, truth_c),
        "seconds": secs,
        "n_warnings": len(caught),
    }
    print_row("unsampled", ref)
    sampled, truth = cu.datasets.dual_stage_hdd(n, noise=noise, seed=seed, sampled=True)
    labels = ["zoh-aware", "ignore-hold circle"]
    if not args.skip_ignore_polish:
        labels.insert(1, "ignore-hold")
    fits = _fits(sampled, truth, modes, labels, args.fit_delay)
    ref_s = summary(ref["errors"])
    for label in labels:
        s = summary(fits[label]["errors"])
        ratio = "  ".join(f"{k} {s[k] / ref_s[k]:.3g}" for k in s)
        print(f"ratio {label} / unsampled: {ratio}")
    print(
        "\nper mode (max over plants): wn zeta b0[vcm]/b0[pzt]; unsampled | " + " | ".join(labels)
    )
    for name in ref["errors"]:
        row = []
        for res in [ref] + [fits[k] for k in labels]:
            e = res["errors"][name]
            b0 = "/".join(f"{v:.1e}" for v in e["b0"].values())
            row.append(f"{e['wn']:.1e} {e['zeta']:.1e} {b0}")
        print(f"  {name:9s} " + " | ".join(row))
    print_refine("the full sampled data", fits, sampled, truth)
    # sampled data of the listed modes only: the models hold every mode, only the hold differs
    meas = Measurement(truth.sample_time, delay=truth.delay)
    rng = np.random.default_rng(seed + 1000)
    clean = np.stack(
        [zoh_response(p.statespace(listed_only=True), sampled.omega, meas) for p in truth.plants]
    )
    e = (rng.standard_normal(clean.shape) + 1j * rng.standard_normal(clean.shape)) / np.sqrt(2)
    listed = cu.FRFBatch(
        sampled.omega, clean * (1 + noise * e), sampled.inputs, sampled.outputs, sampled.plants
    )
    print("\nlisted-modes-only sampled data:")
    print(hdr)
    fits_l = _fits(listed, truth, modes, ["zoh-aware", "ignore-hold circle"], False)
    print_refine("listed-modes-only sampled data", fits_l, listed, truth)
    multirate(args)


def multirate(args) -> None:
    """Issue 18 item 4: multirate-hold fits (hold_divisions=4) beside single-rate ones.

    Identification time per plant (CPU, BLAS on one thread as in ``fit_modal``'s
    workers) on the same plants through a plain ZOH and a multirate hold, 4000 lines;
    on ``dual_stage_hdd`` and on the hard family. Target: multirate within 2x.
    """
    from threadpoolctl import threadpool_limits

    print("\nmultirate hold (N = 4) against single rate (N = 1), CPU s per plant:")
    print(f"{'data':26s} {'N=1':>8s} {'N=4':>8s} {'ratio':>7s}")
    n, noise, seed = args.plants, args.noise, args.seed
    cases = [("dual_stage_hdd", None), ("hard_dual_stage_hdd", 0)]
    for name, _ in cases:
        secs = []
        for hold in (1, 4):
            if name == "dual_stage_hdd":
                batch, _t = cu.datasets.dual_stage_hdd(
                    n, noise=noise, seed=seed, sampled=True, hold_divisions=hold
                )
                modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
            else:
                batch, _t, table = cu.datasets.hard_dual_stage_hdd(
                    n, noise=noise, seed=seed, sampled=True, hold_divisions=hold
                )
                modes = [cu.ModeSpec(**m) for m in table]
            with threadpool_limits(1), warnings.catch_warnings():
                warnings.simplefilter("ignore")
                t0 = time.process_time()
                for p in range(batch.n_plants):
                    fit_plant(batch, p, modes)
                secs.append((time.process_time() - t0) / batch.n_plants)
        print(f"{name:26s} {secs[0]:8.2f} {secs[1]:8.2f} {secs[1] / secs[0]:7.2f}", flush=True)


# ------------------------------------------------------------------------------ design
def _true_h2(sp, plants, K) -> np.ndarray:
    """Closed-loop discrete H2 of K on full-order continuous plants, each sampled exactly."""
    from ctrl_uncertain.robust import closed_loop_points, points_h2, track_following_problem
    from ctrl_uncertain.uncertainty import c2d_delay

    out = []
    for g in plants:
        Pd, nm, nc = track_following_problem(c2d_delay(g, sp.Ts, sp.delay), sp.weights)
        nom, n = Pd.nominal, Pd.nominal.nstates
        S = np.block([[nom.A, nom.B], [nom.C, nom.D]])[None]
        h, _ = points_h2(closed_loop_points(S, n, K, nm, nc), n + K.nstates, sp.Ts)
        out.append(float(h[0]))
    return np.array(out)


def _fmt(x: float) -> str:
    return "unstable" if not np.isfinite(x) else f"{x:9.3f}"


def _pade_plant(uss, delay: float, order: int = 2):
    """``G(s)`` behind a Pade approximant of ``delay`` on each input (labels kept)."""
    from ctrl_uncertain.robust import append, series

    num, den = control.pade(delay, order)
    pd = control.ss(control.tf(num, den))
    blk = append(pd, pd).nominal
    blk = control.ss(blk.A, blk.B, blk.C, blk.D, inputs=list(uss.nominal.input_labels))
    return series(blk, uss)


def _top_pole_hz(sp, K) -> float:
    """Frequency (Hz) of the largest-modulus pole of the nominal sampled closed loop."""
    from ctrl_uncertain.robust import closed_loop_points

    S = closed_loop_points(sp.matrices(np.zeros((1, sp.plant.n_params))), sp.P.shape[0], K, 1, 2)
    n = sp.P.shape[0] + K.nstates
    ev = np.linalg.eigvals(S[0, :n, :n])
    return float(abs(np.angle(ev[np.argmax(np.abs(ev))])) / sp.Ts / (2 * np.pi))


def design(quick: bool = False) -> None:
    """Issue 9 items 4-5 (design half): see the module docstring."""
    from threadpoolctl import threadpool_limits

    from ctrl_uncertain.robust import (
        nominal_h2syn,
        robust_h2syn,
        sampled_h2_analysis,
        sampled_problem,
        track_following_problem,
    )

    n_an = 200 if quick else 1000
    iters = 15 if quick else 30
    warnings.simplefilter("ignore", UserWarning)
    with threadpool_limits(limits=1, user_api="blas"):
        t0 = time.perf_counter()
        batch, truth = cu.datasets.dual_stage_hdd(n_plants=15, seed=0, sampled=True)
        Ts, tau = batch.measurement.sample_time, batch.measurement.delay
        models = cu.fit_modal(
            batch, cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
        ).statespaces()
        true_full = [p.statespace() for p in truth.plants]
        true_listed = [p.statespace(listed_only=True) for p in truth.plants]
        uss = cu.UncertainStateSpace.from_models(models, n_params=3)
        print(
            f"\ndesign at the sample rate: {len(models)} plants identified (ZOH-aware) in "
            f"{time.perf_counter() - t0:.1f} s; Ts = {Ts:.4g} s (Nyquist {np.pi / Ts:.4g} "
            f"rad/s), delay {tau / Ts:g} Ts, {uss.n_params} parameters"
        )
        t = time.perf_counter()
        err = cu.discretization_error(uss, Ts, tau, n_samples=n_an, seed=0)
        print(f"affine discretisation vs exact ({time.perf_counter() - t:.1f} s):")
        print("  " + err.summary().replace("\n", "\n  "))
        sp = sampled_problem(uss, Ts, tau)
        Pc, nm, nc = track_following_problem(uss)
        kw = {"max_iter": iters, "n_samples": 100, "analysis_samples": n_an, "bound": False}
        designs, times = {}, {}
        t = time.perf_counter()
        rc = robust_h2syn(Pc, nm, nc, **kw)
        times["cont"] = time.perf_counter() - t
        designs["cont nominal -> Tustin"] = control.c2d(rc.K_nominal, Ts, method="tustin")
        designs["cont robust -> Tustin"] = control.c2d(rc.K, Ts, method="tustin")
        t = time.perf_counter()
        Pp, _, _ = track_following_problem(_pade_plant(uss, Ts / 2 + tau))
        rp = robust_h2syn(Pp, nm, nc, **kw)
        times["pade"] = time.perf_counter() - t
        designs["cont+Pade robust -> Tustin"] = control.c2d(rp.K, Ts, method="tustin")
        affine = {}
        for ft, tag in ((True, "D_K"), (False, "strictly proper")):
            t = time.perf_counter()
            designs[f"disc nominal ({tag})"] = nominal_h2syn(sp.P, nm, nc, feedthrough=ft)
            rd = robust_h2syn(sp.P, nm, nc, feedthrough=ft, scenarios=sp.matrices, **kw)
            times[tag] = time.perf_counter() - t
            designs[f"disc robust ({tag})"] = rd.K
            affine[tag] = rd.analysis
            print(
                f"discrete design ({tag}): {times[tag]:.1f} s, stages {rd.history['stage_alpha']}"
            )
        print(
            f"continuous robust design: {times['cont']:.1f} s (stages {rc.history['stage_alpha']})"
        )
        print(f"continuous + Pade robust design: {times['pade']:.1f} s")
        rows = {}
        for name, K in designs.items():
            t = time.perf_counter()
            a = sampled_h2_analysis(sp, K, n_samples=n_an, seed=1, models=models)
            rho = max(a.nominal_radius, *a.vertex_radius, *a.sample_radius, *a.model_radius)
            rows[name] = {
                "nominal": a.nominal,
                "vertex": a.worst_vertex,
                "sample": a.worst_sample,
                "identified": a.worst_model,
                "true listed": float(np.max(_true_h2(sp, true_listed, K))),
                "true full": float(np.max(_true_h2(sp, true_full, K))),
                "rho": rho,
                "f_top": _top_pole_hz(sp, K),
                "stable": a.stable,
                "t_eval": time.perf_counter() - t,
            }
    cols = ("nominal", "vertex", "sample", "identified", "true listed", "true full")
    print(
        f"\nclosed-loop discrete H2 on exactly sampled plants (ZOH + {tau / Ts:g} Ts delay), "
        f"worst over: 8 vertices, {n_an} samples, {len(models)} identified plants, "
        f"{len(true_full)} true plants (listed modes / full order); 'max rho' and "
        "'stable' over nominal, vertices, samples and identified plants; 'f top' the "
        "frequency of the largest nominal closed-loop pole"
    )
    hdr = f"{'design':28s} " + " ".join(f"{c:>11s}" for c in cols)
    print(hdr + f" {'max rho':>8s} {'f top Hz':>8s} {'stable':>6s} {'t_eval':>7s}")
    print("-" * (len(hdr) + 34))
    for name, r in rows.items():
        vals = " ".join(f"{_fmt(r[c]):>11s}" for c in cols)
        print(
            f"{name:28s} {vals} {r['rho']:8.5f} {r['f_top']:8.0f} {str(r['stable']):>6s} "
            f"{r['t_eval']:6.1f}s"
        )
    print("\nratios discrete robust / Tustin (continuous robust design):")
    ref = rows["cont robust -> Tustin"]
    for tag in ("D_K", "strictly proper"):
        r = rows[f"disc robust ({tag})"]
        txt = "  ".join(
            f"{c} {r[c] / ref[c]:.3f}" if np.isfinite(ref[c]) else f"{c} (Tustin unstable)"
            for c in cols
        )
        print(f"  {tag:16s} {txt}")
    print("\naffine model vs exactly sampled plants, discrete robust designs (worst vertex):")
    for tag, an in affine.items():
        print(
            f"  {tag:16s} affine {an.worst_vertex[0]:.4f}  exact "
            f"{rows[f'disc robust ({tag})']['vertex']:.4f}"
        )
    print(f"design part total {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
