"""Move the closed-loop eigenvalues of many scenarios inside a stability degree.

Used by :func:`~ctrl_uncertain.robust.robust_h2syn` when the box-size continuation
grows too slowly to reach the full box: the controller is first made to stabilise the
full box, then its H2 cost is minimised there (the two-phase approach of HIFOO: Burke,
Henrion, Lewis & Overton, *HIFOO — a MATLAB package for fixed-order controller design
and H∞ optimization*, IFAC ROCOND 2006).

Objective
---------
With ``x_i`` the stability measure of eigenvalue ``λ_i`` of a closed loop (``ln |λ_i|``
in discrete time, ``Re λ_i`` in continuous time) and the target degree ``m > 0``::

    φ(K) = Σ_scenarios Σ_i max(0, x_i + m)²

(zero exactly when every scenario has ``x_i ≤ −m``; continuously differentiable where the
eigenvalues are simple).  First-order perturbation of a simple eigenvalue with right and
left eigenvectors ``v``, ``w`` (``wᴴA = λwᴴ``)::

    dλ = wᴴ dA v / (wᴴ v),   d ln|λ| = Re(dλ / λ),   d Re λ = Re(dλ)

so ``∂x_i/∂A = Re(c_i w̄_i v_iᵀ / (w_iᴴ v_i))`` with ``c_i = 1/λ_i`` (discrete) or 1, and
``∂φ/∂A_cl = Σ_i 2 max(0, x_i + m) ∂x_i/∂A``, chained through the controller blocks of
``A_cl`` exactly as the H2 gradients (:mod:`ctrl_uncertain.robust.discrete`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ._scenarios import _bfgs

__all__: list[str] = []


def _closed_a(scen, Ak, Bk, Ck, Dk) -> np.ndarray:
    """The closed-loop ``A`` of every scenario, stacked."""
    if hasattr(scen, "closed_all"):  # continuous scenarios: no D_K
        return scen.closed_all(Ak, Bk, Ck)[0]
    return np.stack([scen.closed(s, Ak, Bk, Ck, Dk)[0] for s in range(scen.size)])


def _chain(scen, s: int, G, Bk, Ck):
    """``∂φ/∂(A_K, B_K, C_K, D_K)`` from ``G = ∂φ/∂A_cl`` of scenario ``s``."""
    n = scen.n
    G11, G12, G21, G22 = G[:n, :n], G[:n, n:], G[n:, :n], G[n:, n:]
    B2, C2, D22 = scen.B2[s], scen.C2[s], scen.D22[s]
    return (
        G22,
        G21 @ C2.T + G22 @ Ck.T @ D22.T,
        B2.T @ G12 + D22.T @ Bk.T @ G22,
        B2.T @ G11 @ C2.T,
    )


def stability_excess(scen, Ak, Bk, Ck, Dk, degree: float, discrete: bool):
    """``φ`` of the module docstring and its gradient ``(gA, gB, gC, gD)``.

    ``Dk`` is ``None`` for no feedthrough (then ``gD`` is zero); ``degree`` is ``m``.
    """
    phi = 0.0
    grads = [np.zeros_like(Ak), np.zeros_like(Bk), np.zeros_like(Ck)]
    grads.append(np.zeros((Ck.shape[0], Bk.shape[1])))
    for s, A in enumerate(_closed_a(scen, Ak, Bk, Ck, Dk)):
        lam, W, V = sla.eig(A, left=True, right=True)
        x = np.log(np.maximum(np.abs(lam), 1e-300)) if discrete else lam.real
        over = np.flatnonzero(x + degree > 0)
        if over.size == 0:
            continue
        excess = x[over] + degree
        phi += float(np.sum(excess**2))
        c = 1.0 / lam[over] if discrete else np.ones(over.size)
        scale = 2.0 * excess * c / np.einsum("ij,ij->j", W[:, over].conj(), V[:, over])
        G = np.real((W[:, over].conj() * scale) @ V[:, over].T)
        for acc, g in zip(grads, _chain(scen, s, G, Bk, Ck), strict=True):
            acc += g
    return phi, grads


def stabilise_box(
    scen_for,
    core,
    deltas,
    theta,
    pack,
    unpack,
    nk: int,
    degree: float,
    margin: float,
    abscissa,
    discrete: bool,
    max_iter: int,
    rounds: int = 3,
):
    """Parameters ``theta`` stabilising every δ of ``deltas`` (full box), or ``None``.

    Minimises ``φ`` (module docstring) on the scenarios ``scen_for(core)`` by BFGS, then
    checks all of ``scen_for(deltas)``; the δ still unstable join ``core`` for the next
    of ``rounds``.  ``abscissa(scen, A_K, B_K, C_K, D_K)`` is ``ln ρ`` or ``max Re λ``
    per scenario; success means below ``−margin`` on every one.
    """
    active = core
    every = scen_for(deltas)  # the check's scenarios, built (exactly sampled) once
    for _ in range(rounds):
        scen = scen_for(active)

        def fun(th, scen=scen):
            a, b, c, d = unpack(th, nk)
            phi, g = stability_excess(scen, a, b, c, d, degree, discrete)
            return phi, pack(*g)

        theta = _bfgs(fun, theta, max_iter, lambda th: True, [], tol=0.0)
        # scen_for may append certain plants after the δ (robust_h2syn's ``plants``)
        a = abscissa(every, *unpack(theta, nk))
        if np.all(a < -margin):
            return theta
        bad = deltas[a[: deltas.shape[0]] >= -margin]
        active = np.vstack([active, bad[: max(1, core.shape[0] // 2)]])
    return None
