"""Modal-parameter accuracy against peers on the synthetic dual-stage HDD batch (issue 3).

Peers (not dependencies of the package; install them first)::

    pip install sdypy-EMA scikit-rf

Run::

    python benchmarks/modal_accuracy.py [--plants 15] [--noise 0.005 [0.02 ...]] [--seeds 0]
    python benchmarks/modal_accuracy.py --skip skrf-VF      # VF takes 10-60 s a plant
    python benchmarks/modal_accuracy.py --check-mappings   # noise-free residue->b0 checks

On the same noisy batch, in one run: ``cu.fit_modal`` (fused, with and without the joint
polish; without it is the paper's circle fit), sdypy-EMA LSCF + LSFD (tool's stabilisation
pick and highest-order pick) and scikit-rf VectorFitting. Prints, per method, max relative
errors over plants (|est - true| / |true|) of ωn, ζ and b0 per mode and channel, summary
rows and the ratios peer error / our error. A method that fails to import or crashes is
reported as FAILED with its error; nothing is skipped silently. Times are printed, never
gated on.
"""

from __future__ import annotations

import argparse
import time
import traceback
import warnings
from pathlib import Path

import numpy as np
from _peers import MethodResult, check_mappings, run_lscf, run_vectorfit

import ctrl_uncertain as cu

WEAK = {("torsion2", 0, 1)}  # (mode, output, input): the PZT torsion2 residue on a large constant
_TWO_PI = 2.0 * np.pi


def modes_for(truth=None):
    """The bundled mode table of the synthetic batch (only modes ``truth`` holds, if given)."""
    modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    if truth is not None:
        names = {m.name for m in truth.plants[0].modes}
        modes = [m for m in modes if m.name in names]
    return modes, "modes from dual_stage_hdd_modes.toml"


def run_ours(batch, modes, polish):
    """``cu.fit_modal(batch, modes, fuse=True, polish=polish)`` in the common result form."""
    t0 = time.perf_counter()
    fit = cu.fit_modal(batch, modes, fuse=True, polish=polish, progress=False)
    elapsed = time.perf_counter() - t0
    ny, nu = batch.frf.shape[1:3]
    out = {m.name: {"wn": [], "zeta": [], "b0": []} for m in modes}
    for model in fit.models:
        for mode in model.modes:
            if mode.name in out:
                out[mode.name]["wn"].append(mode.wn)
                out[mode.name]["zeta"].append(mode.zeta)
                out[mode.name]["b0"].append(np.asarray(mode.residues, float).reshape(ny, nu))
    out = {k: {q: np.asarray(v) for q, v in d.items()} for k, d in out.items()}
    name = "ours (polish)" if polish else "ours (circle)"
    return MethodResult(name, out, elapsed)


def safely(label, fn, *args, **kwargs):
    """Run one method; a failure becomes a result carrying the error, printed by the caller.

    Warnings are collected into one note (count and first message) instead of flooding the
    table (fit_modal warns per plant and channel).
    """
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            res = fn(*args, **kwargs)
        res.method = label
        if caught:  # summarised, not dropped: one note with the count and the first message
            first = str(caught[0].message).splitlines()[0]
            res.notes.append(f"{len(caught)} warnings, first: {caught[0].category.__name__}: "
                             f"{first[:160]}")  # fmt: skip
        return res
    except Exception as exc:  # noqa: BLE001 - a crashing peer is a result, reported plainly
        where = traceback.extract_tb(exc.__traceback__)[-1]
        msg = f"{type(exc).__name__}: {exc} (at {Path(where.filename).name}:{where.lineno})"
        if isinstance(exc, ImportError):
            msg += "; install the peers with: pip install sdypy-EMA scikit-rf"
        return MethodResult(label, error=msg)


def errors(res, truth, modes, batch):
    """Per (mode, quantity, channel) arrays over plants of relative errors; NaN -> inf."""
    rows = {}
    for m in modes:
        est = res.modes.get(m.name)
        tms = [p.mode(m.name) for p in truth.plants]
        if est is None or len(est["wn"]) != len(tms):
            est = None
        if tms[0].wn > 0:
            for q in ("wn", "zeta"):
                true = np.array([getattr(t, q) for t in tms])
                rows[(m.name, q, None)] = _rel(None if est is None else est[q], true)
        for i, j in (batch.channel_index(*ch) for ch in m.channels):
            true = np.array([t.residues[i, j] for t in tms])
            if np.all(true != 0):
                rows[(m.name, "b0", (i, j))] = _rel(
                    None if est is None else est["b0"][:, i, j], true
                )
    return rows


def _rel(est, true):
    if est is None:
        return np.full(true.shape, np.inf)
    e = np.abs(np.asarray(est, float) - true) / np.abs(true)
    return np.where(np.isfinite(e), e, np.inf)


def summary(rows, modes):
    """Max errors over plants and over groups of rows."""
    shared = {m.name for m in modes if len(m.channels) > 1}
    groups = {
        "wn  all resonant": lambda k: k[1] == "wn",
        "zeta all resonant": lambda k: k[1] == "zeta",
        "wn  shared (fused)": lambda k: k[1] == "wn" and k[0] in shared,
        "zeta shared (fused)": lambda k: k[1] == "zeta" and k[0] in shared,
        "b0  strong": lambda k: k[1] == "b0" and (k[0], *k[2]) not in WEAK,
        "b0  weak (pzt torsion2)": lambda k: k[1] == "b0" and (k[0], *k[2]) in WEAK,
        "b0  shared (fused)": lambda k: k[1] == "b0" and k[0] in shared,
    }
    out = {}
    for g, sel in groups.items():
        vals = [v.max() for k, v in rows.items() if sel(k)]
        out[g] = max(vals) if vals else np.nan
    return out


