"""Both Stein equations of a discrete closed loop on one real Schur form.

:class:`_Stein` serves the scenario costs and gradients of the discrete design
(:mod:`~ctrl_uncertain.robust.discrete`) and the point-by-point discrete H2 norms
(:func:`~ctrl_uncertain.robust.closedloop.points_h2`).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ._scenarios import _lyap_schur, _schur

__all__: list[str] = []


#: smallest |λ + 1| of a closed loop for the Cayley route of :func:`_stein_pair`
_CAYLEY_MIN = 1e-6


def _spectral_radius(T: np.ndarray) -> float:
    """``ρ`` from a real Schur form: ``|T_ii|``, and ``√det`` of each 2x2 block."""
    d = np.diag(T)
    mod2 = d * d
    pair = np.flatnonzero(np.diag(T, -1) != 0)  # block rows (i, i + 1)
    det = d[pair] * d[pair + 1] - T[pair, pair + 1] * T[pair + 1, pair]
    mod2[pair], mod2[pair + 1] = det, det
    return float(np.sqrt(np.max(mod2))) if d.size else 0.0


class _Stein:
    """Both Stein equations of one closed loop ``A`` on one real Schur form.

    ``A = U T Uᵀ`` serves ``A P Aᵀ − P + BBᵀ = 0`` (:meth:`gramian`) and
    ``Aᵀ Q A − Q + CᵀC = 0`` (:meth:`adjoint`).  With the Cayley transform
    ``T_c = (T + I)⁻¹(T − I)`` (quasi-triangular with the blocks of ``T``: a rational
    function of each block) the Stein equation ``T X Tᵀ − X = −M`` is the Lyapunov
    equation ``T_c X + X T_cᵀ = −2 (T + I)⁻¹ M (T + I)⁻ᵀ`` (from ``A = (I − T_c)⁻¹(I + T_c)``
    and ``I − T_c = 2 (T + I)⁻¹``), solved by ``trsyl``; the adjoint one with ``T_cᵀ``.
    The transform is computed once, for both.  A closed loop with an eigenvalue within
    ``_CAYLEY_MIN`` of −1 takes SciPy's solver.
    """

    def __init__(self, A: np.ndarray):
        n = A.shape[0]
        self.A = A
        T, self.U = _schur(A)
        self.T = T
        Tp = T + np.eye(n)
        # |λ + 1| ≥ |Re λ + 1| = |T_ii + 1| (a 2x2 block's diagonal is its pair's real part)
        self.Ti = self.Tc = None
        if np.min(np.abs(np.diag(Tp)), initial=np.inf) >= _CAYLEY_MIN:
            self.Ti = np.linalg.inv(Tp)
            Tc = np.triu(self.Ti @ (T - np.eye(n)), -1)
            # keep T's block pattern exactly (rounding below it would read as 2x2 blocks)
            one = np.flatnonzero(np.diag(T, -1) == 0)
            Tc[one + 1, one] = 0.0
            self.Tc = Tc

    @property
    def radius(self) -> float:
        """``ρ(A)`` from the Schur form (:func:`_spectral_radius`)."""
        return _spectral_radius(self.T)

    def gramian(self, BBt: np.ndarray) -> np.ndarray:
        """``P`` with ``A P Aᵀ − P + BBᵀ = 0``."""
        if self.Tc is None:
            return sla.solve_discrete_lyapunov(self.A, BBt)
        W = self.Ti @ self.U.T  # (T + I)⁻¹ Uᵀ
        return self.U @ _lyap_schur(self.Tc, -2.0 * (W @ BBt @ W.T), transposed=False) @ self.U.T

    def adjoint(self, CtC: np.ndarray) -> np.ndarray:
        """``Q`` with ``Aᵀ Q A − Q + CᵀC = 0``."""
        if self.Tc is None:
            return sla.solve_discrete_lyapunov(self.A.T, CtC)
        V = self.U @ self.Ti  # U (T + I)⁻¹: T_cᵀ Q̃ + Q̃ T_c = −2 Vᵀ CᵀC V, Q = U Q̃ Uᵀ
        return self.U @ _lyap_schur(self.Tc, -2.0 * (V.T @ CtC @ V), transposed=True) @ self.U.T


def _stein_pair(A: np.ndarray, BBt: np.ndarray | None, CtC: np.ndarray | None):
    """``(P, Q)`` of :class:`_Stein` (``None`` for an equation not asked for)."""
    st = _Stein(A)
    return (
        None if BBt is None else st.gramian(BBt),
        None if CtC is None else st.adjoint(CtC),
    )
