"""Dimensionality reduction of the uncertain parameters (paper §V.B, eqs. 39–43).

The measurement vectors ``y_j`` of a batch are approximated by their projections onto
the optimal k-dimensional affine subspace: the translation is the mean ``ȳ`` and the
basis ``U_k`` the first k left singular vectors of ``[w_1 … w_n]``, ``w_j = y_j − ȳ``
(eq. 40); the cost ``J_k`` of every ``k`` follows from the singular values (eq. 41), so
the designer can read off how many parameters to keep (Fig. 8).
:func:`reduce_dimension` returns a :class:`DimensionReduction` that also maps into and
out of the subspace (eqs. 42–43). The methodology that chains this step with the
characterisations is :func:`~ctrl_uncertain.uncertainty.characterize.characterize`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._validation import as_finite_array, check_positive_int
from .persist import PersistentResult

__all__ = ["DimensionReduction", "reduce_dimension"]


def _check_measurements(V, name: str = "V") -> np.ndarray:
    """Return ``V`` as a finite (plants, parameters) float array with at least one plant."""
    V = as_finite_array(V, name, ndim=2)
    if V.shape[0] < 1 or V.shape[1] < 1:
        raise ValueError(f"{name}: need at least one plant and one parameter, got shape {V.shape}")
    return V


def _centred_rank(X: np.ndarray, rtol: float) -> tuple[int, np.ndarray]:
    """Numerical rank of the centred rows of ``X`` and its singular values."""
    W = X - X.mean(axis=0)
    sv = np.linalg.svd(W, compute_uv=False)
    if sv.size == 0 or sv[0] == 0.0:
        return 0, sv
    return int(np.sum(sv > rtol * sv[0])), sv


@dataclass(frozen=True, repr=False)
class DimensionReduction(PersistentResult):
    """Result of :func:`reduce_dimension` (eqs. 39–43).

    Parameters
    ----------
    mean : numpy.ndarray, shape (m,)
        Optimal translation ``ȳ`` (mean of the measurement vectors).
    basis : numpy.ndarray, shape (m, k)
        ``U_k``: orthonormal basis of the optimal k-dimensional subspace (eq. 40).
    singular_values : numpy.ndarray, shape (min(n, m),)
        ``σ_i`` of ``[w_1 … w_n]`` (eq. 40).
    cost_curve : numpy.ndarray, shape (m + 1,)
        ``cost_curve[k] = J_k^o = sqrt(Σ_{i>k} σ_i²)`` for ``k = 0 … m`` (eq. 41).
    k : int
        Dimension kept.
    """

    mean: np.ndarray
    basis: np.ndarray
    singular_values: np.ndarray
    cost_curve: np.ndarray
    k: int

    def summary(self) -> str:
        """One line: dimensions and the cost ratio ``J_k / J_0``.

        Returns
        -------
        str
            E.g. ``"DimensionReduction (eqs. 39-43): k = 3 of 14, J_k/J_0 = 0.18"``.
        """
        c = self.cost_curve
        ratio = c[self.k] / c[0] if c.size and c[0] > 0 else 0.0
        return (
            f"DimensionReduction (eqs. 39-43): k = {self.k} of {self.mean.size}, "
            f"J_k/J_0 = {ratio:.3g}"
        )

    def _coerce(self, x, name: str, width: int) -> np.ndarray:
        x = as_finite_array(x, name)
        if x.ndim not in (1, 2) or x.shape[-1] != width:
            raise ValueError(f"{name}: expected shape ({width},) or (N, {width}), got {x.shape}")
        return x

    def project(self, q) -> np.ndarray:
        """Coordinates in the reduced subspace, ``q'' = U_kᵀ (q' − ȳ)`` (eq. 42).

        Parameters
        ----------
        q : array_like, shape (m,) or (N, m)
            Vector(s) ``q'`` in the full space (rows).

        Returns
        -------
        numpy.ndarray, shape (k,) or (N, k)
            Reduced coordinates.

        Raises
        ------
        ValueError
            If ``q`` has the wrong width or non-finite entries.

        Examples
        --------
        >>> red = reduce_dimension([[0.0, 0.0], [2.0, 2.0]], 1)
        >>> round(float(abs(red.project([2.0, 2.0])[0])), 12)  # distance from the mean (1, 1)
        1.414213562373
        """
        q = self._coerce(q, "q", self.mean.size)
        return (q - self.mean) @ self.basis

    def reconstruct(self, q2) -> np.ndarray:
        """Back to the full space, ``q̂' = U_k q'' + ȳ`` (eq. 43).

        Parameters
        ----------
        q2 : array_like, shape (k,) or (N, k)
            Reduced coordinates ``q''`` (rows).

        Returns
        -------
        numpy.ndarray, shape (m,) or (N, m)
            Approximations ``q̂'``.

        Raises
        ------
        ValueError
            If ``q2`` has the wrong width or non-finite entries.

        Examples
        --------
        >>> red = reduce_dimension([[0.0, 0.0], [2.0, 2.0]], 1)
        >>> red.reconstruct(red.project([3.0, 1.0])).round(12).tolist()
        [2.0, 2.0]
        """
        q2 = self._coerce(q2, "q2", self.k)
        return q2 @ self.basis.T + self.mean


def reduce_dimension(Y, k: int) -> DimensionReduction:
    """Optimal k-dimensional affine approximation of the measurements, eqs. 39–43.

    The translation minimising ``J_k = sqrt(Σ_j ‖y_j − ŷ_j‖²)`` (eq. 39) is the
    mean ``ȳ``; with ``w_j = y_j − ȳ`` and the SVD
    ``[w_1 … w_n] = Σ σ_i u_i v_iᵀ`` (eq. 40), the optimal basis is
    ``U_k = [u_1 … u_k]`` and the optimal cost ``J_k^o = sqrt(Σ_{i>k} σ_i²)``
    (eq. 41).

    Parameters
    ----------
    Y : array_like, shape (n_plants, m)
        Measurement vectors ``y_j`` as rows.
    k : int
        Dimension of the subspace, ``1 ≤ k ≤ min(n_plants, m)``.

    Returns
    -------
    DimensionReduction
        ``mean``, ``basis`` (m, k), ``singular_values``, ``cost_curve`` (J_k for
        every k = 0 … m) and ``project`` / ``reconstruct`` (eqs. 42–43).

    Raises
    ------
    ValueError
        If ``Y`` is not a finite 2-d array or ``k`` is not an integer in range.

    Examples
    --------
    >>> red = reduce_dimension([[0.0, 0.0], [1.0, 1.0], [2.0, 2.1]], 1)
    >>> red.basis.shape, red.cost_curve.shape
    ((2, 1), (3,))
    """
    Y = _check_measurements(Y, "Y")
    n, m = Y.shape
    k = check_positive_int(k, "k", minimum=1)
    if k > min(n, m):
        raise ValueError(
            f"k: must be <= min(n_plants, parameters) = {min(n, m)} for Y of shape {Y.shape}, "
            f"got {k}"
        )
    mean = Y.mean(axis=0)
    W = (Y - mean).T  # eq. 40: columns w_j = y_j - ȳ
    U, sv, _ = np.linalg.svd(W, full_matrices=False)
    # eq. 41: J_k = sqrt(sum_{i > k} σ_i²); reverse cumulative sum, zero beyond the rank
    tail = np.concatenate([np.cumsum((sv**2)[::-1])[::-1], np.zeros(m + 1 - sv.size)])
    cost = np.sqrt(np.maximum(tail, 0.0))
    # singular values at rounding level (beyond the numerical rank) give J_k = 0 exactly
    if sv.size and sv[0] > 0:
        cost[cost <= max(n, m) * np.finfo(float).eps * sv[0]] = 0.0
    return DimensionReduction(
        mean=mean, basis=U[:, :k].copy(), singular_values=sv, cost_curve=cost, k=k
    )
