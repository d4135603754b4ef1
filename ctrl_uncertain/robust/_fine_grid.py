"""Intersample (fine-grid) position rows of a sampled plant, for the 3σ criterion.

Between two samples the hold keeps the commands, so the plant output at ``kT + τ``
(``0 ≤ τ < T``) is exactly linear in the sampled state and the commands: with the delay
``m T + ε`` (:mod:`ctrl_uncertain.uncertainty.discretize`) the command applied at
``kT + s`` is ``u_{k−m−1}`` for ``s < ε`` and ``u_{k−m}`` after, so::

    x(kT + τ) = Φ(τ) x_k + Γ₀(τ) u_{k−m} + Γ₁(τ) u_{k−m−1},
    Φ(τ) = e^{Aτ},  Γ₀(τ) = Γ(τ − ε)⁺,  Γ₁(τ) = Γ(τ) − Γ₀(τ),   ((τ − ε)⁺ = max(τ − ε, 0))

— the ZOH formulas of the sampled plant with ``T`` replaced by ``τ`` (``Γ(t) = ∫₀ᵗ e^{As}
ds B``, one exponential of ``[[A, B], [0, 0]] t``) — and ``e(kT + τ) = C x(kT + τ) + D
u_applied``.  In the sampled plant's coordinates (``x`` and the chain of past commands,
input ``u_k``) this is a row ``[C_τ, D_τ]``.  Averaging ``E e²`` over ``N`` points
``τ_j = jT/N`` approximates the mean square of the continuous position over time
(rectangle rule; :func:`~ctrl_uncertain.robust.sampled_pes` computes it exactly), so the
``N`` rows weighted ``1/√N`` in place of the sample's row make the discrete H2 norm an
intersample-aware criterion (a fine-grid, or lifted, output of the hold-equivalent loop).

The affine model's rows use the exact first-order derivatives in δ (Fréchet derivatives
of the same exponentials, as :func:`~ctrl_uncertain.uncertainty.c2d_uncertain`).
"""

from __future__ import annotations

import dataclasses

import control
import numpy as np
import scipy.linalg as sla

from ..uncertainty.discretize import (
    _check_sampling,
    _delays_d,
    _expm_derivative,
    _model_scaling,
)
from ..zoh_delay import _assemble, _augmented, _expm_scaled
from .problem import _channel, _check_disturbances, _check_weights, _filters


def _parts_at(EM_tau, EM_shift, eps: float, tau: float, n: int):
    """``(Φ(τ), Γ₀(τ), Γ₁(τ))`` from ``exp(Mτ)`` and ``exp(M(τ − ε))`` (None if τ ≤ ε)."""
    Phi, G = EM_tau[:, :n, :n], EM_tau[:, :n, n:]
    if eps == 0:
        return Phi, G, None
    if EM_shift is None:  # τ ≤ ε: the old command all along
        return Phi, np.zeros_like(G), G
    G0 = EM_shift[:, :n, n:]
    return Phi, G0, G - G0


def _row(Phi, G0, G1, C, D, m: int, late_d: bool, tau: float, eps: float):
    """``[C_τ, D_τ]`` (stack, one output row) over ``(x, chain; u_k)``."""
    if late_d and G1 is None:  # D z⁻¹: the chain holds u_{k−m−1} too
        G1 = np.zeros_like(G0)
    S = _assemble(Phi, G0, G1, C, 0 * D, m, const=False)
    n = Phi.shape[1]
    nd = S.shape[1] - C.shape[1]
    out = np.einsum("pij,pjk->pik", C, S[:, :n, :])  # C x(kT + τ)
    # the feedthrough acts on the command applied at kT + τ
    old = (eps > 0 and tau < eps) or (late_d and tau == 0)
    Dcol = np.zeros_like(out)
    j = m + 1 if old else m
    if j == 0:
        Dcol[:, :, nd:] = D
    else:
        nu = D.shape[2]
        Dcol[:, :, n + (j - 1) * nu : n + j * nu] = D
    return out + Dcol


