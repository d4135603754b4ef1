"""Modal-parameter accuracy on the hard synthetic family, against peers and the floor (issue 14).

Peers (not dependencies of the package; install them first)::

    pip install sdypy-EMA scikit-rf

Run::

    python benchmarks/modal_accuracy.py [--seeds 20] [--plants 2] [--noise 0.005 0.02]
                                        [--variants continuous sampled] [--skip EMA]

On :func:`ctrl_uncertain.datasets.hard_dual_stage_hdd` (a new drive design per seed:
dense, unlisted, near-neighbour, above-band and, sampled, aliased modes; the table lists
only the dominant modes), continuous and through the servo's ZOH at 50.4 kHz, at each
noise level and seed, in one run:

- ``ours``: ``cu.fit_modal(batch, modes)`` (nominal order by whiteness, joint polish with
  nuisance pairs, guards);
- ``circle``: ``cu.fit_modal(batch, modes, polish=False)``, the paper's circle fit;
- ``EMA``: sdypy-EMA LSCF + LSFD given the data as a user would (grid unchanged,
  receptance, the measured range), at its best order: of the orders tried, the one
  whose worst figure is closest to the floor on that seed (an oracle choice, in the
  peer's favour);
- ``floor``: the maximum-likelihood floor: our polish (variable projection, χ² weights
  from the data-only noise) started at the true parameters with the true model form
  (every mode of the plant, listed or not, with its real modal constant; sampled: the
  exact ZOH image of every continuous mode).

Figures per seed: the largest relative error over the plants and the strong modes (the
listed ordinary modes; sampled aliases are reported on their own row) of ωn, ζ and the
listed modal constants b0. Printed: median and worst over seeds per method, the ratios
to the floor, the done-when checks of issue 14, and the identification time per plant
(``fit_modal`` runs with BLAS on one thread, as its workers do; EMA: LSCF to its
highest order plus one LSFD). Times are printed, never gated on; the machine is shared.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
from _peers import run_lscf_orders
from threadpoolctl import threadpool_limits

import ctrl_uncertain as cu
from ctrl_uncertain.data.noise import estimate_noise
from ctrl_uncertain.modal.polish import ModeGroup, polish_plant

FIGURES = ("wn", "zeta", "b0")
ORDERS = (16, 20, 24, 30, 40, 50, 60, 80)


def _estimates_of_fit(fit):
    """name → (wn array, zeta array, residues array (P, ny, nu)) from a ModalFit."""
    out = {}
    for model in fit.models:
        for mode in model.modes:
            e = out.setdefault(mode.name, ([], [], []))
            e[0].append(mode.wn)
            e[1].append(mode.zeta)
            e[2].append(np.asarray(mode.residues, float))
    return {k: tuple(np.array(v) for v in e) for k, e in out.items()}


def _estimates_of_peer(res):
    return {k: (d["wn"], d["zeta"], d["b0"]) for k, d in res.modes.items()}


def floor(batch, truth):
    """The MLE floor: our polish from the true parameters with the true model form."""
    meas = batch.measurement
    out = {}
    for p, plant in enumerate(truth.plants):
        frf = batch.frf[p]
        kw = {}
        if meas is not None and meas.sampled:
            frf = frf * np.exp(1j * batch.omega * meas.delay)
            kw = dict(
                sample_time=meas.sample_time,
                hold_divisions=meas.hold_divisions,
                known_delay=meas.delay,
            )  # its fraction of a hold is in the basis
        chans = [(0, 0), (0, 1)]
        noise = {c: float(estimate_noise(frf[c], batch.omega)) for c in chans}
        groups = [
            ModeGroup(tuple(map(tuple, np.argwhere(m.residues != 0))), m.wn, m.zeta, m.kind)
            for m in plant.modes
        ]
        res = polish_plant(batch.omega, frf, groups, channels=chans, noise=noise, **kw)
        for k, m in enumerate(plant.modes):
            r = np.zeros((1, 2))
            for c, b in res.coefficients[k].items():
                r[c] = b
            e = out.setdefault(m.name, ([], [], []))
            e[0].append(res.wn[k])
            e[1].append(res.zeta[k])
            e[2].append(r)
    return {k: tuple(np.array(v) for v in e) for k, e in out.items()}


def figures(est, truth, modes, which):
    """Largest relative error over plants and the ``which`` modes, per figure."""
    err = {q: 0.0 for q in FIGURES}
    for spec in which:
        e = est.get(spec.name)
        tw = truth.parameters(spec.name, "wn")
        tz = truth.parameters(spec.name, "zeta")
        if e is None or len(e[0]) != tw.size or not np.all(np.isfinite(e[0])):
            return {q: np.inf for q in FIGURES}
        err["wn"] = max(err["wn"], float(np.max(np.abs(e[0] / tw - 1))))
        err["zeta"] = max(err["zeta"], float(np.max(np.abs(e[1] / tz - 1))))
        for ch in spec.channels:
            j = ("vcm", "pzt").index(ch[1])
            tb = truth.parameters(spec.name, "residue", (0, j))
            b = np.abs(e[2][:, 0, j] / tb - 1)
            err["b0"] = max(err["b0"], float(np.max(np.where(np.isfinite(b), b, np.inf))))
    return err


def one_seed(variant, noise, seed, n_plants, skip):
    batch, truth, table = cu.datasets.hard_dual_stage_hdd(
        n_plants=n_plants, noise=noise, seed=seed, sampled=variant == "sampled"
    )
    modes = [cu.ModeSpec(**m) for m in table]
    strong = [m for m in modes if m.kind == "resonant" and not m.alias]
    aliases = [m for m in modes if m.alias]
    row, times, notes = {}, {}, []
    with threadpool_limits(1), warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for label, polish in (("ours", True), ("circle", False)):
            t0 = time.perf_counter()
            fit = cu.fit_modal(batch, modes, polish=polish, progress=False)
            times[label] = (time.perf_counter() - t0) / n_plants
            est = _estimates_of_fit(fit)
            row[label] = figures(est, truth, modes, strong)
            if aliases:
                row[label + " alias"] = figures(est, truth, modes, aliases)
        est = floor(batch, truth)
        row["floor"] = figures(est, truth, modes, strong)
        if aliases:
            row["floor alias"] = figures(est, truth, modes, aliases)
    notes += [str(w.message).splitlines()[0][:120] for w in caught]
    if "EMA" not in skip:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                per_order, times["EMA"] = run_lscf_orders(batch, modes, ORDERS)
            cand = {o: figures(_estimates_of_peer(r), truth, modes, strong)
                    for o, r in per_order.items()}  # fmt: skip
            fl = row["floor"]
            best = min(cand, key=lambda o: max(cand[o][q] / fl[q] for q in FIGURES))
            row["EMA"] = cand[best]
            row["EMA"]["order"] = best
        except ImportError as exc:  # a missing peer is a result, reported plainly
            notes.append(f"EMA FAILED: {exc}; pip install sdypy-EMA")
    return row, times, notes


def _fmt(x):
    return "miss" if not np.isfinite(x) else f"{x:.1e}"


def report(variant, noise, rows, times, notes):
    methods = [m for m in ("ours", "circle", "EMA", "floor") if m in rows[0]]
    print(f"\n=== {variant}, noise {noise:g}, {len(rows)} seeds "
          "(max rel. error over plants and strong modes, per seed)")  # fmt: skip
    head = f"{'method':<14}" + "".join(f"{'med ' + q:>11}" for q in FIGURES)
    head += "".join(f"{'worst ' + q:>12}" for q in FIGURES) + f"{'s/plant':>9}"
    print(head)
    med, worst = {}, {}
    for m in methods + [k for k in rows[0] if k.endswith("alias")]:
        vals = {q: np.array([r[m][q] for r in rows]) for q in FIGURES}
        med[m] = {q: float(np.median(v)) for q, v in vals.items()}
        worst[m] = {q: float(np.max(v)) for q, v in vals.items()}
        t = np.median([tt[m] for tt in times]) if m in times[0] else np.nan
        print(f"{m:<14}" + "".join(f"{_fmt(med[m][q]):>11}" for q in FIGURES)
              + "".join(f"{_fmt(worst[m][q]):>12}" for q in FIGURES)
              + (f"{t:>9.2f}" if np.isfinite(t) else f"{'':>9}"))  # fmt: skip
    if "EMA" in methods:
        orders = [r["EMA"]["order"] for r in rows]
        print(f"EMA best orders: {orders}")
    print(f"{'ratio to floor':<14}" + "".join(f"{'med ' + q:>11}" for q in FIGURES)
          + "".join(f"{'worst ' + q:>12}" for q in FIGURES))  # fmt: skip
    for m in methods[:-1]:
        print(f"{m:<14}" + "".join(f"{med[m][q] / med['floor'][q]:>11.2g}" for q in FIGURES)
              + "".join(f"{worst[m][q] / worst['floor'][q]:>12.2g}" for q in FIGURES))  # fmt: skip
    checks = [
        ("median ωn, ζ within 3x floor", all(med["ours"][q] <= 3 * med["floor"][q]
                                             for q in ("wn", "zeta"))),
        ("median b0 within 5x floor", med["ours"]["b0"] <= 5 * med["floor"]["b0"]),
    ]  # fmt: skip
    if "EMA" in methods:
        checks.append(("worst better than EMA on every figure",
                       all(worst["ours"][q] < worst["EMA"][q] for q in FIGURES)))  # fmt: skip
    bad = [(i, q) for i, r in enumerate(rows) for q in FIGURES if r["ours"][q] > r["circle"][q]]
    checks.append((f"never worse than circle-only ({len(bad)} seed-figures worse)", not bad))
    t_ours = float(np.median([tt["ours"] for tt in times]))
    checks.append((f"time per plant {t_ours:.2f} s <= 1.5 s", t_ours <= 1.5))
    for text, ok in checks:
        print(f"  [{'met' if ok else 'NOT met'}] {text}")
    if notes:
        print(f"  {len(notes)} warnings, e.g.: {notes[0]}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--plants", type=int, default=2)
    ap.add_argument("--noise", type=float, nargs="+", default=[0.005, 0.02])
    ap.add_argument("--variants", nargs="+", default=["continuous", "sampled"])
    ap.add_argument("--skip", nargs="*", default=[], help="e.g. EMA")
    args = ap.parse_args(argv)
    for variant in args.variants:
        for noise in args.noise:
            rows, times, notes = [], [], []
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                row, t, n = one_seed(variant, noise, seed, args.plants, set(args.skip))
                rows.append(row)
                times.append(t)
                notes += n
                print(f"  {variant} {noise:g} seed {seed}: "
                      + " ".join(f"{m} {row[m]['wn']:.1e}/{row[m]['zeta']:.1e}/{row[m]['b0']:.1e}"
                                 for m in ("ours", "circle", "EMA", "floor") if m in row),
                      flush=True)  # fmt: skip
            report(variant, noise, rows, times, notes)


if __name__ == "__main__":
    main()
