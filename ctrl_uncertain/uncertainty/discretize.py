"""Sampling an uncertain continuous model: exact ZOH with a computation delay (issue 9).

Exact ZOH with an input delay
-----------------------------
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

Delayed feedthrough.  With ε = 0 the feedthrough ``D`` acts at once, ``y_k = … + D u_{k−m}``.
When ``D`` stands for stiff modes far above the band (out-of-band stiffness), the real
plant is strictly proper: those modes settle within one sample, so at ``t = kT`` they
show the static response to the *previous* held input.  ``delayed_feedthrough=True``
samples ``D`` as ``D z⁻¹``, i.e. the ε → 0⁺ limit of the ε > 0 formula (``Γ₀ = Γ``,
``Γ₁ = 0``, ``y_k = C x_k + D u_{k−m−1}``); it has no effect on a model whose ``D`` is
zero for every δ.  The functions here default to the exact ZOH;
:func:`~ctrl_uncertain.robust.sampled_problem` (the design model) turns it on for
``delay = 0``.

The past inputs ``u_{k−1}, …, u_{k−M}`` (``M = m + 1`` if ε > 0, else ``m``) become
``M · nu`` extra states after the plant's, ``z_1 = u_{k−1}`` first, so the result is an
ordinary state-space model ``(A_d, B_d, C_d, D_d)`` of order ``n + M nu``; with ε > 0 its
feedthrough is zero.

Affine first-order model (:func:`c2d_uncertain`)
------------------------------------------------
The map ``[A B](δ) ↦ (Φ, Γ₀, Γ₁)`` is analytic but not affine.  :func:`c2d_uncertain`
keeps the model affine in δ by its first-order Taylor expansion at δ = 0::

    S_d(δ) ≈ S_d(0) + Σ_i δ_i ∂S_d/∂δ_i(0),

where, with ``M₀ = [[A₀, B₀], [0, 0]]`` and ``M_i = [[A_i, B_i], [0, 0]]`` (the basis), the
exact derivative of ``exp(M t)`` in direction ``M_i`` is the Fréchet derivative
``L(M₀t, M_it)``, the upper-right block of one exponential of a block-triangular matrix
(Van Loan, "Computing integrals involving the matrix exponential", *IEEE TAC* 23, 1978;
Najfeld & Havel, *Adv. Appl. Math.* 16, 1995)::

    exp([[M₀, M_i], [0, M₀]] t) = [[e^{M₀t}, L(M₀t, M_it)], [0, e^{M₀t}]].

``C`` and ``D`` are unchanged by sampling, so their basis is exact.  No finite
differences: every derivative is exact to rounding.

Approximation error.  The remainder is the second-order Taylor term,
``R(δ) = ½ d²/dα² S_d(α δ)|₀ + O(‖δ‖³) = O(‖δ‖²)``, whose leading part is the
(1, 3) block of ``exp([[M₀, E, 0], [0, M₀, E], [0, 0, M₀]] t)`` with ``E = Σ δ_i M_i``
(Mathias, *SIAM J. Matrix Anal. Appl.* 17, 1996).
:func:`~ctrl_uncertain.uncertainty.discretization_error` (module
:mod:`ctrl_uncertain.uncertainty.discretize_error`) measures the true error at every
vertex (≤ 2^k) and at seeded random samples (poles, matrices, frequency response) and
reports this second-order estimate beside it.  For a lightly damped mode whose
frequency moves by Δω the rotation ``e^{jΔωT}`` is replaced by ``1 + jΔωT``: the
affine model's poles move *outwards* by about ``(ΔωT)²/2``, a loss of damping that
matters when it is comparable with ``ζωT``.

Which is used where
-------------------
* the **affine approximant** (:func:`c2d_uncertain`) for everything that needs a model
  affine in δ: the LFT, ``robust_h2syn``'s scenario model, the guaranteed bound;
* the **exact per-point discretisation** (:func:`c2d_exact`, and :func:`c2d_delay` for a
  single certain plant, e.g. an identified one) for evaluating worst cases: the closed
  loop on exactly sampled vertices, samples and plants
  (:func:`ctrl_uncertain.robust.sampled_h2_analysis`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import control
import numpy as np
import scipy.linalg as sla

from .._validation import check_statespace
from ._registry import as_uncertain

if TYPE_CHECKING:  # annotations only: uss.py imports this module for UncertainStateSpace.c2d
    from .uss import UncertainStateSpace

__all__ = ["c2d_delay", "c2d_exact", "c2d_uncertain"]

_CHUNK = 64  # points per stacked matrix exponential


# ------------------------------------------------------------------------------ checks
def _check_sampling(Ts, delay) -> tuple[float, float, int, float]:
    """Validate ``Ts`` and ``delay``; split ``delay = m Ts + eps`` with ``0 <= eps < Ts``."""
    for name, val in (("Ts", Ts), ("delay", delay)):
        if isinstance(val, bool) or not isinstance(val, (int, float, np.integer, np.floating)):
            raise ValueError(f"{name}: expected a number in s, got {val!r}")
    Ts, delay = float(Ts), float(delay)
    if not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts: sample time must be positive and finite, got {Ts!r}")
    if not (math.isfinite(delay) and delay >= 0):
        raise ValueError(f"delay: must be finite and non-negative, got {delay!r}")
    m = int(math.floor(delay / Ts))
    eps = delay - m * Ts
    tol = 1e-12 * Ts
    if eps < tol:
        eps = 0.0
    elif Ts - eps < tol:
        m, eps = m + 1, 0.0
    return Ts, delay, m, eps


def _delays_d(uss, eps: float, delayed_feedthrough) -> bool:
    """Whether ``D`` is sampled as ``D z⁻¹`` (module docstring; ε > 0 does it anyway)."""
    if not isinstance(delayed_feedthrough, (bool, np.bool_)):
        raise ValueError(
            f"delayed_feedthrough: expected True or False, got {delayed_feedthrough!r}"
        )
    n = uss.shape[0]
    has_d = np.any(uss.nominal.D != 0) or np.any(uss.basis[:, n:, n:] != 0)
    return bool(delayed_feedthrough) and eps == 0 and bool(has_d)


def _check_continuous(uss, name: str) -> UncertainStateSpace:
    uss = as_uncertain(uss, name)
    if uss.dt not in (0, None):
        raise ValueError(f"{name}: must be continuous time (dt = 0), got dt = {uss.dt}")
    return uss


# ---------------------------------------------------------------- matrix exponentials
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


def _expm_derivative(M0: np.ndarray, E: np.ndarray, t: float, s: np.ndarray, order: int):
    """Taylor coefficients ``(1/j!) d^j/dα^j exp((M₀ + αE_i) t)|₀`` for ``j = order``.

    One exponential of the block upper bidiagonal Toeplitz matrix with ``M₀`` on the
    diagonal and ``E_i`` above it (Van Loan 1978; Mathias 1996), for every ``E_i`` of the
    stack ``E`` (K, N, N); returns its (1, order + 1) block, shape (K, N, N).
    """
    K, N = E.shape[0], M0.shape[0]
    b = order + 1
    sc = M0 * t / s[:, None] * s[None, :]
    Es = E * t / s[:, None] * s[None, :]
    big = np.zeros((K, b * N, b * N))
    for j in range(b):
        big[:, j * N : (j + 1) * N, j * N : (j + 1) * N] = sc
        if j + 1 < b:
            big[:, j * N : (j + 1) * N, (j + 1) * N : (j + 2) * N] = Es
    out = np.empty((K, N, N))
    for i in range(0, K, _CHUNK):
        out[i : i + _CHUNK] = sla.expm(big[i : i + _CHUNK])[:, :N, order * N :]
    return out * s[:, None] / s[None, :]


# --------------------------------------------------------------------------- assembly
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
    M = _augmented(S, n)
    EM_T = _expm_scaled(M, Ts, s)
    EM_0 = _expm_scaled(M, Ts - eps, s) if eps > 0 else None
    Phi, G0, G1 = _zoh_parts(EM_T, EM_0, n)
    if late_d:  # D z⁻¹: the ε → 0⁺ limit, Γ₁ = 0
        G1 = np.zeros_like(G0)
    return _assemble(Phi, G0, G1, S[:, n:, :n], S[:, n:, n:], m, const=True)


def _model_scaling(uss: UncertainStateSpace) -> np.ndarray:
    n = uss.shape[0]
    M0 = _augmented(uss.matrices(np.zeros((1, uss.n_params)))[0][None], n)[0]
    Mi = _augmented(uss.basis, n) if uss.n_params else np.zeros((0, *M0.shape))
    return _scaling(M0, Mi)


def _like(uss: UncertainStateSpace, S0: np.ndarray, nd: int, Ts: float) -> control.StateSpace:
    nom = uss.nominal
    return control.StateSpace(
        S0[:nd, :nd],
        S0[:nd, nd:],
        S0[nd:, :nd],
        S0[nd:, nd:],
        Ts,
        inputs=list(nom.input_labels),
        outputs=list(nom.output_labels),
    )


# ------------------------------------------------------------------------- public API
def c2d_delay(
    sys, Ts: float, delay: float = 0.0, *, delayed_feedthrough: bool = False
) -> control.StateSpace:
    """Exact ZOH discretisation of a continuous plant with an input (computation) delay.

    See the module docstring: ``τ = m T + ε``; the past inputs become ``M nu`` extra
    states (``M = m + 1`` if ε > 0, else ``m``), and eq. (DZ) is the transfer function.
    With ``delay = 0`` this is :func:`control.c2d` with ``method="zoh"`` (unless
    ``delayed_feedthrough``).

    Parameters
    ----------
    sys : control.StateSpace
        Continuous-time plant.
    Ts : float
        Sample time T in s, > 0.
    delay : float, optional
        Input delay τ ≥ 0 in s (computation, DAC): any multiple or fraction of ``Ts``.
    delayed_feedthrough : bool, optional
        Sample ``D`` as ``D z⁻¹`` when the delay is a whole number of samples (module
        docstring: out-of-band stiffness settles within one sample); default False,
        the exact ZOH.  No effect when ``D`` is zero for every δ.

    Returns
    -------
    control.StateSpace
        Discrete plant with ``dt = Ts``, the same input and output labels, states
        ``(x, u_{k−1}, …, u_{k−M})``.

    Raises
    ------
    ValueError
        If ``sys`` is not continuous time, ``Ts`` is not positive or ``delay`` negative.
    TypeError
        If ``sys`` is not a ``control.StateSpace``.

    Examples
    --------
    >>> import control
    >>> g = control.ss(-1.0, 1.0, 1.0, 0.0)
    >>> gd = c2d_delay(g, 0.1, delay=0.05)
    >>> gd.nstates, gd.dt
    (2, 0.1)
    >>> ref = control.c2d(g, 0.1)                        # no delay: plain ZOH
    >>> bool(np.allclose(c2d_delay(g, 0.1).A, ref.A))
    True
    """
    check_statespace(sys, "sys")
    uss = _check_continuous(sys, "sys")
    S = c2d_exact(uss, np.zeros((1, 0)), Ts, delay, delayed_feedthrough=delayed_feedthrough)[0]
    nd = S.shape[0] - sys.noutputs
    return _like(uss, S, nd, float(Ts))


def c2d_exact(
    uss, deltas, Ts: float, delay: float = 0.0, *, delayed_feedthrough: bool = False
) -> np.ndarray:
    """Exact ZOH discretisation (with input delay) of an uncertain model at many δ.

    For every row ``δ`` of ``deltas`` the continuous ``[A B; C D](δ)`` is sampled
    exactly as in the module docstring (stacked matrix exponentials, one per point,
    on a common balanced scaling).  Use it to evaluate worst cases on exactly sampled
    plants; :func:`c2d_uncertain` is its first-order affine approximation.

    Parameters
    ----------
    uss : UncertainStateSpace or control.StateSpace
        Continuous-time model.
    deltas : array_like, shape (N, k)
        Parameter values (not checked against the box).
    Ts : float
        Sample time in s, > 0.
    delay : float, optional
        Input delay τ ≥ 0 in s.
    delayed_feedthrough : bool, optional
        Sample ``D`` as ``D z⁻¹`` when the delay is a whole number of samples (module
        docstring: out-of-band stiffness settles within one sample); default False,
        the exact ZOH.  No effect when ``D`` is zero for every δ.

    Returns
    -------
    numpy.ndarray, shape (N, nd + ny, nd + nu)
        Packed discrete ``[A_d B_d; C_d D_d]`` per point, ``nd = n + M nu``, in the
        state order of :func:`c2d_uncertain` (so ``c2d_uncertain(uss, Ts,
        delay).matrices(deltas)`` approximates it).

    Raises
    ------
    ValueError
        If ``uss`` is not continuous time, ``deltas`` has the wrong shape, ``Ts`` is not
        positive or ``delay`` is negative.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.5, 0.0])])
    >>> S = c2d_exact(u, [[1.0]], 0.1)
    >>> round(float(S[0, 0, 0]), 12) == round(float(np.exp(-0.05)), 12)
    True
    """
    uss = _check_continuous(uss, "uss")
    Ts, _, m, eps = _check_sampling(Ts, delay)
    late_d = _delays_d(uss, eps, delayed_feedthrough)
    n = uss.shape[0]
    S = uss.matrices(deltas)
    return _exact(S, n, Ts, m, eps, _model_scaling(uss), late_d)


def c2d_uncertain(
    uss, Ts: float, delay: float = 0.0, *, delayed_feedthrough: bool = False
) -> UncertainStateSpace:
    """First-order affine ZOH discretisation (with input delay) of an uncertain model.

    Nominal: the exact discretisation of the nominal continuous model.  Basis: the
    exact derivatives ``∂S_d/∂δ_i`` at δ = 0, from Fréchet derivatives of the matrix
    exponential (block-triangular exponentials, Van Loan 1978; see the module
    docstring).  The model stays affine in the same δ, so its LFT, the robust synthesis
    and the guaranteed bound apply; the error is ``O(‖δ‖²)`` (second-order Taylor
    remainder), measured by :func:`~ctrl_uncertain.uncertainty.discretization_error`.
    Evaluate worst cases on exactly sampled points with :func:`c2d_exact`.

    Parameters
    ----------
    uss : UncertainStateSpace or control.StateSpace
        Continuous-time model.
    Ts : float
        Sample time in s, > 0.
    delay : float, optional
        Input (computation) delay τ ≥ 0 in s.
    delayed_feedthrough : bool, optional
        Sample ``D`` as ``D z⁻¹`` when the delay is a whole number of samples (module
        docstring: out-of-band stiffness settles within one sample); default False,
        the exact ZOH.  No effect when ``D`` is zero for every δ.

    Returns
    -------
    UncertainStateSpace
        Discrete model with ``dt = Ts``, the same parameter names, states ``(x, u_{k−1},
        …, u_{k−M})``.

    Raises
    ------
    ValueError
        If ``uss`` is not continuous time, ``Ts`` is not positive or ``delay`` negative.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.5, 0.0])])
    >>> ud = c2d_uncertain(u, 0.1)
    >>> ud.dt, round(float(ud.basis[0, 0, 0]), 6)        # d/dδ exp(-(1 - δ/2) 0.1) at 0
    (0.1, 0.045242)
    """
    uss = _check_continuous(uss, "uss")
    Ts, _, m, eps = _check_sampling(Ts, delay)
    late_d = _delays_d(uss, eps, delayed_feedthrough)
    n, k = uss.shape[0], uss.n_params
    s = _model_scaling(uss)
    S0 = uss.matrices(np.zeros((1, k)))
    nom = _exact(S0, n, Ts, m, eps, s, late_d)[0]
    nd = nom.shape[0] - uss.shape[1]
    basis = []
    if k:
        M0 = _augmented(S0, n)[0]
        Mi = _augmented(uss.basis, n)
        LT = _expm_derivative(M0, Mi, Ts, s, order=1)
        L0 = _expm_derivative(M0, Mi, Ts - eps, s, order=1) if eps > 0 else None
        Phi, G0, G1 = _zoh_parts(LT, L0, n)
        G1 = np.zeros_like(G0) if late_d else G1
        Cb, Db = uss.basis[:, n:, :n], uss.basis[:, n:, n:]
        basis = list(_assemble(Phi, G0, G1, Cb, Db, m, const=False))
    return type(uss)(_like(uss, nom, nd, Ts), basis, names=uss.names, ranges=uss.ranges)