def fine_rows(
    S: np.ndarray, n: int, Ts: float, m: int, eps: float, late_d: bool, n_grid: int, s
) -> np.ndarray:
    """Rows ``[C_τj, D_τj]`` of continuous packed plants ``S`` (N, n + 1, n + nu).

    Returns an array (N, n_grid, nd + nu) in the sampled plant's coordinates.
    """
    M = _augmented(S, n)
    C, D = S[:, n:, :n], S[:, n:, n:]
    # e^{Mτ_j} = (e^{MΔ})^j with Δ = T/N: one exponential and one product per point
    # (N exponentials before, 5–8x the time); the products run on the balanced
    # T⁻¹ M T (T = diag(s)), where the entries are of one size, and are mapped back
    back = s[:, None] / s[None, :]
    step = _expm_scaled(M, Ts / n_grid, s) / back
    EM_bal, EMs_bal = np.broadcast_to(np.eye(M.shape[1]), M.shape), None
    rows = []
    for j in range(n_grid):
        tau = j * Ts / n_grid
        if j:
            EM_bal = EM_bal @ step
        if eps > 0 and tau > eps:  # e^{M(τ_j − ε)}: from its first point on, the same step
            EMs_bal = _expm_scaled(M, tau - eps, s) / back if EMs_bal is None else EMs_bal @ step
        EM = EM_bal * back
        EMs = None if EMs_bal is None else EMs_bal * back
        Phi, G0, G1 = _parts_at(EM, EMs, eps, tau, n)
        rows.append(_row(Phi, G0, G1, C, D, m, late_d, tau, eps)[:, 0])
    return np.stack(rows, axis=1)


def fine_rows_basis(
    S0: np.ndarray, basis, n: int, Ts: float, m: int, eps: float, late_d: bool, n_grid: int, s
) -> np.ndarray:
    """First-order derivatives of :func:`fine_rows` along each basis matrix, (K, n_grid, ·).

    ``C_τ = C X(τ)`` with ``X`` the ZOH blocks: ``dC_τ = C_i X + C₀ dX`` (product rule),
    ``dX`` from Fréchet derivatives of the exponentials; ``dD_τ = D_i``.
    """
    M0 = _augmented(S0, n)[0]
    Mi = _augmented(basis, n)
    K = basis.shape[0]
    C0 = S0[:, n:, :n]
    Ci, Di = basis[:, n:, :n], basis[:, n:, n:]
    rows = []
    for j in range(n_grid):
        tau = j * Ts / n_grid
        E0 = _expm_scaled(M0[None], tau, s)
        E0s = _expm_scaled(M0[None], tau - eps, s) if eps > 0 and tau > eps else None
        L = _expm_derivative(M0, Mi, tau, s, order=1)
        Ls = _expm_derivative(M0, Mi, tau - eps, s, order=1) if E0s is not None else None
        X0 = _parts_at(E0, E0s, eps, tau, n)
        dX = _parts_at(L, Ls, eps, tau, n)
        X0 = tuple(None if x is None else np.repeat(x, K, axis=0) for x in X0)
        a = _row(*X0, Ci, np.zeros_like(Di), m, late_d, tau, eps)
        b = _row(*dX, np.repeat(C0, K, axis=0), np.zeros_like(Di), m, late_d, tau, eps)
        d = _row(*X0, np.zeros_like(Ci), Di, m, late_d, tau, eps)
        rows.append((a + b + d)[:, 0])
    return np.stack(rows, axis=1)


def insert_rows(S: np.ndarray, rows: np.ndarray, layout: dict, certain: bool = True) -> np.ndarray:
    """Packed problems with their ``z_pes`` row replaced by the ``N`` fine-grid rows.

    ``S`` (N, nP + ny, nP + nu) packed generalised plants (or basis matrices, the map is
    linear), ``rows`` (N, G, nd + 2) from :func:`fine_rows` (or its basis).  Row ``j``
    is ``w_e/√G [C_τj (plant states), disturbances at the sample, D_τj (controls)]``;
    a VCM-input disturbance ``f = C_f x_f`` enters like the VCM command (as in the
    sampled problem), through ``D_τj[vcm] C_f``; a position disturbance evolves as its
    filter under the sampled problem's held noise, ``C_f (e^{A_f τ} x_f + Γ_f(τ) w/√T)``
    (``certain=False``, basis matrices: these certain terms are left out).
    """
    nP, nd, we = layout["nP"], layout["nd"], layout["error_weight"]
    iv, ip = layout["iv"], layout["ip"]
    G = rows.shape[1]
    root = np.sqrt(G)
    new = np.repeat(S[:, nP : nP + 1, :], G, axis=1) / root
    new[:, :, :nd] = we * rows[:, :, :nd] / root
    new[:, :, -2:] = we * rows[:, :, [nd + iv, nd + ip]] / root
    for cols, Cf in layout["vcm_filters"]:
        new[:, :, cols] = we * rows[:, :, nd + iv][..., None] * Cf[None, None, :] / root
    for cols, wcols, M, Cf in layout["position_filters"] if certain else ():
        m, Ts = len(cols), layout["Ts"]
        for j in range(G):
            E = sla.expm(M * (j * Ts / G))
            new[:, j, cols] = we * (Cf @ E[:m, :m]) / root
            new[:, j, wcols] = we * (Cf @ E[:m, m:]) / np.sqrt(Ts) / root
    return np.concatenate([S[:, :nP], new, S[:, nP + 1 :]], axis=1)


