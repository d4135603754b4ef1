"""Benchmark: data fusion vs balanced truncation + H2 refinement vs IRKA (paper §III-IV).

Run as ``python benchmarks/reduction.py``. The "full" model is an unfused
dual-stage modal model: VCM → y with the rigid body and 4 resonances, PZT → y
with 3 resonances that are also in the VCM response but identified a second
time (copies ~1 % apart in ωn, ~30 % in ζ) → 16 states. The "fused" model has
the shared modes once (10 states), as data fusion (eqs. 7-10) gives. Every
reduced model has 10 states and the rigid-body block of the full model; the
cost is J_mr of eq. 24 against the full model (absolute and relative to
‖G_full, stable‖₂²), with and without frequency weights. IRKA is pyMOR's
``IRKAReductor`` when pyMOR is installed, else a small dense tangential IRKA
defined here; it reduces the stable part and the rigid body is put back.
"""

from __future__ import annotations

import time

import control
import numpy as np
import scipy.linalg as sla

from ctrl_uncertain.linalg import balance_states, time_scale
from ctrl_uncertain.reduction import h2_cost, refine_h2
from ctrl_uncertain.reduction.h2 import h2_norm, marginal_split
from ctrl_uncertain.reduction.truncation import balanced_truncation, hankel_singular_values

ORDER = 10
TWO_PI = 2 * np.pi


def plant_modes():
    """Listed modes (name, wn, zeta, residues (2,)) and feedthrough of one plant."""
    try:
        from ctrl_uncertain.datasets import dual_stage_hdd
    except ImportError:  # the synthetic-data module is not there yet: realistic values
        modes = [
            ("rigid", 0.0, 0.0, np.array([2.0e9, 0.0])),
            ("coil", TWO_PI * 4.4e3, 0.030, np.array([4.0e8, 0.0])),
            ("torsion1", TWO_PI * 6.1e3, 0.015, np.array([-1.2e8, 1.5e9])),
            ("torsion2", TWO_PI * 10.3e3, 0.008, np.array([-3.0e8, 3.0e7])),
            ("sway", TWO_PI * 14.8e3, 0.020, np.array([5.0e8, 4.0e9])),
        ]
        return modes, np.array([[0.0, 0.02]]), "hard-coded parameters"
    _, truth = dual_stage_hdd(n_plants=1, noise=0.0, seed=0)
    plant = truth.plants[0]
    modes = [(m.name, m.wn, m.zeta, np.asarray(m.residues)[0]) for m in plant.modes if m.listed]
    return modes, np.asarray(plant.feedthrough, float), "datasets.dual_stage_hdd truth, plant 0"


def modal_ss(blocks, d):
    n = 2 * len(blocks)
    a, b, c = np.zeros((n, n)), np.zeros((n, 2)), np.zeros((1, n))
    for k, (wn, z, r) in enumerate(blocks):
        i = 2 * k
        a[i : i + 2, i : i + 2] = [[0.0, 1.0], [-(wn**2), -2 * z * wn]]
        b[i + 1] = r
        c[0, i] = 1.0
    return control.ss(a, b, c, d)


def build_models(modes, d):
    """(full unfused 16-state, fused 10-state) models."""
    fused = modal_ss([(wn, z, r) for _, wn, z, r in modes], d)
    blocks = []
    for _, wn, z, r in modes:  # VCM copies, slightly low in ωn and ζ
        shared = r[1] != 0
        f, g = (0.995, 0.85) if shared else (1.0, 1.0)
        blocks.append((wn * f, z * g, np.array([r[0], 0.0])))
    for _, wn, z, r in modes:  # PZT copies of the shared modes, slightly high
        if r[1] != 0:
            blocks.append((wn * 1.005, z * 1.15, np.array([0.0, r[1]])))
    return modal_ss(blocks, d), fused


