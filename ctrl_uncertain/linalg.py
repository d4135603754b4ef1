"""Numerics shared by several stages: time bases, scaling, balancing, gramian solves.

A lightly damped modal model in physical units has natural frequencies near 1e5 rad/s
and modal constants up to 1e10; a Lyapunov solve on it in raw units can return an
indefinite gramian (``notes/findings.md``, "H2 computations at HDD scale"). The
companion form is the parameterisation, not the numerics: every stage that solves a
Lyapunov/Stein equation or a least-squares problem on such a model first

1. **scales time**: ``A/ω0, B/ω0, C`` realises ``G̃(s) = G(ω0 s)`` (:func:`time_scale`),
   so that ``‖G‖₂² = ω0 ‖G̃‖₂²`` and the observability gramian is ``Q = Q̃/ω0``;
2. **balances states**: a diagonal similarity from :func:`scipy.linalg.matrix_balance`
   (no permutation, :func:`balance_states`), which keeps every structural zero and is
   undone exactly by element-wise scaling.

Used by the reduction stage (H2 norms, truncation, refinements), the uncertain-model
discretisation, robust analysis and synthesis, and the plots.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = [
    "balance_states",
    "check_same_timebase",
    "is_discrete",
    "solve_observability_gramian",
    "time_scale",
]


def is_discrete(sys) -> bool:
    """True for a discrete-time python-control system (``dt`` > 0 or True).

    Parameters
    ----------
    sys : control.LTI
        System to test.

    Returns
    -------
    bool
        ``sys.isdtime(strict=True)``: False for continuous time and for ``dt=None``.
    """
    return bool(sys.isdtime(strict=True))


def check_same_timebase(name: str, sys, ref, ref_name: str) -> None:
    """Raise if two systems are not both continuous or discrete with the same ``dt``.

    Parameters
    ----------
    name : str
        Argument name of ``sys`` for the message.
    sys : control.LTI
        System to check.
    ref : control.LTI
        Reference system.
    ref_name : str
        Argument name of ``ref``.

    Raises
    ------
    ValueError
        If one is continuous and the other discrete, or their sample times differ.

    Examples
    --------
    >>> import control
    >>> g = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> check_same_timebase("reduced", g, g, "full")
    """

    def kind(s):
        return "continuous" if not is_discrete(s) else f"discrete (dt = {s.dt})"

    if is_discrete(sys) != is_discrete(ref) or (
        is_discrete(sys) and sys.dt is not True and ref.dt is not True and sys.dt != ref.dt
    ):
        raise ValueError(
            f"{name}: is {kind(sys)} but {ref_name} is {kind(ref)}; mixing continuous and "
            "discrete models (or different sample times) is not supported"
        )


def time_scale(a) -> float:
    """Return the time scale ω0 used to normalise a state matrix.

    Parameters
    ----------
    a : array_like, shape (n, n)
        State matrix in physical units (rad/s).

    Returns
    -------
    float
        The largest eigenvalue modulus of ``a`` (1.0 when all are zero or the
        matrix is empty), so that ``a / ω0`` has spectral radius 1.

    Examples
    --------
    >>> round(time_scale([[0.0, 1.0], [-1e10, -2e3]]), 6)
    100000.0
    """
    a = np.asarray(a, dtype=float)
    if a.size == 0:
        return 1.0
    # balance first: the spectral radius of a raw companion block is exact
    # anyway, but the eigenvalue solver is more accurate on a balanced matrix
    ab = sla.matrix_balance(a, permute=False)[0]
    rho = float(np.max(np.abs(np.linalg.eigvals(ab))))
    return rho if rho > 0 and np.isfinite(rho) else 1.0


def balance_states(a) -> np.ndarray:
    """Diagonal state scaling ``d`` that balances a state matrix.

    Parameters
    ----------
    a : array_like, shape (n, n)
        State matrix.

    Returns
    -------
    numpy.ndarray, shape (n,)
        Scaling vector (powers of 2): with ``T = diag(d)``, ``T⁻¹ a T`` is
        balanced. Structural zeros of ``a`` (and of ``T⁻¹B``, ``CT``) are kept.

    Examples
    --------
    >>> d = balance_states([[0.0, 1.0], [-1e10, -2e3]])
    >>> bool(d[1] / d[0] > 1e4)
    True
    """
    a = np.asarray(a, dtype=float)
    if a.size == 0:
        return np.ones(0)
    _, (scale, _) = sla.matrix_balance(a, permute=False, separate=True)
    return np.asarray(scale, dtype=float)


def solve_observability_gramian(
    a: np.ndarray, c: np.ndarray, discrete: bool = False
) -> np.ndarray:
    """Observability gramian ``Aᵀ Q + Q A + Cᵀ C = 0`` via scaling + balancing.

    With ``Ã = T⁻¹ (A/ω0) T`` and ``C̃ = C T`` the scaled gramian solves
    ``Ãᵀ Q̃ + Q̃ Ã + C̃ᵀ C̃ = 0``; then ``Q = T⁻ᵀ Q̃ T⁻¹ / ω0`` (element-wise,
    exact in floating point up to rounding of each entry).

    Parameters
    ----------
    a : ndarray, shape (n, n)
        Stable state matrix (not checked here).
    c : ndarray, shape (p, n)
        Output matrix.
    discrete : bool, optional
        Solve the Stein equation ``Aᵀ Q A − Q + Cᵀ C = 0`` instead (balancing only).

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric ``Q`` in the original coordinates and time units.
    """
    if discrete:
        d = balance_states(a)
        at = a / d[:, None] * d[None, :]
        ct = c * d[None, :]
        qt = sla.solve_discrete_lyapunov(at.T, ct.T @ ct)
        qt = 0.5 * (qt + qt.T)
        return qt / np.outer(d, d)
    w0 = time_scale(a)
    d = balance_states(a / w0)
    at = (a / w0) / d[:, None] * d[None, :]
    ct = c * d[None, :]
    qt = sla.solve_continuous_lyapunov(at.T, -(ct.T @ ct))
    qt = 0.5 * (qt + qt.T)
    return qt / np.outer(d, d) / w0


def _scaled_lstsq(m: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Real least squares of stacked real/imaginary parts, columns normalised.

    ``argmin_x ‖M x − y‖`` over real ``x`` for complex ``M`` (rows, columns) and ``y``:
    the columns of the bases fitted here differ by decades (``s/den`` and ``1/den``
    by ~ω), and an unscaled SVD cut-off would drop the small ones.
    """
    mr = np.concatenate([m.real, m.imag], axis=0)
    yr = np.concatenate([y.real, y.imag], axis=0)
    s = np.linalg.norm(mr, axis=0)
    s[s == 0] = 1.0
    sol = np.linalg.lstsq(mr / s, yr, rcond=None)[0]
    return sol / s
