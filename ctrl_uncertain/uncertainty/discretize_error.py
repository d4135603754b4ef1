"""Error of the affine discretisation against the exact one (issue 9).

:func:`discretization_error` compares :func:`~ctrl_uncertain.uncertainty.c2d_uncertain`
(first-order Taylor expansion in δ) with :func:`~ctrl_uncertain.uncertainty.c2d_exact`
at every vertex and at seeded random samples, and reports beside it the exact leading
remainder ``½ d²/dα² S_d(αδ)|₀`` (the (1, 3) block of a 3 × 3 block-bidiagonal matrix
exponential, Mathias 1996; see :mod:`ctrl_uncertain.uncertainty.discretize`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .._validation import as_finite_array, check_positive_int
from ..linalg import balance_states
from .discretize import (
    _assemble,
    _augmented,
    _check_continuous,
    _check_sampling,
    _expm_derivative,
    _model_scaling,
    _zoh_parts,
    c2d_exact,
    c2d_uncertain,
)
from .persist import PersistentResult

__all__ = ["DiscretizationError", "discretization_error"]


@dataclass(frozen=True, repr=False)
class DiscretizationError(PersistentResult):
    """Error of the affine discretisation against the exact one (:func:`discretization_error`).

    Every array has one entry per point (vertices first, then samples).

    Parameters
    ----------
    deltas : numpy.ndarray, shape (N, k)
        The points: every vertex, then the random samples.
    n_vertices : int
        Number of vertices among ``deltas``.
    pole_error : numpy.ndarray
        ``max_i |λ_i(A_aff) − λ_i(A_exact)|`` (poles matched one to one), dimensionless
        (z-plane); compare with ``1 − |λ|``, the damping margin of a pole.
    radius_error : numpy.ndarray
        ``max_i |λ_i(A_aff)| − |λ_i(A_exact)|`` over the matched poles (positive: some
        pole of the affine model is closer to the unit circle, i.e. less damped).
    matrix_error : numpy.ndarray
        ``‖T⁻¹ ΔX‖_F / ‖T⁻¹ X_exact‖_F``, the larger for ``X = A_d`` and ``X = B_d``,
        in the balanced state coordinates ``T`` of the nominal ``A_d`` (``C``, ``D`` are
        exact).
    second_order : numpy.ndarray
        The same relative measure of the leading remainder ``½ d²/dα² S_d(αδ)|₀``
        (the estimate of ``matrix_error``).
    frf_error : numpy.ndarray
        ``max_ω ‖G_aff(e^{jωT}) − G_exact(e^{jωT})‖_F / ‖G_exact(e^{jωT})‖_F`` on the grid.
    omega : numpy.ndarray
        The frequency grid (rad/s).

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.1, 0.0])])
    >>> err = discretization_error(u, 0.1, n_samples=3)
    >>> bool(err.max_frf_error < 1e-3)
    True
    """

    deltas: np.ndarray
    n_vertices: int
    pole_error: np.ndarray
    radius_error: np.ndarray
    matrix_error: np.ndarray
    second_order: np.ndarray
    frf_error: np.ndarray
    omega: np.ndarray

    @property
    def max_pole_error(self) -> float:
        """Largest pole error over every point."""
        return float(np.max(self.pole_error, initial=0.0))

    @property
    def max_matrix_error(self) -> float:
        """Largest relative matrix error over every point."""
        return float(np.max(self.matrix_error, initial=0.0))

    @property
    def max_frf_error(self) -> float:
        """Largest relative frequency-response error over every point."""
        return float(np.max(self.frf_error, initial=0.0))

    def summary(self) -> str:
        """One line per set (vertices, samples): worst pole, matrix and FRF errors.

        Returns
        -------
        str
            Two lines of text.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.1, 0.0])])
        >>> "vertices" in discretization_error(u, 0.1, n_samples=2).summary()
        True
        """
        v = self.n_vertices
        lines = []
        for label, sl in (("vertices", slice(0, v)), ("samples", slice(v, None))):
            if self.pole_error[sl].size == 0:
                continue
            lines.append(
                f"{label} ({self.pole_error[sl].size}): pole {np.max(self.pole_error[sl]):.3g}, "
                f"radius {np.max(self.radius_error[sl]):+.3g}, matrix "
                f"{np.max(self.matrix_error[sl]):.3g} (2nd-order estimate "
                f"{np.max(self.second_order[sl]):.3g}), FRF {np.max(self.frf_error[sl]):.3g}"
            )
        return "\n".join(lines)


def _frf(S: np.ndarray, nd: int, z: np.ndarray) -> np.ndarray:
    """``C (zI − A)⁻¹ B + D`` for a stack (N, …) on points ``z`` (L,): shape (N, L, ny, nu)."""
    A, B, C, D = S[:, :nd, :nd], S[:, :nd, nd:], S[:, nd:, :nd], S[:, nd:, nd:]
    N, L = S.shape[0], z.size
    out = np.empty((N, L, C.shape[1], B.shape[2]), dtype=complex)
    eye = np.eye(nd)
    for i in range(N):
        X = np.linalg.solve(z[:, None, None] * eye - A[i], np.broadcast_to(B[i], (L, *B[i].shape)))
        out[i] = C[i] @ X + D[i]
    return out


def _matched_pole_error(ea: np.ndarray, ee: np.ndarray) -> tuple[float, float]:
    """Largest ``|λ_a − λ_e|`` and ``|λ_a| − |λ_e|`` over one-to-one matched poles."""
    cost = np.abs(ea[:, None] - ee[None, :])
    r, c = linear_sum_assignment(cost)
    dmod = np.abs(ea[r]) - np.abs(ee[c])
    return float(np.max(cost[r, c], initial=0.0)), float(np.max(dmod, initial=-np.inf))


def discretization_error(
    uss, Ts: float, delay: float = 0.0, n_samples: int = 100, seed=0, omega=None
) -> DiscretizationError:
    """Measure the error of :func:`c2d_uncertain` against :func:`c2d_exact`.

    At every vertex of the box (refused above 16 parameters) and at ``n_samples``
    uniform random δ: the pole error, the change of spectral radius, the relative error
    of ``A_d`` and ``B_d`` (balanced coordinates) and the relative frequency-response
    error on the unit circle.  The error is the second-order Taylor remainder,
    ``O(‖δ‖²)``; ``second_order`` is its leading term, ``½ d²/dα² S_d(αδ)|₀``, computed
    exactly (module docstring), which estimates ``matrix_error`` when the cubic terms are
    small.

    Parameters
    ----------
    uss : UncertainStateSpace
        Continuous-time model.
    Ts : float
        Sample time in s, > 0.
    delay : float, optional
        Input delay τ ≥ 0 in s.
    n_samples : int, optional
        Number of random δ (0 for the vertices only).
    seed : int, numpy.random.Generator or None, optional
        Seed of the samples.
    omega : array_like, optional
        Frequencies in rad/s below the Nyquist frequency π/Ts; default 400 log-spaced
        points from 1e-3 to 0.999 of it.

    Returns
    -------
    DiscretizationError
        Errors per point.

    Raises
    ------
    ValueError
        If the arguments are invalid, the model has more than 16 parameters, or
        ``omega`` reaches the Nyquist frequency.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.1, 0.0])])
    >>> err = discretization_error(u, 0.1, n_samples=5, seed=1)
    >>> err.deltas.shape, bool(err.max_pole_error < 1e-4)
    ((7, 1), True)
    """
    uss = _check_continuous(uss, "uss")
    Ts, delay, m, eps = _check_sampling(Ts, delay)
    n_samples = check_positive_int(n_samples, "n_samples", minimum=0)
    k, n = uss.n_params, uss.shape[0]
    if k > 16:
        raise ValueError(f"uss: {k} parameters give 2**{k} vertices (at most 16 supported)")
    nyq = np.pi / Ts
    if omega is None:
        omega = np.geomspace(1e-3 * nyq, 0.999 * nyq, 400)
    omega = as_finite_array(omega, "omega", ndim=1)
    if omega.size == 0 or np.any(omega <= 0) or np.any(omega >= nyq):
        raise ValueError(f"omega: frequencies must lie in (0, {nyq:g}) rad/s (Nyquist)")
    vert = np.array(list(itertools.product((-1.0, 1.0), repeat=k))) if k else np.zeros((0, 0))
    samp = uss.sample_delta(n_samples, seed) if n_samples and k else np.zeros((0, k))
    deltas = np.vstack([vert, samp])
    if deltas.shape[0] == 0:  # a certain model: the discretisation is exact
        empty = np.zeros(0)
        return DiscretizationError(deltas, 0, empty, empty, empty, empty, empty, omega)
    ud = c2d_uncertain(uss, Ts, delay)
    ex = c2d_exact(uss, deltas, Ts, delay)
    af = ud.matrices(deltas)
    nd = ud.shape[0]
    # leading remainder: (1, 3) block of the 3x3 block exponential, direction E = Σ δ_i M_i
    s = _model_scaling(uss)
    M0 = _augmented(uss.matrices(np.zeros((1, k))), n)[0]
    E = _augmented(np.tensordot(deltas, uss.basis, axes=(1, 0)), n)
    QT = _expm_derivative(M0, E, Ts, s, order=2)
    Q0 = _expm_derivative(M0, E, Ts - eps, s, order=2) if eps > 0 else None
    Phi2, G02, G12 = _zoh_parts(QT, Q0, n)
    zero_c = np.zeros((deltas.shape[0], *uss.basis.shape[1:]))[:, n:, :n]
    zero_d = np.zeros((deltas.shape[0], *uss.basis.shape[1:]))[:, n:, n:]
    R2 = _assemble(Phi2, G02, G12, zero_c, zero_d, m, const=False)
    d = balance_states(ud.nominal.A)

    def rel(X: np.ndarray, ref: np.ndarray) -> np.ndarray:
        num_a = np.linalg.norm(X[:, :nd, :nd] / d[:, None] * d[None, :], axis=(1, 2))
        den_a = np.linalg.norm(ref[:, :nd, :nd] / d[:, None] * d[None, :], axis=(1, 2))
        num_b = np.linalg.norm(X[:, :nd, nd:] / d[:, None], axis=(1, 2))
        den_b = np.linalg.norm(ref[:, :nd, nd:] / d[:, None], axis=(1, 2))
        return np.maximum(num_a / den_a, num_b / np.where(den_b > 0, den_b, 1.0))

    ea = np.linalg.eigvals(af[:, :nd, :nd]) if nd else np.zeros((deltas.shape[0], 0))
    ee = np.linalg.eigvals(ex[:, :nd, :nd]) if nd else np.zeros((deltas.shape[0], 0))
    pe = np.array([_matched_pole_error(a, e) for a, e in zip(ea, ee, strict=True)])
    pole, radius = pe[:, 0], pe[:, 1]
    z = np.exp(1j * omega * Ts)
    Ga, Ge = _frf(af, nd, z), _frf(ex, nd, z)
    num = np.linalg.norm(Ga - Ge, axis=(2, 3))
    den = np.linalg.norm(Ge, axis=(2, 3))
    frf = np.max(num / np.where(den > 0, den, np.inf), axis=1)
    return DiscretizationError(
        deltas=deltas,
        n_vertices=vert.shape[0] if k else 0,
        pole_error=pole,
        radius_error=radius,
        matrix_error=rel(af - ex, ex),
        second_order=rel(R2, ex),
        frf_error=frf,
        omega=omega,
    )