def _stable_scaled(sys):
    split = marginal_split(sys.A)
    marg, stab = split.parts(sys)
    w0 = time_scale(stab.A)
    dd = balance_states(stab.A / w0)
    a = (stab.A / w0) / dd[:, None] * dd[None, :]
    return marg, a, (stab.B / w0) / dd[:, None], stab.C * dd[None, :], w0


def _irka_loop(a, b, c, ar, br, cr, maxit=300, tol=1e-10):
    """Tangential IRKA on dense matrices, started from (ar, br, cr)."""
    n = a.shape[0]
    sigma_old = None
    for _ in range(maxit):
        lam, x = np.linalg.eig(ar)
        xi = np.linalg.inv(x)
        bdir, cdir = (xi @ br).T, cr @ x  # (nu, r), (ny, r)
        sigma = -lam
        v = np.column_stack(
            [np.linalg.solve(s * np.eye(n) - a, b @ bdir[:, i]) for i, s in enumerate(sigma)]
        )
        w = np.column_stack(
            [np.linalg.solve(s * np.eye(n) - a.T, c.T @ cdir[:, i]) for i, s in enumerate(sigma)]
        )
        # real bases of the conjugate-closed spaces
        v = sla.orth(np.hstack([v.real, v.imag]))[:, : ar.shape[0]]
        w = sla.orth(np.hstack([w.real, w.imag]))[:, : ar.shape[0]]
        e = w.T @ v
        ar, br, cr = np.linalg.solve(e, w.T @ a @ v), np.linalg.solve(e, w.T @ b), c @ v
        if sigma_old is not None:
            ds = np.max(np.abs(np.sort_complex(sigma) - np.sort_complex(sigma_old)))
            if ds <= tol * np.max(np.abs(sigma)):
                break
        sigma_old = sigma
    return ar, br, cr


def _assemble(full, marg, ar, br, cr, w0):
    return control.ss(
        sla.block_diag(marg.A, ar * w0),
        np.vstack([marg.B, br * w0]),
        np.hstack([marg.C, cr]),
        full.D,
    )


def irka(full, start, use_pymor=True):
    """IRKA of the stable part of ``full`` at the order of ``start``, rigid body kept.

    Started from ``start``'s stable part (poles, tangential directions); returns
    ``(model, label)`` or ``(None, label)`` when pyMOR is requested but missing.
    """
    marg, a, b, c, w0 = _stable_scaled(full)
    _, ar0, br0, cr0, w0r = _stable_scaled(start)
    # the reduced stable part expressed in the full model's time scale
    ar0, br0 = ar0 * w0r / w0, br0 * w0r / w0
    if not use_pymor:
        ar, br, cr = _irka_loop(a, b, c, ar0, br0, cr0)
        return _assemble(full, marg, ar, br, cr, w0), "IRKA (dense, this file)"
    try:
        from pymor.core.logger import set_log_levels
        from pymor.models.iosys import LTIModel
        from pymor.reductors.h2 import IRKAReductor
    except ImportError:
        return None, "IRKA (pyMOR not installed)"
    set_log_levels({"pymor": "WARN"})
    fom = LTIModel.from_matrices(a, b, c)
    rom0 = LTIModel.from_matrices(ar0, br0, cr0)
    rom = IRKAReductor(fom).reduce(rom0, tol=1e-10, maxit=300)
    ar, br, cr, _, er = rom.to_matrices(format="dense")
    if er is not None:
        ar, br = np.linalg.solve(er, ar), np.linalg.solve(er, br)
    return _assemble(full, marg, ar, br, cr, w0), "IRKA (pyMOR IRKAReductor)"


def timed(fun, *args, **kwargs):
    t0 = time.perf_counter()
    out = fun(*args, **kwargs)
    return out, time.perf_counter() - t0


