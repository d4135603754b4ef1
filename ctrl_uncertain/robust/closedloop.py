"""Closed loops of an affine uncertain plant and their H2 norms at points of the box.

The closed loop ``F_l(P(δ), K)`` of an affine generalised plant with a strictly
proper certain controller is affine in δ (see
:mod:`ctrl_uncertain.robust.interconnect`)::

    A(δ) = A₀ + Σ δ_i A_i,  B(δ) = B₀ + Σ δ_i B_i,  C(δ) = C₀ + Σ δ_i C_i,  D = 0.

Point values
------------
``‖T(δ)‖₂² = tr(C P Cᵀ)`` with ``A P + P Aᵀ + B Bᵀ = 0`` (Zhou, Doyle & Glover
1996, Lemma 4.4), evaluated on the time-scaled, state-balanced realisation of
``notes/findings.md`` ("H2 computations at HDD scale"):
``Ã = T⁻¹AT/ω₀``, ``B̃ = T⁻¹B/√ω₀``, ``C̃ = CT/√ω₀`` realise ``T(ω₀ s)``, whose
squared norm is ``‖T‖₂²/ω₀``; one ``(ω₀, T)`` from the nominal closed loop serves
every δ.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from ..h2 import balance_states, time_scale
from ..uncertainty.uss import UncertainStateSpace
from .interconnect import lft as uss_lft

__all__ = ["ClosedLoopScaling", "closed_loop", "closed_loop_h2"]


def closed_loop(P, K, nmeas: int | None = None, ncon: int | None = None) -> UncertainStateSpace:
    """Closed loop ``F_l(P(δ), K)`` of a generalised plant with a controller, checked for H2.

    Parameters
    ----------
    P : UncertainStateSpace or control.StateSpace
        Generalised plant, inputs ``[w; u]`` and outputs ``[z; y]``.
    K : control.StateSpace
        Controller with ``nmeas`` inputs and ``ncon`` outputs.
    nmeas : int, optional
        Number of measurements (default ``K.ninputs``).
    ncon : int, optional
        Number of controls (default ``K.noutputs``).

    Returns
    -------
    UncertainStateSpace
        Affine closed loop from ``w`` to ``z`` with ``D = 0`` for every δ.

    Raises
    ------
    ValueError
        If the interconnection is not affine (see
        :func:`ctrl_uncertain.robust.interconnect.lft`), or the closed loop has a
        feedthrough for some δ (infinite H2 norm; use ``D₁₁ = 0`` and a strictly
        proper controller).

    Examples
    --------
    >>> import control
    >>> P = control.ss(-1.0, [[1.0, 1.0]], [[1.0], [1.0]], [[0.0, 0.0], [0.0, 0.0]])
    >>> closed_loop(P, control.ss(-5.0, 1.0, -1.0, 0.0)).shape
    (2, 1, 1)
    """
    if isinstance(K, UncertainStateSpace) or not isinstance(
        K, (control.StateSpace, control.TransferFunction)
    ):
        raise ValueError(f"K: expected a certain control.StateSpace, got {type(K).__name__}")
    cl = uss_lft(P, K, nmeas=nmeas, ncon=ncon)
    n = cl.shape[0]
    Dall = np.concatenate([cl.nominal.D[None], cl.basis[:, n:, n:]])
    if np.any(Dall != 0):
        raise ValueError(
            "K: the closed loop has a nonzero feedthrough D (for some delta), so its H2 "
            "norm is infinite; use a plant with D11 = 0 and a strictly proper controller"
        )
    return cl


@dataclass(frozen=True)
class ClosedLoopScaling:
    """Time scale and diagonal state scaling shared by every δ of a closed loop.

    ``Ã = T⁻¹ A T / ω₀``, ``B̃ = T⁻¹ B / √ω₀``, ``C̃ = C T / √ω₀`` with
    ``T = diag(d)`` realise ``G̃(s) = G(ω₀ s)``, so ``‖G‖₂² = ω₀ ‖G̃‖₂²``.

    Parameters
    ----------
    w0 : float
        Time scale ω₀ (rad/s).
    d : numpy.ndarray
        Diagonal of ``T``.
    n : int
        Number of states.

    Examples
    --------
    >>> s = ClosedLoopScaling(2.0, np.ones(1), 1)
    >>> s.w0
    2.0
    """

    w0: float
    d: np.ndarray
    n: int

    @classmethod
    def from_matrix(cls, a) -> ClosedLoopScaling:
        """Scaling for a (nominal) state matrix: ω₀ = spectral radius, balanced states.

        Parameters
        ----------
        a : array_like, shape (n, n)
            State matrix.

        Returns
        -------
        ClosedLoopScaling
            The scaling.

        Examples
        --------
        >>> ClosedLoopScaling.from_matrix([[-1e4, 0.0], [0.0, -1.0]]).w0
        10000.0
        """
        a = np.asarray(a, dtype=float)
        w0 = time_scale(a)
        return cls(w0, balance_states(a / w0), a.shape[0])

    def apply(self, S: np.ndarray) -> np.ndarray:
        """Scale stacked packed realisations ``[A B; C D]`` of shape (N, n + p, n + m).

        Parameters
        ----------
        S : numpy.ndarray
            Packed matrices (D is left as is).

        Returns
        -------
        numpy.ndarray
            ``[Ã B̃; C̃ D]`` of the same shape.

        Examples
        --------
        >>> s = ClosedLoopScaling(4.0, np.ones(1), 1)
        >>> s.apply(np.array([[[-4.0, 2.0], [2.0, 0.0]]])).tolist()
        [[[-1.0, 1.0], [1.0, 0.0]]]
        """
        n, d, w0 = self.n, self.d, self.w0
        out = np.array(S, dtype=float, copy=True)
        out[:, :n, :n] = S[:, :n, :n] / d[:, None] * d[None, :] / w0
        out[:, :n, n:] = S[:, :n, n:] / d[:, None] / np.sqrt(w0)
        out[:, n:, :n] = S[:, n:, :n] * d[None, :] / np.sqrt(w0)
        return out


def _h2_scaled(St: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Squared H2 norms (scaled units) and spectral abscissae of scaled realisations."""
    N = St.shape[0]
    A, B, C = St[:, :n, :n], St[:, :n, n:], St[:, n:, :n]
    absc = np.max(np.linalg.eigvals(A).real, axis=1) if n else np.full(N, -np.inf)
    val = np.full(N, np.inf)
    for s in np.flatnonzero(absc < 0):
        q = sla.solve_continuous_lyapunov(A[s], -(B[s] @ B[s].T))
        val[s] = max(float(np.einsum("ij,jk,ik->", C[s], 0.5 * (q + q.T), C[s])), 0.0)
    return val, absc


