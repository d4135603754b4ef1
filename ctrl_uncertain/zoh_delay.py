"""Exact zero-order hold with a computation delay: the sampled plant (shared numerics).

A continuous plant ``ẋ = A x + B u(t − τ)``, ``y = C x + D u(t − τ)``, driven by a
zero-order hold at sample time ``T`` and sampled at ``t = kT``, with the delay split
as ``τ = m T + ε``, ``m`` an integer and ``0 ≤ ε < T``, is exactly (Åström &
Wittenmark, *Computer-Controlled Systems*, 3rd ed. 1997, §2.3; Franklin, Powell &
Workman, *Digital Control of Dynamic Systems*, 3rd ed. 1998, §4.3.4, the modified
z-transform)::

    x_{k+1} = Φ x_k + Γ₀ u_{k−m} + Γ₁ u_{k−m−1},     y_k = C x_k + D u_{k−m−1}   (ε > 0)
    x_{k+1} = Φ x_k + Γ  u_{k−m},                    y_k = C x_k + D u_{k−m}     (ε = 0)

    Φ = e^{AT},  Γ(t) = ∫₀ᵗ e^{As} ds B,  Γ = Γ(T),  Γ₀ = Γ(T − ε),  Γ₁ = Γ(T) − Γ(T − ε),

all read off one matrix exponential ``exp([[A, B], [0, 0]] t) = [[e^{At}, Γ(t)], [0, I]]``
(Van Loan 1978).  In the z-domain, for ε > 0,

    G_d(z) = z^{−m} [ C (zI − Φ)⁻¹ (Γ₀ + Γ₁ z⁻¹) + D z⁻¹ ].                        (DZ)

(Over one sample ``[kT, (k+1)T)`` the delayed held input is ``u_{k−m−1}`` until
``kT + ε`` and ``u_{k−m}`` after it; ``Γ₁ = e^{A(T−ε)} Γ(ε)`` carries the first piece
to the end of the sample, ``Γ₀`` the second.)

Used by :mod:`ctrl_uncertain.uncertainty.discretize` (the discretised plant and its
uncertain versions) and :func:`ctrl_uncertain.data.zoh_response` (the measured FRF), so
that both sample a plant with exactly the same expression.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla

__all__ = ["delay_fraction", "split_delay"]

_CHUNK = 64  # points per stacked matrix exponential


def split_delay(sample_time: float, delay: float) -> tuple[int, float]:
    """Split ``delay = m · sample_time + ε`` with ``0 ≤ ε < sample_time`` (eq. DZ).

    A remainder within ``1e-12 · sample_time`` of 0 or of a full sample is rounded to a
    whole number of samples, so that a delay of k samples computed in floating point is
    the integer delay it stands for.

    Parameters
    ----------
    sample_time : float
        Sample (hold) time T in s, > 0.
    delay : float
        Delay τ ≥ 0 in s.

    Returns
    -------
    m : int
        Whole samples.
    eps : float
        Fraction ε in s (0 when τ is a multiple of T).
    """
    m = int(math.floor(delay / sample_time))
    eps = delay - m * sample_time
    tol = 1e-12 * sample_time
    if eps < tol:
        eps = 0.0
    elif sample_time - eps < tol:
        m, eps = m + 1, 0.0
    return m, eps


def delay_fraction(hold_time: float | None, delay: float) -> float:
    """The fraction ε of ``delay`` within a hold period, 0 for continuous data (eq. DZ).

    Parameters
    ----------
    hold_time : float or None
        Hold time h in s; None for continuous-time data.
    delay : float
        Delay τ ≥ 0 of the held input in s.

    Returns
    -------
    float
        ``ε`` of :func:`split_delay` (0 when ``hold_time`` is None).
    """
    return 0.0 if hold_time is None else split_delay(hold_time, float(delay))[1]


def _augmented(S: np.ndarray, n: int) -> np.ndarray:
    """``[[A, B], [0, 0]]`` for stacked packed ``[A B; C D]`` (N, n + ny, n + nu)."""
    N, nu = S.shape[0], S.shape[2] - n
    M = np.zeros((N, n + nu, n + nu))
    M[:, :n, :] = S[:, :n, :]
    return M


def _scaling(M0: np.ndarray, Mi: np.ndarray) -> np.ndarray:
    """Diagonal similarity (powers of 2) balancing the pattern ``|M₀| + Σ|M_i|``."""
    if M0.shape[0] == 0:
        return np.ones(0)
    pat = np.abs(M0) + np.abs(Mi).sum(axis=0)
    _, (s, _) = sla.matrix_balance(pat, permute=False, separate=True)
    return np.asarray(s, dtype=float)


def _expm_scaled(M: np.ndarray, t: float, s: np.ndarray) -> np.ndarray:
    """``exp(M t)`` for a stack, computed on ``T⁻¹ M T`` (``T = diag(s)``) and mapped back."""
    out = np.empty_like(M)
    Mt = M * t / s[:, None] * s[None, :]
    for i in range(0, M.shape[0], _CHUNK):
        out[i : i + _CHUNK] = sla.expm(Mt[i : i + _CHUNK])
    return out * s[:, None] / s[None, :]


def _zoh_parts(EM_T: np.ndarray, EM_0: np.ndarray | None, n: int):
    """``(Φ, Γ₀, Γ₁)`` from ``exp(M T)`` and ``exp(M (T − ε))`` (None when ε = 0)."""
    Phi, G = EM_T[:, :n, :n], EM_T[:, :n, n:]
    if EM_0 is None:
        return Phi, G, None
    G0 = EM_0[:, :n, n:]
    return Phi, G0, G - G0


def _assemble(Phi, G0, G1, C, D, m: int, const: bool) -> np.ndarray:
    """Packed discrete ``[A_d B_d; C_d D_d]`` (stack) with the input-delay chain.

    Linear in ``(Φ, Γ₀, Γ₁, C, D)``; ``const=False`` leaves out the constant shift
    entries of the chain (for derivatives).  States: ``x`` then ``z_1 … z_M`` with
    ``z_j = u_{k−j}``; ``G1`` is None when ε = 0.
    """
    N, n, nu = G0.shape
    ny = C.shape[1]
    M = m + (G1 is not None)
    nd = n + M * nu
    S = np.zeros((N, nd + ny, nd + nu))

    def col(j: int) -> slice:  # where u_{k-j} lives: the input (j = 0) or chain state z_j
        return slice(nd, nd + nu) if j == 0 else slice(n + (j - 1) * nu, n + j * nu)

    S[:, :n, :n] = Phi
    S[:, :n, col(m)] += G0
    if G1 is not None:
        S[:, :n, col(m + 1)] += G1
    S[:, nd:, :n] = C
    S[:, nd:, col(M)] += D
    if const and M:
        eye = np.eye(nu)
        for j in range(1, M + 1):  # z_j(k+1) = u_{k-j+1}
            S[:, n + (j - 1) * nu : n + j * nu, col(j - 1)] = eye
    return S


def _exact(
    S: np.ndarray, n: int, Ts: float, m: int, eps: float, s: np.ndarray, late_d: bool = False
) -> np.ndarray:
    """Packed exactly sampled ``[A_d B_d; C_d D_d]`` (eq. DZ) of stacked packed ``[A B; C D]``.

    ``late_d`` (ε = 0 only): sample D as ``D z⁻¹``, the ε → 0⁺ limit of eq. DZ
    (``Γ₀ = Γ``, ``Γ₁ = 0``; see ``delayed_feedthrough`` in
    :mod:`ctrl_uncertain.uncertainty.discretize`).
    """
    M = _augmented(S, n)
    EM_T = _expm_scaled(M, Ts, s)
    EM_0 = _expm_scaled(M, Ts - eps, s) if eps > 0 else None
    Phi, G0, G1 = _zoh_parts(EM_T, EM_0, n)
    if late_d:  # D z⁻¹: the ε → 0⁺ limit, Γ₁ = 0
        G1 = np.zeros_like(G0)
    return _assemble(Phi, G0, G1, S[:, n:, :n], S[:, n:, n:], m, const=True)