def main():
    modes, d, source = plant_modes()
    full, fused = build_models(modes, d)
    marg, stab = marginal_split(full.A).parts(full)
    norm2 = h2_norm(control.ss(stab.A, stab.B, stab.C, 0)) ** 2
    print(f"modes from {source}; full model {full.nstates} states, fused {fused.nstates}")
    print("Hankel singular values of the full model's stable part:")
    print("  " + " ".join(f"{s:.3g}" for s in hankel_singular_values(full)))

    bt, t_bt = timed(balanced_truncation, full, ORDER)
    ref, t_ref = timed(refine_h2, full, bt)
    (ir_sys, ir_label), t_ir = timed(irka, full, bt)
    (dir_sys, dir_label), t_dir = timed(irka, full, bt, use_pymor=False)
    fref, t_fref = timed(refine_h2, full, fused)
    rows = [
        ("full (unfused, reference)", full, 0.0),
        ("data fusion (shared modes once)", fused, 0.0),
        ("  + H2 refinement (A fixed)", fref.sys, t_fref),
        ("balanced truncation (ab09ad)", bt, t_bt),
        ("  + H2 refinement (A fixed)", ref.sys, t_bt + t_ref),
    ]
    for label, sys, t in ((ir_label, ir_sys, t_ir), (dir_label, dir_sys, t_dir)):
        if sys is None:
            continue
        rr, t_r = timed(refine_h2, full, sys)
        rows += [(label, sys, t_bt + t), ("  + H2 refinement (A fixed)", rr.sys, t_bt + t + t_r)]
    j_bt = h2_cost(full, bt)
    print(f"\nunweighted J_mr (eq. 24) against the full model, ‖G_full,s‖² = {norm2:.4g};")
    print("'J truth': the same cost against the true plant (listed modes, exact parameters)")
    head = f"{'model':36s} {'states':>6s} {'J_mr':>11s} {'J/‖G‖²':>9s} {'vs BT':>7s}"
    print(head + f" {'J truth':>11s} {'time s':>7s}")
    for name, sys, t in rows:
        j = h2_cost(full, sys)
        jt = h2_cost(fused, sys)
        print(
            f"{name:36s} {sys.nstates:6d} {j:11.5g} {j / norm2:9.3e} {j / j_bt:7.4f}"
            f" {jt:11.5g} {t:7.3f}"
        )
    print(f"H2 refinement iterations: after BT {ref.n_iter}, after fusion {fref.n_iter}")
    if ir_sys is None:  # no pyMOR: the weighted tables use the dense IRKA twice
        ir_sys, ir_label = dir_sys, dir_label

    weights = {
        "low-pass 1/(1+s/ωc), fc = 1 kHz": control.tf([1.0], [1 / (TWO_PI * 1e3), 1.0]),
        "high-pass s/(s+ωc), fc = 5 kHz": control.tf([1.0, 0.0], [1.0, TWO_PI * 5e3]),
        "band-pass, 5-12 kHz": control.tf(
            [TWO_PI * 12e3, 0.0], [1.0, TWO_PI * 17e3, TWO_PI**2 * 60e6]
        ),
    }
    for wname, wt in weights.items():
        wref = refine_h2(full, bt, weights=wt)
        wir = refine_h2(full, ir_sys, weights=wt)
        cand = [
            ("data fusion", fused),
            ("balanced truncation", bt),
            ("BT + unweighted H2 refinement", ref.sys),
            ("BT + weighted H2 refinement", wref.sys),
            (ir_label, ir_sys),
            ("  + weighted H2 refinement", wir.sys),
            (dir_label, dir_sys),
        ]
        jb = h2_cost(full, bt, weights=wt)
        print(f"\nweighted J_mr, W = {wname}")
        print(f"{'model':36s} {'J_mr(W)':>11s} {'vs BT':>7s} {'J_mr(1)':>11s}")
        for name, sys in cand:
            jw = h2_cost(full, sys, weights=wt)
            print(f"{name:36s} {jw:11.5g} {jw / jb:7.4f} {h2_cost(full, sys):11.5g}")


if __name__ == "__main__":
    main()
