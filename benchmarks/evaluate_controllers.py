"""Judge track-following controllers on the bundled batch with the issue-15 tools.

Run::

    python benchmarks/evaluate_controllers.py [--quick] [--plants 15] [--simulate]

On ``cu.datasets.dual_stage_hdd(15, seed=0, sampled=True)`` (ZOH at Ts = π/1.26e5 s, a
computation delay Ts/2) and the same drives measured in continuous time, in one run:

1. the disturbances the drives are judged with (position unit taken as nm, VCM input V):
   runout at the position (NRRO, 2nd-order low-pass), fan/windage at the position (a
   "measured" Welch PSD, 16 averages, fitted by :func:`fit_spectral_factor`), rotational
   vibration as an acceleration at the head through the identified rigid-body gain, RRO
   (120 Hz spindle, 8 harmonics), white PES noise — chosen here, HDD-like, not the paper's;
2. the designs: today's documented routes on the identified uncertain model
   (``fit_modal`` → ``UncertainStateSpace.from_models(n_params=3)``): the continuous
   ``track_following_problem`` + ``robust_h2syn`` (nominal and robust controller, Tustin),
   the sampled ``sampled_problem`` + discrete ``robust_h2syn`` (feedthrough, exactly
   sampled scenarios; nominal two-DARE and robust); and the classical baseline
   :func:`classical_design` from the measured FRFs and the identified modes;
3. for each, side by side:

   * *data* (model-free, :func:`frf_loop_checks` on the measured sampled FRFs): plants
     Nyquist-unstable, worst GM / PM / max |S|, predicted worst 3σ at the samples;
   * *truth* (the generator's full-order plants, out-of-band modes included, exactly
     sampled with the delay): plants unstable, largest closed-loop |z| and its frequency,
     worst expected 3σ of the continuous position (:func:`sampled_pes`: exact
     intersample covariance + RRO harmonics), at the samples only, and the PZT stroke;
   * *exact FRF*: the same model-free check on the true sampled responses (the modified
     z-transform), to show what the data's model of the delay (``G_zoh e^{−jωτ}``) does
     to a model-free verdict;

4. the continuous-time designs on the continuous data and the continuous true plants
   (closed-loop poles; 3σ from the exact continuous closed loop and the RRO lines);
5. ratios worst-3σ / classical; ``--simulate``: one evaluator result against a long
   time-domain simulation (:func:`simulate_sampled_loop`).

BLAS is limited to one thread (threadpoolctl).  Times are printed, never gated on.
"""

from __future__ import annotations

import argparse
import time
import warnings

import control
import numpy as np
from threadpoolctl import threadpool_limits

import ctrl_uncertain as cu
from ctrl_uncertain.data.measurement import Measurement
from ctrl_uncertain.reduction.h2 import h2_norm
from ctrl_uncertain.robust import (
    Disturbance,
    PeriodicDisturbance,
    TrackFollowingWeights,
    classical_design,
    controller_response,
    frf_loop_checks,
    nominal_h2syn,
    psd_of,
    rigid_body_gain,
    robust_h2syn,
    sampled_pes,
    sampled_problem,
    simulate_sampled_loop,
    track_following_problem,
)
from ctrl_uncertain.uncertainty import c2d_delay

W = 2 * np.pi


def _scaled(H, sigma: float) -> control.StateSpace:
    """``H`` scaled to an output standard deviation ``sigma`` (unit white noise in)."""
    sys = control.ss(H)
    return sys * (sigma / h2_norm(sys))


