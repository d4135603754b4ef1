"""Discrete-time H2 synthesis: the nominal controller from two DAREs, scenario costs.

Nominal discrete H2 controller
------------------------------
For ``x⁺ = A x + B₁ w + B₂ u``, ``z = C₁ x + D₁₁ w + D₁₂ u``, ``y = C₂ x + D₂₁ w + D₂₂ u``
(``w`` unit-variance white noise; cost ``E‖z_k‖²``, the squared discrete H2 norm) the
two discrete algebraic Riccati equations (:func:`scipy.linalg.solve_discrete_are`)

    X = AᵀXA − (AᵀXB₂ + C₁ᵀD₁₂) R₁⁻¹ (B₂ᵀXA + D₁₂ᵀC₁) + C₁ᵀC₁,   R₁ = D₁₂ᵀD₁₂ + B₂ᵀXB₂
    Y = AYAᵀ − (AYC₂ᵀ + B₁D₂₁ᵀ) R₂⁻¹ (C₂YAᵀ + D₂₁B₁ᵀ) + B₁B₁ᵀ,   R₂ = D₂₁D₂₁ᵀ + C₂YC₂ᵀ

give the full-information gains ``F = −R₁⁻¹(B₂ᵀXA + D₁₂ᵀC₁)``, ``F₀ = −R₁⁻¹(B₂ᵀXB₁ +
D₁₂ᵀD₁₁)`` and the one-step predictor gain ``L = −(AYC₂ᵀ + B₁D₂₁ᵀ) R₂⁻¹`` (Zhou, Doyle &
Glover, *Robust and Optimal Control*, 1996, §21.7; Chen & Francis, *Optimal
Sampled-Data Control Systems*, 1995, ch. 6).  Completing the square with ``X``,
``E‖z‖² = tr(W) + E‖R₁^{1/2}(u − F x − F₀ w)‖²`` with
``W = D₁₁ᵀD₁₁ + B₁ᵀXB₁ − F₀ᵀR₁F₀``, so:

* **strictly proper** (``u_k`` from ``y_0 … y_{k−1}``, ``D_K = 0``): the predictor
  estimate ``x̂ = E[x_k | y_{<k}]`` and ``u = F x̂``::

      A_K = A + B₂F + LC₂ + LD₂₂F,  B_K = −L,  C_K = F,  D_K = 0,
      J² = tr(D₁₁ᵀD₁₁ + B₁ᵀXB₁) + tr(R₁ F Y Fᵀ);                                (JS)

* **with feedthrough** (``u_k`` also from ``y_k``; needs ``D₂₂ = 0``): the current
  estimates of ``x_k`` and ``w_k`` add ``L₀ = (F Y C₂ᵀ + F₀ D₂₁ᵀ) R₂⁻¹`` on the
  innovation::

      A_K = A + B₂F + LC₂ − B₂L₀C₂,  B_K = −(L − B₂L₀),  C_K = F − L₀C₂,  D_K = L₀,
      J² = tr(W) + tr(R₁ [F F₀] Σ [F F₀]ᵀ),
      Σ = diag(Y, I) − [YC₂ᵀ; D₂₁ᵀ] R₂⁻¹ [C₂Y, D₂₁].                               (JF)

With a computation delay modelled in the sampled plant (its input acts ``τ`` after the
sample, :func:`~ctrl_uncertain.uncertainty.c2d_uncertain`), using ``y_k`` for ``u_k`` is
physically available and ``D₂₂ = 0``; a strictly proper controller adds a further
sample of delay.

Scenario cost and gradient
--------------------------
For one scenario ``J = tr(C P Cᵀ) + tr(D Dᵀ)`` with ``A P Aᵀ − P + B Bᵀ = 0``; with the
adjoint ``Aᵀ Q A − Q + Cᵀ C = 0``::

    ∂J/∂A = 2 Q A P,   ∂J/∂B = 2 Q B,   ∂J/∂C = 2 C P,   ∂J/∂D = 2 D

(the Stein analogue of the continuous adjoint formulas in
:mod:`ctrl_uncertain.robust.synthesis`), chained through the closed loop of a
controller ``(A_K, B_K, C_K, D_K)`` (``D_K ≠ 0`` only when ``D₂₂ = 0``)::

    ∂J/∂D_K = B₂ᵀG₁₁C₂ᵀ + B₂ᵀH₁D₂₁ᵀ + D₁₂ᵀE₁C₂ᵀ + 2 D₁₂ᵀ D_cl D₂₁ᵀ

(``G = 2QAP``, ``H = 2QB``, ``E = 2CP`` in plant/controller blocks), the other three as
in the continuous case with ``G`` in place of ``2QP``.
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla

from ..linalg import balance_states
from ..uncertainty.uss import UncertainStateSpace
from ._scenarios import _first_unstable_first, _stopped, _unstable
from ._stein import _Stein
from .closedloop import _dt_value, _is_discrete, closed_loop_points, points_h2

__all__: list[str] = []


def _blocks(S: np.ndarray, n: int, nz: int, nw: int):
    return (
        S[..., :n, :n],
        S[..., :n, n : n + nw],
        S[..., :n, n + nw :],
        S[..., n : n + nz, :n],
        S[..., n + nz :, :n],
        S[..., n : n + nz, n : n + nw],
        S[..., n : n + nz, n + nw :],
        S[..., n + nz :, n : n + nw],
        S[..., n + nz :, n + nw :],
    )


def _dare_controller(S: np.ndarray, n: int, nz: int, nw: int, feedthrough: bool):
    """``(A_K, B_K, C_K, D_K)`` and the optimal cost² (JS or JF) of one packed plant."""
    A, B1, B2, C1, C2, D11, D12, D21, D22 = _blocks(S, n, nz, nw)
    X = sla.solve_discrete_are(A, B2, C1.T @ C1, D12.T @ D12, s=C1.T @ D12)
    Y = sla.solve_discrete_are(A.T, C2.T, B1 @ B1.T, D21 @ D21.T, s=B1 @ D21.T)
    X, Y = 0.5 * (X + X.T), 0.5 * (Y + Y.T)
    R1 = D12.T @ D12 + B2.T @ X @ B2
    R2 = D21 @ D21.T + C2 @ Y @ C2.T
    F = -np.linalg.solve(R1, B2.T @ X @ A + D12.T @ C1)
    F0 = -np.linalg.solve(R1, B2.T @ X @ B1 + D12.T @ D11)
    L = -np.linalg.solve(R2.T, (A @ Y @ C2.T + B1 @ D21.T).T).T
    if not feedthrough:
        Ak = A + B2 @ F + L @ C2 + L @ D22 @ F
        J2 = np.trace(D11.T @ D11 + B1.T @ X @ B1) + np.trace(R1 @ F @ Y @ F.T)
        return Ak, -L, F, np.zeros((F.shape[0], C2.shape[0])), float(J2)
    L0 = np.linalg.solve(R2.T, (F @ Y @ C2.T + F0 @ D21.T).T).T
    Ak = A + B2 @ F + L @ C2 - B2 @ L0 @ C2
    W = D11.T @ D11 + B1.T @ X @ B1 - F0.T @ R1 @ F0
    G = np.vstack([Y @ C2.T, D21.T])
    Sig = sla.block_diag(Y, np.eye(nw)) - G @ np.linalg.solve(R2, G.T)
    FF = np.hstack([F, F0])
    J2 = np.trace(W) + np.trace(R1 @ FF @ Sig @ FF.T)
    return Ak, -(L - B2 @ L0), F - L0 @ C2, L0, float(J2)


def nominal_dh2syn(P: UncertainStateSpace, nmeas: int, ncon: int, feedthrough: bool):
    """Discrete H2-optimal controller of the nominal plant (module docstring).

    Called by :func:`ctrl_uncertain.robust.nominal_h2syn` for a discrete plant (whose
    checks have run); solved on the state-balanced plant (a state similarity does not
    change the controller's transfer function).
    """
    nom = P.nominal
    n, ny, nu = P.shape
    nz, nw = ny - nmeas, nu - ncon
    S = np.block([[nom.A, nom.B], [nom.C, nom.D]]).astype(float)
    d = balance_states(S[:n, :n])
    St = S.copy()
    St[:n, :] /= d[:, None]
    St[:, :n] *= d[None, :]
    try:
        Ak, Bk, Ck, Dk, _ = _dare_controller(St, n, nz, nw, feedthrough)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise ValueError(
            f"P: the discrete Riccati equations have no stabilising solution ({exc}); check "
            "stabilisability/detectability and the rank of D12 and D21"
        ) from exc
    dk = balance_states(Ak)
    Ak, Bk, Ck = Ak / dk[:, None] * dk[None, :], Bk / dk[:, None], Ck * dk[None, :]
    K = control.ss(Ak, Bk, Ck, Dk, nom.dt)
    _, absc = points_h2(closed_loop_points(S[None], n, K, nmeas, ncon), n + n, nom.dt)
    if not absc[0] < 0:
        raise ValueError(
            "P: the nominal discrete H2 controller does not stabilise the plant "
            f"(spectral radius {np.exp(absc[0] * _dt_value(nom.dt)):.6g})"
        )
    return K


def _check_feedthrough(P: UncertainStateSpace, nmeas: int, ncon: int, feedthrough) -> bool:
    if not isinstance(feedthrough, (bool, np.bool_)):
        raise ValueError(f"feedthrough: expected True or False, got {feedthrough!r}")
    if not feedthrough:
        return False
    if not _is_discrete(P.dt):
        raise ValueError(
            "feedthrough: a continuous-time H2 controller must be strictly proper "
            "(D_K != 0 gives an infinite H2 norm); only discrete plants accept it"
        )
    if np.any(_d22_all(P, nmeas, ncon) != 0):
        raise ValueError(
            "feedthrough: a controller with feedthrough needs D22 = 0 for every delta "
            "(e.g. a sampled plant with a computation delay)"
        )
    return True


def _d22_all(P: UncertainStateSpace, nmeas: int, ncon: int) -> np.ndarray:
    n = P.shape[0]
    return np.concatenate(
        [P.nominal.D[None, -nmeas:, -ncon:], P.basis[:, n:, n:][:, -nmeas:, -ncon:]]
    )


class _DiscreteScenarios:
    """Scaled discrete plant blocks for a set of δ; cost and gradient of a controller.

    Same interface as ``synthesis._Scenarios`` plus ``D_K`` (None: zero).  A nonzero
    ``D_K`` needs ``D₂₂ = 0`` (checked by the caller); with ``D_K = 0`` the plant's
    ``D₂₂`` enters ``A_K + B_K D₂₂ C_K`` as in the continuous case.
    """

    def __init__(self, Ss: np.ndarray, n: int, nz: int, nw: int):
        self.n, self.nz, self.nw = n, nz, nw
        self.packed = Ss  # for a split of the scenarios (robust/_stage_cost.py)
        (self.A, self.B1, self.B2, self.C1, self.C2, self.D11, self.D12, self.D21, self.D22) = (
            _blocks(Ss, n, nz, nw)
        )

    @property
    def size(self) -> int:
        return self.A.shape[0]

    def closed(self, s: int, Ak, Bk, Ck, Dk=None):
        B2, C2, D12, D21 = self.B2[s], self.C2[s], self.D12[s], self.D21[s]
        if Dk is None:
            Dk = np.zeros((B2.shape[1], C2.shape[0]))
        A = np.block([[self.A[s] + B2 @ Dk @ C2, B2 @ Ck], [Bk @ C2, Ak + Bk @ self.D22[s] @ Ck]])
        B = np.vstack([self.B1[s] + B2 @ Dk @ D21, Bk @ D21])
        C = np.hstack([self.C1[s] + D12 @ Dk @ C2, D12 @ Ck])
        D = self.D11[s] + D12 @ Dk @ D21
        return A, B, C, D

    def abscissa(self, Ak, Bk, Ck, Dk=None) -> np.ndarray:
        """``ln ρ(A_cl)`` per scenario (negative iff stable)."""
        As = np.stack([self.closed(s, Ak, Bk, Ck, Dk)[0] for s in range(self.size)])
        rho = np.max(np.abs(np.linalg.eigvals(As)), axis=1)
        return np.log(np.maximum(rho, 1e-300))

    def cost(
        self,
        Ak,
        Bk,
        Ck,
        grad: bool | str,
        Dk=None,
        margin: float | None = None,
        forms=None,
        stop=None,
    ):
        """Costs (and gradients) per scenario; with ``margin``, ``J = inf`` (no
        gradient) as soon as a scenario has ``ln ρ ≥ −margin`` (its Schur form).

        ``grad="lazy"`` returns a function ``gradients(floor=-inf)`` computing the
        gradients on the Schur forms already held (a line search rejects most trial
        steps on ``J`` alone); scenarios with ``J < floor`` get a zero gradient and no
        adjoint solve (the caller puts the floor where their weight in the smooth
        maximum is negligible).
        ``forms``: a list that receives ``(A_cl, T, U)`` of every scenario.
        ``stop``: a flag shared with another set of scenarios (``_scenarios._stopped``).
        """
        J = np.empty(self.size)
        loops: list = [None] * self.size
        for s in _first_unstable_first(self):
            if _stopped(stop):
                return np.full(self.size, np.inf), None
            A, B, C, D = self.closed(s, Ak, Bk, Ck, Dk)
            st = _Stein(A)
            if margin is not None and st.radius >= np.exp(-margin):
                _unstable(self, s, stop)
                return np.full(self.size, np.inf), None
            Pg = st.gramian(B @ B.T)
            Pg = 0.5 * (Pg + Pg.T)
            J[s] = float(np.einsum("ij,jk,ik->", C, Pg, C)) + float(np.sum(D * D))
            loops[s] = (A, B, C, D, st, Pg)
        if forms is not None:
            forms.extend((A, st.T, st.U) for A, _, _, _, st, _ in loops)
        if not grad:
            return J, None

        def gradients(floor=-np.inf):
            nk, ny, nu = Ak.shape[0], Bk.shape[1], Ck.shape[0]
            gA, gB = np.zeros((self.size, nk, nk)), np.zeros((self.size, nk, ny))
            gC, gD = np.zeros((self.size, nu, nk)), np.zeros((self.size, nu, ny))
            for s in np.flatnonzero(J >= floor):
                A, B, C, D, st, Pg = loops[s]
                grads = self._gradient(s, A, B, C, D, st, Pg, Bk, Ck)
                gA[s], gB[s], gC[s], gD[s] = grads
            return gA, gB, gC, gD

        return J, (gradients if grad == "lazy" else gradients())

    def _gradient(self, s, A, B, C, D, st, Pg, Bk, Ck):
        """``∂J/∂(A_K, B_K, C_K, D_K)`` of scenario ``s`` (module docstring)."""
        n = self.n
        # the adjoint Aᵀ Q A − Q + CᵀC = 0 on the same Schur form and Cayley transform
        Qg = st.adjoint(C.T @ C)
        Qg = 0.5 * (Qg + Qg.T)
        G = 2.0 * Qg @ A @ Pg
        H = 2.0 * Qg @ B
        E = 2.0 * C @ Pg
        G11, G12, G21, G22 = G[:n, :n], G[:n, n:], G[n:, :n], G[n:, n:]
        B2, C2, D12, D21, D22 = self.B2[s], self.C2[s], self.D12[s], self.D21[s], self.D22[s]
        return (
            G22,
            G21 @ C2.T + G22 @ Ck.T @ D22.T + H[n:] @ D21.T,
            B2.T @ G12 + D22.T @ Bk.T @ G22 + D12.T @ E[:, n:],
            B2.T @ G11 @ C2.T
            + B2.T @ H[:n] @ D21.T
            + D12.T @ E[:, :n] @ C2.T
            + 2.0 * D12.T @ D @ D21.T,
        )
