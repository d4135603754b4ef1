"""H2 norms and gramians of HDD-scale state-space models (paper eqs. 28-29).

A lightly damped modal model in physical units has natural frequencies near
1e5 rad/s and modal constants up to 1e10; a Lyapunov solve on it in raw units
can return an indefinite gramian (see ``notes/findings.md``, "H2 computations
at HDD scale"). Every gramian here is therefore computed after time scaling and
state balancing (:mod:`ctrl_uncertain.linalg`).

The module also splits a realization into its marginal/unstable part (for
example the rigid-body double pole at 0 of an HDD VCM response, ``b0/s²``) and
its stable part, which model reduction (paper §IV) and the H2 refinement
(eqs. 22-31) need.

Discrete time (``sys.dt`` > 0 or True, the paper's future work): the gramians
solve the Stein (discrete Lyapunov) equations ``Aᵀ Q A − Q + Cᵀ C = 0`` and
``A P Aᵀ − P + B Bᵀ = 0``, and the H2 norm is

    ‖G‖₂² = Σ_{k≥0} ‖h_k‖_F² = (1/2π) ∫_{−π}^{π} ‖G(e^{jθ})‖_F² dθ
          = tr(Bᵀ Q B + Dᵀ D),                                             (H2d)

with ``h_0 = D``, ``h_k = C A^{k−1} B`` (no factor ``dt``, as MATLAB's
``norm``). Time scaling does not apply; states are still balanced. "Marginal"
then means ``|z| >= 1 − 1e-6`` (e.g. the ZOH image of a rigid body, a double
pole at z = 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from .._validation import check_statespace
from ..linalg import balance_states, is_discrete, solve_observability_gramian, time_scale

__all__ = [
    "MarginalSplit",
    "controllability_gramian",
    "h2_norm",
    "marginal_split",
    "observability_gramian",
]

#: eigenvalues with ``Re λ >= -MARGINAL_RTOL * ω0`` (discrete: ``|z| >= 1 - MARGINAL_RTOL``)
#: count as marginal/unstable
MARGINAL_RTOL = 1e-6


def _check_stable(sys: control.StateSpace, name: str) -> None:
    if sys.nstates == 0:
        return
    if is_discrete(sys):
        eig = np.linalg.eigvals(sla.matrix_balance(np.asarray(sys.A, float), permute=False)[0])
        if np.max(np.abs(eig)) >= 1.0 - MARGINAL_RTOL:
            worst = eig[np.argmax(np.abs(eig))]
            raise ValueError(
                f"{name}: discrete-time system is not asymptotically stable (pole {worst:.6g}, "
                f"|z| = {abs(worst):.6g}); its H2 norm is infinite"
            )
        return
    w0 = time_scale(sys.A)
    d = balance_states(sys.A / w0)
    eig = np.linalg.eigvals((sys.A / w0) / d[:, None] * d[None, :])
    if np.max(eig.real) >= -MARGINAL_RTOL:
        worst = eig[np.argmax(eig.real)] * w0
        raise ValueError(
            f"{name}: system is not asymptotically stable (pole {worst:.6g}); "
            "its H2 norm is infinite"
        )


def observability_gramian(sys: control.StateSpace) -> np.ndarray:
    """Observability gramian ``Q`` of a stable system, robust at HDD scale.

    Solves ``Aᵀ Q + Q A + Cᵀ C = 0`` (paper eq. 28 for the error system) on
    the time-scaled, state-balanced realization and maps the result back; for a
    discrete-time system the Stein equation ``Aᵀ Q A − Q + Cᵀ C = 0``.

    Parameters
    ----------
    sys : control.StateSpace
        Asymptotically stable continuous- or discrete-time system.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        Symmetric positive semi-definite gramian in the coordinates of ``sys``.

    Raises
    ------
    ValueError
        If ``sys`` is unstable, marginally stable or has non-finite entries.

    Examples
    --------
    >>> import control
    >>> q = observability_gramian(control.ss([[-2.0]], [[1.0]], [[1.0]], [[0.0]]))
    >>> float(q[0, 0])
    0.25
    """
    check_statespace(sys, "sys")
    _check_stable(sys, "sys")
    return solve_observability_gramian(
        np.asarray(sys.A, float), np.asarray(sys.C, float), is_discrete(sys)
    )


def controllability_gramian(sys: control.StateSpace) -> np.ndarray:
    """Controllability gramian ``P`` of a stable system, robust at HDD scale.

    Solves ``A P + P Aᵀ + B Bᵀ = 0`` (discrete: ``A P Aᵀ − P + B Bᵀ = 0``) as
    the observability gramian of the dual (transposed) system, with the same
    scaling and balancing.

    Parameters
    ----------
    sys : control.StateSpace
        Asymptotically stable continuous- or discrete-time system.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        Symmetric positive semi-definite gramian in the coordinates of ``sys``.

    Raises
    ------
    ValueError
        If ``sys`` is unstable, marginally stable or has non-finite entries.

    Examples
    --------
    >>> import control
    >>> p = controllability_gramian(control.ss([[-2.0]], [[3.0]], [[1.0]], [[0.0]]))
    >>> float(p[0, 0])
    2.25
    """
    check_statespace(sys, "sys")
    _check_stable(sys, "sys")
    return solve_observability_gramian(
        np.asarray(sys.A, float).T, np.asarray(sys.B, float).T, is_discrete(sys)
    )


def h2_norm(sys: control.StateSpace) -> float:
    """H2 norm of a stable system (continuous: strictly proper; or discrete time).

    ``‖G‖₂² = (1/2π) ∫ ‖G(jω)‖_F² dω = tr(Bᵀ Q B)`` (paper eq. 29), computed on
    the time-scaled system: ``‖G‖₂² = ω0 ‖G̃‖₂²`` with ``G̃(s) = G(ω0 s)``.
    Discrete time: ``‖G‖₂² = tr(Bᵀ Q B + Dᵀ D)`` with the Stein gramian (eq. H2d
    of this module), the root sum of squares of the impulse response; D is
    allowed.

    Parameters
    ----------
    sys : control.StateSpace
        Asymptotically stable system; strictly proper (``D = 0``) if continuous.

    Returns
    -------
    float
        The H2 norm (not squared).

    Raises
    ------
    ValueError
        If ``sys`` is not stable, has a nonzero feedthrough ``D`` (infinite
        norm) or non-finite entries.

    Examples
    --------
    >>> import control
    >>> round(h2_norm(control.ss([[-2.0]], [[1.0]], [[1.0]], [[0.0]])), 12)
    0.5
    """
    check_statespace(sys, "sys")
    if is_discrete(sys):
        dd = float(np.sum(np.asarray(sys.D, float) ** 2))
        if sys.nstates == 0:
            return float(np.sqrt(dd))
        _check_stable(sys, "sys")
        q = solve_observability_gramian(np.asarray(sys.A, float), np.asarray(sys.C, float), True)
        b = np.asarray(sys.B, float)
        return float(np.sqrt(max(float(np.trace(b.T @ q @ b)) + dd, 0.0)))
    if np.any(np.asarray(sys.D) != 0):
        raise ValueError("sys: nonzero feedthrough D, the H2 norm is infinite")
    if sys.nstates == 0:
        return 0.0
    _check_stable(sys, "sys")
    a, b, c = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C))
    w0 = time_scale(a)
    d = balance_states(a / w0)
    at = (a / w0) / d[:, None] * d[None, :]
    bt = (b / w0) / d[:, None]
    ct = c * d[None, :]
    qt = sla.solve_continuous_lyapunov(at.T, -(ct.T @ ct))
    # eq. 29 on the scaled system, then ‖G‖² = ω0 ‖G̃‖²
    val = float(np.trace(bt.T @ (0.5 * (qt + qt.T)) @ bt)) * w0
    if val < 0:
        # a negative value is rounding on a (nearly) zero norm
        val = 0.0
    return float(np.sqrt(val))


@dataclass(frozen=True)
class MarginalSplit:
    """Block-diagonalising similarity separating marginal and stable states.

    ``tinv @ A @ t = blockdiag(A_m, A_s)`` with the first ``n_marginal``
    coordinates marginal/unstable (``Re λ >= -1e-6 ω0``; discrete time
    ``|z| >= 1 − 1e-6``) and the rest stable.

    Parameters
    ----------
    t, tinv : numpy.ndarray
        The similarity and its inverse.
    n_marginal : int
        Number of marginal/unstable states.
    permutation : bool
        True when ``t`` is a permutation (the realization was already
        decoupled), so the marginal block is the original one, bit for bit.

    Examples
    --------
    >>> marginal_split([[-1.0, 0.0], [0.0, 0.0]]).n_marginal
    1
    """

    t: np.ndarray
    tinv: np.ndarray
    n_marginal: int
    permutation: bool

    def parts(self, sys: control.StateSpace):
        """Return ``(marginal, stable)`` parts of ``sys`` (D goes to ``stable``).

        Parameters
        ----------
        sys : control.StateSpace
            The system whose ``A`` produced this split.

        Returns
        -------
        tuple of control.StateSpace
            Marginal part (strictly proper) and stable part (with ``sys.D``).

        Examples
        --------
        >>> import control
        >>> g = control.ss([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -3.0]],
        ...                [[0.0], [2.0], [1.0]], [[1.0, 0.0, 1.0]], [[0.0]])
        >>> marg, stab = marginal_split(g.A).parts(g)
        >>> marg.nstates, stab.nstates
        (2, 1)
        """
        a = self.tinv @ sys.A @ self.t
        b = self.tinv @ sys.B
        c = sys.C @ self.t
        m = self.n_marginal
        zero_d = np.zeros_like(np.asarray(sys.D, dtype=float))
        marg = control.ss(a[:m, :m], b[:m], c[:, :m], zero_d, sys.dt)
        stab = control.ss(a[m:, m:], b[m:], c[:, m:], sys.D, sys.dt)
        return marg, stab


def _components(a: np.ndarray) -> list[np.ndarray]:
    """Connected components of the sparsity graph of ``a`` (decoupled blocks)."""
    n = a.shape[0]
    parent = list(range(n))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    rows, cols = np.nonzero(a)
    for i, j in zip(rows, cols, strict=True):
        ri, rj = find(int(i)), find(int(j))
        if ri != rj:
            parent[ri] = rj
    roots = np.array([find(i) for i in range(n)])
    return [np.flatnonzero(roots == r) for r in dict.fromkeys(roots.tolist())]


def marginal_split(a, *, discrete: bool = False) -> MarginalSplit:
    """Separate the marginal/unstable states of a state matrix from the stable ones.

    If ``a`` is already block diagonal up to a permutation (e.g. a modal form
    with a rigid-body block), the split is that permutation and the marginal
    block is kept exactly. Otherwise an ordered real Schur form
    ``Zᵀ A Z = [[A11, A12], [0, A22]]`` is computed on the scaled, balanced
    matrix and the coupling removed with the Sylvester equation
    ``A11 X - X A22 = -A12`` (unique, the spectra being disjoint).

    Parameters
    ----------
    a : array_like, shape (n, n)
        State matrix.
    discrete : bool, optional
        Discrete-time state matrix: marginal/unstable means ``|z| >= 1 − 1e-6``
        (no time scaling).

    Returns
    -------
    MarginalSplit
        The similarity, its inverse and the number of marginal states.

    Examples
    --------
    >>> s = marginal_split([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -3.0]])
    >>> s.n_marginal, s.permutation
    (2, True)
    """
    a = np.asarray(a, dtype=float)
    n = a.shape[0]
    if n == 0:
        return MarginalSplit(np.eye(0), np.eye(0), 0, True)
    w0 = 1.0 if discrete else time_scale(a)
    thr = 1.0 - MARGINAL_RTOL if discrete else -MARGINAL_RTOL

    def measure(ev):
        return np.abs(ev) if discrete else ev.real

    comps = _components(a)
    marg_idx, stab_idx, mixed = [], [], False
    for comp in comps:
        sub = a[np.ix_(comp, comp)] / w0
        sub = sla.matrix_balance(sub, permute=False)[0]
        re = measure(np.linalg.eigvals(sub))
        if np.all(re >= thr):
            marg_idx.extend(comp.tolist())
        elif np.all(re < thr):
            stab_idx.extend(comp.tolist())
        else:
            mixed = True
            break
    if not mixed:
        perm = np.array(sorted(marg_idx) + sorted(stab_idx), dtype=int)
        t = np.eye(n)[:, perm]
        return MarginalSplit(t, t.T.copy(), len(marg_idx), True)

    d = balance_states(a / w0)
    ab = (a / w0) / d[:, None] * d[None, :]
    if discrete:
        s, z, sdim = sla.schur(ab, output="real", sort=lambda re, im: np.hypot(re, im) >= thr)
    else:
        s, z, sdim = sla.schur(ab, output="real", sort=lambda re, im: re >= thr)
    m = int(sdim)
    a11, a12, a22 = s[:m, :m], s[:m, m:], s[m:, m:]
    # block diagonalise: [[I, -X], [0, I]] S [[I, X], [0, I]] = diag(A11, A22)
    # iff A11 X - X A22 + A12 = 0 (solve_sylvester solves a X + X b = q)
    x = sla.solve_sylvester(a11, -a22, -a12)
    upper = np.eye(n)
    upper[:m, m:] = x
    upper_inv = np.eye(n)
    upper_inv[:m, m:] = -x
    t = (d[:, None] * z) @ upper
    tinv = upper_inv @ (z.T / d[None, :])
    return MarginalSplit(t, tinv, m, False)