def disturbances(batch, seed: int = 0) -> list:
    """The judging disturbances (module docstring), in nm and V."""
    s = control.tf("s")
    runout = Disturbance(
        "runout",
        "position",
        _scaled((W * 200) ** 2 / (s**2 + np.sqrt(2) * W * 200 * s + (W * 200) ** 2), 6.0),
        unit="nm",
    )
    # fan/windage: broadband excitation 1-4 kHz plus the arm's 6 kHz response, as a user
    # would measure it: a Welch PSD with 16 averages, then fitted
    fan_true = _scaled(
        s * W * 2500 / (s**2 + 0.8 * W * 2500 * s + (W * 2500) ** 2)
        + 0.3 * s * W * 6100 / (s**2 + 0.06 * W * 6100 * s + (W * 6100) ** 2),
        1.5,
    )
    f = np.geomspace(50.0, 2e4, 600)
    rng = np.random.default_rng(seed)
    measured = psd_of(fan_true, f) * rng.chisquare(32, f.size) / 32
    fan = Disturbance.from_psd(f, measured, "position", "fan", unit="nm")
    # rotational vibration: 0.03 m/s² RMS at the head (3e7 nm/s²), 10-300 Hz
    accel = _scaled(W * 300 * s / ((s + W * 10) * (s + W * 300)), 3e7)
    rv = Disturbance.from_acceleration(accel, float(np.mean(rigid_body_gain(batch))))
    rro = PeriodicDisturbance(120.0, 4.0 / np.arange(1, 9), unit="nm")
    T = batch.measurement.sample_time
    noise = Disturbance.white_noise(2 * T * 1.0**2, unit="nm")  # 1 nm RMS per sample
    return [runout, fan, rv, rro, noise]


def evaluate_sampled(name, K, batch, exact, truth, dists):
    """Data check, exact-FRF check and truth evaluation of a discrete controller."""
    T, tau = batch.measurement.sample_time, batch.measurement.delay
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        data = frf_loop_checks(batch, K, disturbances=dists)
        ex = frf_loop_checks(exact, K)
    t_check = time.perf_counter() - t0
    rho, fz, unstable, res = [], [], 0, []
    for p in truth.plants:
        poles = control.feedback(c2d_delay(p.statespace(), T, tau), K, sign=1).poles()
        i = np.argmax(np.abs(poles))
        rho.append(abs(poles[i]))
        fz.append(abs(np.angle(poles[i])) / T / W)
        unstable += int(np.any(np.abs(poles) > 1))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res.append(sampled_pes(p.statespace(), K, T, tau, dists))
    t_eval = time.perf_counter() - t0 - t_check
    i = int(np.argmax(rho))
    return {
        "design": name,
        "data_unstable": int(np.sum(~data.stable)),
        "gm": data.worst["gain_margin_db"],
        "pm": data.worst["phase_margin_deg"],
        "smax": data.worst["max_sensitivity_db"],
        "data_3s": data.worst["three_sigma"],
        "exact_unstable": int(np.sum(~ex.stable)),
        "true_unstable": unstable,
        "rho": rho[i],
        "f_rho": fz[i],
        "true_3s": max(r.three_sigma for r in res),
        "true_3s_samples": max(r.three_sigma_samples for r in res),
        "stroke_3s": max(r.stroke_three_sigma for r in res),
        "t_check": t_check,
        "t_eval": t_eval,
        "pes": res,
    }


def _continuous_truth_3sigma(g, Kpkg, dists):
    """3σ of e for a continuous loop: exact H2 of the stochastic part + the RRO lines."""
    stoch = [d for d in dists if isinstance(d, Disturbance)]
    P, _, _ = track_following_problem(g, TrackFollowingWeights(stroke=0.0), disturbances=stoch)
    cl = P.nominal.lft(Kpkg)  # LFT convention: u = +K y
    if np.max(cl.poles().real) >= 0:
        return np.inf
    var = h2_norm(control.ss(cl.A, cl.B, cl.C[[0]], np.zeros((1, cl.ninputs)))) ** 2
    for d in dists:
        if isinstance(d, PeriodicDisturbance):
            w = W * d.frequencies_hz
            G = np.stack([np.asarray(g(1j * x)).reshape(1, 2)[0] for x in w])  # (H, 2)
            Kr = controller_response(Kpkg, w)[:, 0, :].T  # (H, 2)
            S = 1.0 / (1.0 - np.sum(G * Kr, axis=1))
            var += float(np.sum(d.amplitudes**2 / 2 * np.abs(S) ** 2))
    return 3.0 * np.sqrt(var)


def evaluate_continuous(name, K, batch, truth, dists):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        data = frf_loop_checks(batch, K, disturbances=dists)
    unstable, threes = 0, []
    for p in truth.plants:
        g = p.statespace()
        poles = control.feedback(g, K, sign=1).poles()
        unstable += int(np.any(poles.real >= 0))
        threes.append(_continuous_truth_3sigma(g, K, dists))
    return {
        "design": name,
        "data_unstable": int(np.sum(~data.stable)),
        "gm": data.worst["gain_margin_db"],
        "pm": data.worst["phase_margin_deg"],
        "smax": data.worst["max_sensitivity_db"],
        "data_3s": data.worst["three_sigma"],
        "true_unstable": unstable,
        "true_3s": float(np.max(threes)),
    }


