"""Scenario costs, gradients and the optimiser of :func:`~ctrl_uncertain.robust.robust_h2syn`.

For a strictly proper controller ``(A_K, B_K, C_K)`` and a set of scaled plants
(scenarios), the closed loops are stacked with batched products; each is stable iff
the spectral abscissa is below ``−margin``, read off the diagonal of its real Schur
form ``A_cl = U T Uᵀ`` (LAPACK's standardised form: a 2×2 block of a complex pair has
equal diagonal entries, the real part).  The same factorisation solves both Lyapunov
equations by Bartels–Stewart (``trsyl``)::

    A P + P Aᵀ + B Bᵀ = 0   ⇔   T P̃ + P̃ Tᵀ = −Ũ,   P = U P̃ Uᵀ,  Ũ = Uᵀ B Bᵀ U
    Aᵀ Q + Q A + Cᵀ C = 0   ⇔   Tᵀ Q̃ + Q̃ T = −Ṽ,   Q = U Q̃ Uᵀ,  Ṽ = Uᵀ Cᵀ C U

(one Schur decomposition per scenario where ``scipy.linalg.solve_continuous_lyapunov``
makes two per equation), ``J = tr(C P Cᵀ) = tr(C̃ P̃ C̃ᵀ)`` with ``C̃ = C U``, and the
gradient of the synthesis module docstring from ``G = 2QP``, ``H = 2QB``, ``E = 2CP``.
The BFGS inverse-Hessian update is the rank-two form (O(m²) per step for m controller
parameters, instead of two O(m³) products).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgees, dtrsyl

__all__: list[str] = []

_LWORK: dict[int, int] = {}


def _schur(A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Real Schur form ``A = U T Uᵀ`` by LAPACK's ``dgees``, as ``scipy.linalg.schur``.

    The same call with the same optimal workspace (queried once per size) as
    ``scipy.linalg.schur(A, output="real", check_finite=False)``, so the same bits,
    without its per-call workspace query and argument handling (about a fifth of the
    time of a 38-state closed loop).
    """
    m = A.shape[0]
    lwork = _LWORK.get(m)
    if lwork is None:
        lwork = int(dgees(_no_sort, A, lwork=-1)[-2][0].real)
        _LWORK[m] = lwork
    T, _sdim, _wr, _wi, U, _work, info = dgees(_no_sort, A, lwork=lwork)
    if info != 0:  # pragma: no cover - QR iterations failed (a NaN entry)
        raise np.linalg.LinAlgError(f"dgees: info {info}")
    return T, U


def _no_sort(re, im):  # pragma: no cover - never called with sort_t=0
    return None


def _lyap_schur(T: np.ndarray, Q: np.ndarray, transposed: bool) -> np.ndarray:
    """``X`` with ``T X + X Tᵀ = Q`` (or ``Tᵀ X + X T = Q``), T quasi-triangular."""
    if transposed:
        X, scale, info = dtrsyl(T, T, Q, trana="T", tranb="N")
    else:
        X, scale, info = dtrsyl(T, T, Q, trana="N", tranb="T")
    if info < 0:  # pragma: no cover - argument error, cannot happen here
        raise ValueError(f"trsyl: illegal argument {-info}")
    return X / scale


def _first_unstable_first(scen) -> list[int]:
    """Scenario order of a cost with a margin: the one that last failed it first.

    A line search's destabilising trial steps usually destabilise the same scenario as
    the last one did, and the cost stops at the first it finds; costs and gradients do
    not depend on the order.
    """
    first = getattr(scen, "last_unstable", 0)
    return [first, *(s for s in range(scen.size) if s != first)] if scen.size else []


def _stopped(stop) -> bool:
    """Whether the other part of a split cost (robust/_stage_cost.py) found a scenario
    beyond the margin: the cost is then infinite whatever this part's scenarios give."""
    return stop is not None and stop.is_set()


def _unstable(scen, s: int, stop) -> None:
    """Scenario ``s`` is beyond the margin: tried first next time, and the other part
    (if any) may stop."""
    scen.last_unstable = s
    if stop is not None:
        stop.set()