def layout(sp) -> dict:
    """Where the fine-grid rows go in the problem's packed matrices (:mod:`._fine_grid`)."""
    weights = _check_weights(sp.weights)
    dists = _check_disturbances(sp.disturbances, weights)
    nd, nP = sp.plant_d.nominal.nstates, sp.P.shape[0]
    vcm, pos, col, wcol = [], [], nd, nP
    for d, (entry, Af, Bf, Cf, _, _) in zip(dists, _filters(dists, sp.Ts), strict=True):
        cols, q = list(range(col, col + Af.shape[0])), Bf.shape[1]
        if entry == "vcm":
            vcm.append((cols, Cf[0]))
        elif entry == "position" and cols:
            # the discrete filter is the ZOH one, inputs scaled 1/√T (same states)
            h = d.filter
            M = np.zeros((len(cols) + q,) * 2)
            M[: len(cols)] = np.hstack([h.A, h.B])
            pos.append((cols, list(range(wcol, wcol + q)), M, np.asarray(h.C, float)[0]))
        col += Af.shape[0]
        wcol += q
    labels = sp.plant.nominal.input_labels
    return {
        "nP": nP,
        "nd": nd,
        "Ts": sp.Ts,
        "error_weight": weights.error_weight,
        "iv": _channel(labels, "vcm", 0),
        "ip": _channel(labels, "pzt", 1),
        "vcm_filters": vcm,
        "position_filters": pos,
    }


def with_fine_rows(sp):
    """``sp`` with the fine-grid ``z_pes`` rows in its affine ``P`` (nominal and basis)."""
    u, P = sp.plant, sp.P
    _, _, m, eps = _check_sampling(sp.Ts, sp.delay)
    s, n, N = _model_scaling(u), u.shape[0], sp.intersample
    S0 = u.matrices(np.zeros((1, u.n_params)))
    lay = layout(sp)
    late = _delays_d(u, eps, sp.delayed_feedthrough)  # as the sampled plant
    nom = P.nominal
    Sn = np.block([[nom.A, nom.B], [nom.C, nom.D]])[None]
    Sn = insert_rows(Sn, fine_rows(S0, n, sp.Ts, m, eps, late, N, s), lay)[0]
    basis = []
    if u.n_params:
        rb = fine_rows_basis(S0, u.basis, n, sp.Ts, m, eps, late, N, s)
        basis = list(insert_rows(np.asarray(P.basis), rb, lay, certain=False))
    nP = P.shape[0]
    outs = [f"z_pes[{j}]" for j in range(N)] + list(nom.output_labels)[1:]
    g = control.ss(Sn[:nP, :nP], Sn[:nP, nP:], Sn[nP:, :nP], Sn[nP:, nP:], nom.dt,
                   inputs=list(nom.input_labels), outputs=outs)  # fmt: skip
    Pf = type(P)(g, basis, names=P.names, ranges=P.ranges)
    return dataclasses.replace(sp, P=Pf)


def fine_problems(sp, out: np.ndarray, Sc: np.ndarray) -> np.ndarray:
    """Exact sampled problems ``out`` of continuous plant points ``Sc`` with fine rows."""
    _, _, m, eps = _check_sampling(sp.Ts, sp.delay)
    s, n = _model_scaling(sp.plant), sp.plant.shape[0]
    late = _delays_d(sp.plant, eps, sp.delayed_feedthrough)  # as the sampled plant
    rows = fine_rows(Sc, n, sp.Ts, m, eps, late, sp.intersample, s)
    return insert_rows(out, rows, layout(sp))