def _f(x, fmt="8.2f"):
    return f"{'unstable':>8s}" if not np.isfinite(x) else format(x, fmt)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer design iterations")
    ap.add_argument("--plants", type=int, default=15)
    ap.add_argument("--simulate", action="store_true", help="evaluator vs simulation")
    args = ap.parse_args(argv)
    iters = 10 if args.quick else 30
    kw = {"max_iter": iters, "n_samples": 100, "analysis_samples": 200, "bound": False}
    warnings.simplefilter("ignore", UserWarning)
    with threadpool_limits(limits=1, user_api="blas"):
        run(args, kw)


def run(args, kw) -> None:
    t0 = time.perf_counter()
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=args.plants, seed=0, sampled=True)
    Ts, tau = batch.measurement.sample_time, batch.measurement.delay
    modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    fit = cu.fit_modal(batch, modes)
    models = fit.statespaces()
    uss = cu.UncertainStateSpace.from_models(models, n_params=3)
    t_fit = time.perf_counter() - t0
    dists = disturbances(batch)
    print(
        f"{batch.n_plants} drives, sampled at Ts = {Ts:.4g} s (Nyquist {0.5 / Ts:.0f} Hz), "
        f"delay {tau / Ts:g} Ts; identified (ZOH-aware) in {t_fit:.1f} s"
    )
    print("disturbances (position unit nm, VCM input V):")
    for d in dists:
        if isinstance(d, PeriodicDisturbance):
            print(
                f"  {d.name:7s} {d.entry:8s} RMS {np.sqrt(d.variance):7.3g} {d.unit}  "
                f"({d.amplitudes.size} harmonics of {d.spindle_hz:g} Hz)"
            )
        elif d.entry == "noise":
            var = 0.5 * d.psd([1.0])[0] / Ts
            print(f"  {d.name:7s} {d.entry:8s} RMS {np.sqrt(var):7.3g} {d.unit} per sample")
        else:
            print(
                f"  {d.name:7s} {d.entry:8s} RMS {np.sqrt(d.variance):7.3g} {d.unit}  "
                f"(filter order {d.filter.nstates})"
            )

    designs, times = {}, {}
    t = time.perf_counter()
    Pc, nm, nc = track_following_problem(uss)
    rc = robust_h2syn(Pc, nm, nc, **kw)
    times["continuous route"] = time.perf_counter() - t
    Kc = {"cont nominal": rc.K_nominal, "cont robust": rc.K}
    designs["cont nominal -> Tustin"] = control.c2d(rc.K_nominal, Ts, method="tustin")
    designs["cont robust -> Tustin"] = control.c2d(rc.K, Ts, method="tustin")
    t = time.perf_counter()
    sp = sampled_problem(uss, Ts, tau)
    designs["disc nominal (D_K)"] = nominal_h2syn(sp.P, sp.nmeas, sp.ncon, feedthrough=True)
    rd = robust_h2syn(sp.P, sp.nmeas, sp.ncon, feedthrough=True, scenarios=sp.matrices, **kw)
    designs["disc robust (D_K)"] = rd.K
    times["sampled route"] = time.perf_counter() - t
    t = time.perf_counter()
    cl = classical_design(batch, fit, disturbances=dists)
    times["classical"] = time.perf_counter() - t
    designs["classical"] = cl.K
    notches = ", ".join(
        f"{n.source}/{n.path} {n.freq_hz:.0f} Hz {n.depth_db:.0f} dB" for n in cl.notches
    )
    print(
        f"\nclassical: crossover {cl.crossover_hz:.0f} Hz, hand-off {cl.handoff_hz:.0f} Hz, "
        f"notches: {notches}; met targets {cl.met_targets}"
    )
    print("design times: " + ", ".join(f"{k} {v:.1f} s" for k, v in times.items()))

    z = np.exp(1j * batch.omega * Ts)
    frf = np.stack([c2d_delay(p.statespace(), Ts, tau)(z) for p in truth.plants])
    exact = cu.FRFBatch(
        batch.omega, frf, batch.inputs, batch.outputs, measurement=Measurement(Ts, delay=tau)
    )
    rows = [evaluate_sampled(n, K, batch, exact, truth, dists) for n, K in designs.items()]
    print(
        f"\nsampled loop, {batch.n_plants} drives: model-free checks on the measured FRFs "
        "(data), on the true sampled responses (exact) and the true full-order plants "
        "(truth); 3σ in nm, worst plant"
    )
    hdr = (
        f"{'design':24s} {'data unst':>9s} {'GM dB':>6s} {'PM deg':>6s} {'|S| dB':>6s} "
        f"{'data 3σ':>8s} {'exact unst':>10s} {'true unst':>9s} {'max|z|':>7s} "
        f"{'at Hz':>6s} {'true 3σ':>8s} {'3σ smpl':>8s} {'stroke':>8s} {'t eval':>6s}"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(
            f"{r['design']:24s} {r['data_unstable']:9d} {r['gm']:6.2f} {r['pm']:6.1f} "
            f"{r['smax']:6.2f} {_f(r['data_3s'])} {r['exact_unstable']:10d} "
            f"{r['true_unstable']:9d} {r['rho']:7.4f} {r['f_rho']:6.0f} {_f(r['true_3s'])} "
            f"{_f(r['true_3s_samples'])} {_f(r['stroke_3s'])} {r['t_eval']:5.1f}s"
        )
    ref = next(r for r in rows if r["design"] == "classical")
    print("\nratios worst true 3σ / classical baseline:")
    for r in rows:
        ratio = r["true_3s"] / ref["true_3s"] if np.isfinite(r["true_3s"]) else np.inf
        print(f"  {r['design']:24s} {_f(ratio, '8.3f')}")
    c = ref["pes"][0]
    breakdown = ", ".join(f"{k} {3 * np.sqrt(v):.2f}" for k, v in c.variance.items())
    print(
        f"classical on drive 0, 3σ per source (nm): {breakdown}, "
        f"rro {3 * np.sqrt(c.rro_mean_square):.2f}"
    )

    # continuous data and continuous true plants
    cbatch, ctruth = cu.datasets.dual_stage_hdd(n_plants=args.plants, seed=0)
    cfit = cu.fit_modal(cbatch, modes)
    # the same disturbances; the PES noise white with the same PSD level
    cdists = [d for d in dists if d.entry != "noise"] + [Disturbance.white_noise(2 * Ts)]
    t = time.perf_counter()
    ccl = classical_design(cbatch, cfit, disturbances=cdists)
    print(
        f"\ncontinuous classical: crossover {ccl.crossover_hz:.0f} Hz in "
        f"{time.perf_counter() - t:.1f} s; continuous designs on the continuous data "
        "and the continuous true plants (noise: the same PSD level):"
    )
    crow = [
        evaluate_continuous(n, K, cbatch, ctruth, cdists)
        for n, K in {**Kc, "classical (continuous)": ccl.K}.items()
    ]
    hdr = (
        f"{'design':24s} {'data unst':>9s} {'GM dB':>6s} {'PM deg':>6s} {'|S| dB':>6s} "
        f"{'data 3σ':>8s} {'true unst':>9s} {'true 3σ':>8s}"
    )
    print(hdr)
    print("-" * len(hdr))
    for r in crow:
        print(
            f"{r['design']:24s} {r['data_unstable']:9d} {r['gm']:6.2f} {r['pm']:6.1f} "
            f"{r['smax']:6.2f} {_f(r['data_3s'])} {r['true_unstable']:9d} {_f(r['true_3s'])}"
        )

    if args.simulate:
        g = truth.plants[0].statespace()
        t = time.perf_counter()
        sim = simulate_sampled_loop(g, cl.K, Ts, tau, dists, n_samples=400_000, substeps=16)
        print(
            f"\nevaluator vs simulation (classical, drive 0, 400k samples x 16 substeps, "
            f"{time.perf_counter() - t:.0f} s): 3σ {c.three_sigma:.3f} vs "
            f"{sim.three_sigma:.3f} nm (ratio {c.three_sigma / sim.three_sigma:.4f}), at "
            f"the samples {c.three_sigma_samples:.3f} vs {sim.three_sigma_samples:.3f}"
        )
    print(f"\ntotal {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