class _Scenarios:
    """Scaled plant blocks for a set of δ, and cost/gradient of a controller."""

    def __init__(self, Ss: np.ndarray, n: int, nz: int, nw: int):
        self.n, self.nz, self.nw = n, nz, nw
        self.packed = Ss  # for a split of the scenarios (robust/_stage_cost.py)
        self.A = Ss[:, :n, :n]
        self.B1, self.B2 = Ss[:, :n, n : n + nw], Ss[:, :n, n + nw :]
        self.C1, self.C2 = Ss[:, n : n + nz, :n], Ss[:, n + nz :, :n]
        self.D12 = Ss[:, n : n + nz, n + nw :]
        self.D21, self.D22 = Ss[:, n + nz :, n : n + nw], Ss[:, n + nz :, n + nw :]

    @property
    def size(self) -> int:
        return self.A.shape[0]

    def closed_all(self, Ak, Bk, Ck):
        """Stacked closed loops ``(A_cl, B_cl, C_cl)`` of every scenario."""
        n, nk, N = self.n, Ak.shape[0], self.size
        A = np.empty((N, n + nk, n + nk))
        A[:, :n, :n] = self.A
        A[:, :n, n:] = self.B2 @ Ck
        A[:, n:, :n] = Bk @ self.C2
        A[:, n:, n:] = Ak + Bk @ self.D22 @ Ck
        B = np.concatenate([self.B1, Bk @ self.D21], axis=1)
        C = np.concatenate([self.C1, self.D12 @ Ck], axis=2)
        return A, B, C

    def closed(self, s: int, Ak, Bk, Ck):
        """Closed loop of scenario ``s``."""
        A, B, C = self.closed_all(Ak, Bk, Ck)
        return A[s], B[s], C[s]

    def abscissa(self, Ak, Bk, Ck) -> np.ndarray:
        """Spectral abscissa of every closed loop."""
        A, _, _ = self.closed_all(Ak, Bk, Ck)
        return np.max(np.linalg.eigvals(A).real, axis=1)

    def cost(
        self, Ak, Bk, Ck, grad: bool | str, margin: float | None = None, forms=None, stop=None
    ):
        """``J_s = ‖T_s‖₂²`` per scenario and (optionally) ∂J_s/∂(A_K, B_K, C_K).

        With ``margin``, returns ``J = inf`` (and no gradient) as soon as a scenario's
        abscissa is not below ``−margin`` (the real Schur form's diagonal).
        ``grad="lazy"`` returns a function computing the gradients on the Schur forms
        already held: a line search rejects most trial steps on ``J`` alone.
        ``forms``: a list that receives ``(A_cl, T, U)`` of every scenario.
        ``stop``: a flag shared with another set of scenarios (:func:`_stopped`).
        """
        n = self.n
        A, B, C = self.closed_all(Ak, Bk, Ck)
        N, m = A.shape[0], A.shape[1]
        J = np.empty(N)
        Ps = np.empty((N, m, m))
        held: list = [None] * N
        for s in _first_unstable_first(self):
            if _stopped(stop):
                return np.full(N, np.inf), None
            T, U = _schur(A[s])
            if margin is not None and np.max(np.diag(T)) >= -margin:
                _unstable(self, s, stop)
                return np.full(N, np.inf), None
            Bt, Ct = U.T @ B[s], C[s] @ U
            Pt = _lyap_schur(T, -(Bt @ Bt.T), transposed=False)
            Pt = 0.5 * (Pt + Pt.T)
            J[s] = float(np.einsum("ij,jk,ik->", Ct, Pt, Ct))
            Ps[s] = U @ Pt @ U.T
            held[s] = (T, U, Ct)
        if forms is not None:
            forms.extend((A[s], T, U) for s, (T, U, _) in enumerate(held))
        if not grad:
            return J, None

        def gradients(floor=None):  # every scenario (no floor in continuous time)
            Qs = np.empty((N, m, m))
            for s, (T, U, Ct) in enumerate(held):
                Qt = _lyap_schur(T, -(Ct.T @ Ct), transposed=True)
                Qs[s] = U @ (0.5 * (Qt + Qt.T)) @ U.T
            G = 2.0 * Qs @ Ps
            H = 2.0 * Qs @ B
            E = 2.0 * C @ Ps
            G12, G21, G22 = G[:, :n, n:], G[:, n:, :n], G[:, n:, n:]
            T_ = np.swapaxes
            gA = G22
            gB = (
                G21 @ T_(self.C2, 1, 2)
                + G22 @ Ck.T @ T_(self.D22, 1, 2)
                + H[:, n:] @ T_(self.D21, 1, 2)
            )
            gC = (
                T_(self.B2, 1, 2) @ G12
                + T_(self.D22, 1, 2) @ Bk.T @ G22
                + T_(self.D12, 1, 2) @ E[:, :, n:]
            )
            return gA, gB, gC

        return J, (gradients if grad == "lazy" else gradients())