def fmt(x, dead="FAILED"):
    return dead if x is None else ("miss" if np.isinf(x) else f"{x:.1e}")


def ratio(peer, ref):
    if peer is None or ref is None:
        return "n/a"
    if np.isinf(peer) or np.isinf(ref):
        return "miss" if np.isinf(peer) else "ours miss"
    return f"{peer / ref:.2g}" if ref > 0 else "inf"


def one_case(plants, noise, seed, skip=()):
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=plants, noise=noise, seed=seed)
    modes, origin = modes_for()
    print(f"\n=== {plants} plants, noise {noise:g}, seed {seed}; {origin}")
    methods = [
        ("ours", "cu.fit_modal(fuse=True, polish=True)", run_ours, (True,), {}),
        ("ours-circle", "cu.fit_modal(fuse=True, polish=False)", run_ours, (False,), {}),
        ("EMA-stab", "sdypy-EMA LSCF(40) + select_closest_poles + LSFD", run_lscf, (),
         {"select": "stab"}),
        ("EMA-o40", "sdypy-EMA LSCF(40), pole nearest band centre at order 40 + LSFD",
         run_lscf, (), {"select": "order"}),
        ("skrf-VF", "scikit-rf VectorFitting, 1 real + 14 complex poles", run_vectorfit, (), {}),
    ]  # fmt: skip
    results = []
    for label, desc, fn, args, kw in methods:
        print(f"{label:<12} {desc}", flush=True)
        if label in skip:
            results.append(MethodResult(label, error="SKIPPED on request (--skip)"))
        else:
            results.append(safely(label, fn, batch, modes, *args, **kw))
    dead = ["skipped" if r.error and r.error.startswith("SKIPPED") else "FAILED" for r in results]
    for r, d in zip(results, dead, strict=True):
        if r.error:
            print(f"{d.upper():<8}{r.method}: {r.error}")
        for n in r.notes:
            print(f"note    {r.method}: {n}")
    errs = [None if r.error else errors(r, truth, modes, batch) for r in results]
    keys = next((list(e) for e in errs if e is not None), [])
    names = [r.method for r in results]
    head = f"{'max rel. error over plants':<28}" + "".join(f"{n:>12}" for n in names)
    print(head + "\n" + "-" * len(head))
    ny, nu = batch.frf.shape[1:3]
    chan = {
        (i, j): batch.inputs[j] if ny == 1 else f"{batch.outputs[i]}/{batch.inputs[j]}"
        for i in range(ny)
        for j in range(nu)
    }
    for k in keys:
        label = f"{k[0]} {k[1]}" + (f" {chan.get(k[2], k[2])}" if k[2] else "")
        print(
            f"{label:<28}"
            + "".join(
                f"{fmt(None if e is None else e[k].max(), d):>12}"
                for e, d in zip(errs, dead, strict=True)
            )
        )
    print("-" * len(head))
    sums = [None if e is None else summary(e, modes) for e in errs]
    for g in next((list(s) for s in sums if s is not None), []):
        cells = [fmt(None if s is None else s[g], d) for s, d in zip(sums, dead, strict=True)]
        print(f"{g:<28}" + "".join(f"{c:>12}" for c in cells))
    cells = [d if r.error else f"{r.elapsed:.2f}" for r, d in zip(results, dead, strict=True)]
    print(f"{'wall time [s]':<28}" + "".join(f"{c:>12}" for c in cells))
    for ref in (0, 1):
        print(f"\n{'ratio peer / ' + names[ref]:<28}" + "".join(f"{n:>12}" for n in names[2:]))
        for g in next((list(s) for s in sums if s is not None), []):
            ours = None if sums[ref] is None else sums[ref][g]
            cells = [ratio(None if s is None else s[g], ours) for s in sums[2:]]
            print(f"{g:<28}" + "".join(f"{c:>12}" for c in cells))


def _noise_free(drop_rigid):
    """Noise-free batch of only the listed modes (+ D); rigid mode removed if asked."""
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=2, noise=0.0)
    keep = [m.listed and not (drop_rigid and m.kind == "rigid") for m in truth.plants[0].modes]
    plants = tuple(
        type(p)(p.name, tuple(m for m, k in zip(p.modes, keep, strict=True) if k), p.feedthrough)
        for p in truth.plants
    )
    truth = type(truth)(plants, truth.inputs, truth.outputs, 0.0, 0)
    frf = truth.frequency_response(batch.omega)
    return cu.FRFBatch(batch.omega, frf, inputs=batch.inputs, outputs=batch.outputs), truth


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", type=int, default=15)
    ap.add_argument("--noise", type=float, nargs="+", default=[0.005])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--skip", nargs="+", default=[], metavar="LABEL", help="e.g. skrf-VF (slow)")
    ap.add_argument("--check-mappings", action="store_true")
    args = ap.parse_args(argv)
    if args.check_mappings:
        for line in check_mappings(_noise_free, lambda b, t: modes_for(t)[0]):
            print(line)
        return
    for noise in args.noise:
        for seed in args.seeds:
            one_case(args.plants, noise, seed, set(args.skip))


if __name__ == "__main__":
    main()
