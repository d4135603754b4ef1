"""Move the closed-loop eigenvalues of many scenarios inside a stability degree.

Used by :func:`~ctrl_uncertain.robust.robust_h2syn` at its first stage (and at a later
stage whose box the controller no longer stabilises, unless a try failed: the box-size
continuation is then the fallback): the controller is first made to stabilise the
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
from scipy.linalg.lapack import dtrexc, dtrsyl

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


def _schur_measure(T: np.ndarray, discrete: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per eigenvalue of a real Schur form: its stability measure and its block start."""
    d = np.diag(T).astype(complex)
    pair = np.flatnonzero(np.diag(T, -1) != 0)  # block rows (i, i + 1)
    im = np.sqrt(np.maximum(-T[pair, pair + 1] * T[pair + 1, pair], 0.0))
    d[pair], d[pair + 1] = d[pair] + 1j * im, d[pair] - 1j * im
    start = np.arange(d.size)
    start[pair + 1] = pair
    x = np.log(np.maximum(np.abs(d), 1e-300)) if discrete else d.real
    return x, start


def _dominant_gradient(A, T, U, discrete: bool) -> tuple[float, np.ndarray]:
    """Stability measure ``x`` of ``A``'s dominant eigenvalue and ``∂x/∂A`` in O(n²).

    The dominant block of the real Schur form ``A = U T Uᵀ`` is moved to the top left
    (``trexc``), where its right eigenvector is that of the block padded with zeros, and
    its left one is ``l₁ᴴ [I Y]`` with ``T₁₁ Y − Y T₂₂ = T₁₂`` (``trsyl``: the rows
    of ``[I Y]`` span the left invariant subspace, since ``[I Y] T = T₁₁ [I Y]``).
    Then ``∂x/∂A = Re(c w̄ vᵀ / (wᴴ v))`` as in the module docstring.
    """
    x, start = _schur_measure(T, discrete)
    i = int(start[np.argmax(x)])
    T2, U2, info = dtrexc(T, U, i + 1, 1)
    if info != 0:  # pragma: no cover - a swap too ill-conditioned to perform
        lam, W, V = sla.eig(A, left=True, right=True)
        j = int(np.argmax(np.log(np.abs(lam)) if discrete else lam.real))
        wh, v, lam1 = W[:, j].conj(), V[:, j], lam[j]
    else:
        b = 2 if T2.shape[0] > 1 and T2[1, 0] != 0.0 else 1
        T11 = T2[:b, :b]
        lam_r, R = np.linalg.eig(T11)
        j = int(np.argmax(lam_r.imag))  # the upper of a pair (either gives the same x)
        lam1 = lam_r[j]
        lam_l, L = np.linalg.eig(T11.T)  # T11ᵀ l̄ = λ l̄: the left eigenvector, conjugated
        z = L[:, int(np.argmin(np.abs(lam_l - lam1)))]
        Y = np.zeros((b, 0))
        if T2.shape[0] > b:
            Y, scale, _ = dtrsyl(T11, T2[b:, b:], T2[:b, b:], isgn=-1)
            Y = Y / scale
        wh = np.concatenate([z, z @ Y]) @ U2.T
        v = U2[:, :b] @ R[:, j]
    c = 1.0 / lam1 if discrete else 1.0
    G = np.real(c * np.outer(wh, v) / (wh @ v))
    return float(np.max(x)), G


def abscissa_barrier(forms, scen, Bk, Ck, degree: float, margin: float, discrete: bool):
    """Barrier ``ψ`` keeping each scenario's dominant eigenvalue off the ``−margin`` edge.

    The H2 cost feels an eigenvalue near instability only through the modes it excites
    and sees: a weakly observed one can be driven to the edge, where every trial step
    of the line search is destabilising and the optimisation stalls. With ``x_s`` the
    dominant stability measure of scenario ``s`` and ``u = (−margin − x_s)/(m − margin)``
    for ``x_s > −m`` (``m = degree``, the stability degree of :func:`stabilise_box`)::

        ψ = Σ_s (ln u_s)²,   dψ/dx_s = −2 ln u_s / (−margin − x_s)

    zero with zero slope below ``−m`` and unbounded at the edge.  ``forms`` holds
    ``(A_cl, T, U)`` per scenario (the cost's Schur forms); returns ``ψ`` and a
    function giving ``∂ψ/∂(A_K, B_K, C_K, D_K)`` (O(n²) per scenario in the band).
    """
    band = []
    for s, (A, T, U) in enumerate(forms):
        x = float(np.max(_schur_measure(T, discrete)[0]))
        if degree > margin and x > -degree:
            band.append((s, A, T, U, (-margin - x) / (degree - margin)))
    psi = float(sum(np.log(u) ** 2 for *_, u in band))

    def gradient():
        nk = Bk.shape[0]
        grads = [np.zeros((nk, nk)), np.zeros_like(Bk), np.zeros_like(Ck)]
        grads.append(np.zeros((Ck.shape[0], Bk.shape[1])))
        for s, A, T, U, u in band:
            x, G = _dominant_gradient(A, T, U, discrete)
            slope = -2.0 * np.log(u) / (u * (degree - margin))
            for acc, g in zip(grads, _chain(scen, s, slope * G, Bk, Ck), strict=True):
                acc += g
        return grads

    return psi, gradient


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