def _pack_theta(Ak, Bk, Ck) -> np.ndarray:
    return np.concatenate([Ak.ravel(), Bk.ravel(), Ck.ravel()])


def _unpack_theta(th, nk, ny, nu):
    a, b = nk * nk, nk * nk + nk * ny
    return th[:a].reshape(nk, nk), th[a:b].reshape(nk, ny), th[b:].reshape(nu, nk)


def _softmax(J, Jref, beta):
    x = beta * J / Jref
    m = np.max(x)
    w = np.exp(x - m)
    f = (m + np.log(np.sum(w))) / beta
    return f, w / np.sum(w)


_MAX_TRIALS = 200  # line-search trials of one BFGS step (see _bfgs)


def _bfgs(fun, th0, max_iter, stable, history, tol=1e-6, callback=None):
    """BFGS with Armijo backtracking; steps that destabilise a scenario are rejected.

    ``fun`` returns ``(inf, None)`` for a destabilising step (or ``stable`` says so);
    its gradient may be a function, called only for an accepted step (a rejected trial
    step needs only ``f``); ``callback(iteration, f)`` is called after every accepted
    step (progress).
    """
    f, g = fun(th0)
    g = g() if callable(g) else g
    th, H = th0.copy(), np.eye(th0.size) / max(np.linalg.norm(g), 1e-12)
    t_last = 1.0
    for it in range(max_iter):
        p = -H @ g
        if g @ p >= 0:
            H = np.eye(th.size) / max(np.linalg.norm(g), 1e-12)
            p = -H @ g
        t, accepted, slope = 1.0, False, g @ p
        # at most 30 trials, and on until the step is negligible (a relative change of
        # 1e-13 of θ): a badly conditioned start (a gradient of 1e10 whose slope holds
        # over steps of 1e-10 only) needs more than 30 halvings from t = 1
        negligible = 1e-13 * max(np.linalg.norm(th), 1.0) / max(np.linalg.norm(p), 1e-300)
        for _ls in range(_MAX_TRIALS):
            if _ls >= 30 and t < negligible:
                break
            cand = th + t * p
            fc = np.inf
            if stable(cand):
                fc, gc = fun(cand)
                if np.isfinite(fc) and fc <= f + 1e-4 * t * slope:
                    accepted = True
                    break
            if np.isfinite(fc):
                # safeguarded quadratic backtracking (Nocedal & Wright, §3.5): the
                # minimiser of the parabola through f, the slope and f(t), in [t/10, t/2]
                t_min = -slope * t * t / (2.0 * (fc - f - t * slope))
                t = min(max(t_min, 0.1 * t), 0.5 * t)
            else:
                # a destabilising step: no value to interpolate. Near a scenario's
                # stability edge the full step fails by many halvings in a row, so
                # after a failed full step the search goes on from twice the last
                # accepted step (if shorter): the full step is still tried first
                t = min(0.5 * t, 2.0 * t_last) if _ls == 0 else 0.5 * t
        if not accepted:
            break
        t_last = t
        gc = gc() if callable(gc) else gc
        s, y = cand - th, gc - g
        th, f_old, f, g = cand, f, fc, gc
        history.append(f)
        if callback is not None:
            callback(it + 1, f)
        sy = s @ y
        if it == 0 and sy > 0:
            # before the first update, H₀ = (sᵀy / yᵀy) I (Shanno & Phua; Nocedal & Wright
            # 2006, eq. 6.20): the curvature measured along the first step, not 1/|g|
            # (on a hard-family design 3e-11 against 2.5e-6: with 1/|g| every direction
            # the updates had not seen yet started 1e5 too long).  Measured: worst 3σ on
            # the true drives 0.43-0.85x the classical's over 20 sampled datasets
            # (0.40-1.0x with 1/|g|), same time
            H = (sy / (y @ y)) * np.eye(th.size)
        if sy > 1e-12 * np.linalg.norm(s) * np.linalg.norm(y):
            # H+ = (I - ρ s yᵀ) H (I - ρ y sᵀ) + ρ s sᵀ, expanded (H symmetric): O(m²)
            rho = 1.0 / sy
            Hy = H @ y
            H = (
                H
                - rho * (np.outer(s, Hy) + np.outer(Hy, s))
                + (rho * rho * (y @ Hy) + rho) * np.outer(s, s)
            )
        if abs(f_old - f) <= tol * max(abs(f), 1.0):
            break
    return th