def closed_loop_h2(cl: UncertainStateSpace, deltas, scaling: ClosedLoopScaling | None = None):
    """H2 norms and spectral abscissae of an affine closed loop at many δ.

    Parameters
    ----------
    cl : UncertainStateSpace
        Closed loop with ``D = 0`` (see :func:`closed_loop`).
    deltas : array_like, shape (N, k)
        Parameter values (any magnitude).
    scaling : ClosedLoopScaling, optional
        Default: from the nominal ``A``.

    Returns
    -------
    h2 : numpy.ndarray, shape (N,)
        ``‖T(δ)‖₂`` (``inf`` where unstable).
    abscissa : numpy.ndarray, shape (N,)
        ``max Re λ(A(δ))`` in rad/s.

    Raises
    ------
    ValueError
        If ``deltas`` has the wrong shape.

    Examples
    --------
    >>> import control
    >>> cl = UncertainStateSpace(control.ss(-2.0, 1.0, 1.0, 0.0), [np.diag([1.0, 0.0])])
    >>> h, a = closed_loop_h2(cl, [[0.0], [1.0]])
    >>> np.round(h**2, 12).tolist(), a.tolist()
    ([0.25, 0.5], [-2.0, -1.0])
    """
    if scaling is None:
        scaling = ClosedLoopScaling.from_matrix(cl.nominal.A)
    S = scaling.apply(cl.matrices(deltas))
    val, absc = _h2_scaled(S, cl.shape[0])
    return np.sqrt(val * scaling.w0), absc * scaling.w0
