"""Tall, skinny weighted least squares for the fits of the modal stage (fast path).

The nominal fit (vector fitting) and the joint polish solve many problems with a few
thousand rows and tens of columns. Householder QR of such a matrix is BLAS-2 bound and
about 10x slower than forming the Gram matrix (one BLAS-3 product). With the columns
scaled to unit norm the Gram matrix of these bases is well enough conditioned, and one
step of iterative refinement on the true residual (semi-normal equations) recovers
the accuracy a QR solve would give for condition numbers up to about 1e7; beyond that
the Gram matrix gets a ridge of 1e-14 (the residual is still right to about 1e-7), and
only if even that fails the solve falls back to a pivoted QR.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__: list[str] = []

_MAX_CONDITION = 1e7


class Gram:
    """Least-squares solves and projections with one column-scaled matrix ``A``.

    Parameters
    ----------
    a : ndarray, shape (m, n)
        The (real) design matrix.
    """

    def __init__(self, a: np.ndarray) -> None:
        self.a = a
        gram = a.T @ a
        self.norms = np.sqrt(np.diag(gram).copy())
        self.norms[self.norms == 0] = 1.0
        gram /= np.outer(self.norms, self.norms)  # Gram matrix of the unit-norm columns
        self.gram = gram
        self.factor = None
        try:
            factor = scipy.linalg.cho_factor(gram, check_finite=False)
            diag = np.abs(np.diag(factor[0]))
            if diag.min() > diag.max() / _MAX_CONDITION:  # cond(A) ~ ratio of R's diagonal
                self.factor = factor
        except np.linalg.LinAlgError:
            pass
        if self.factor is None:
            # nearly collinear columns: a ridge of 1/cond² on the unit diagonal leaves the
            # residual (what the fits use) unchanged to O(1/cond), and the coefficients of
            # the collinear directions are undetermined by the data anyway
            ridge = gram + np.eye(gram.shape[0]) / _MAX_CONDITION**2
            try:
                self.factor = scipy.linalg.cho_factor(ridge, check_finite=False)
            except np.linalg.LinAlgError:
                self.factor = None

    def _at(self, b: np.ndarray) -> np.ndarray:
        """(A D⁻¹)ᵀ b, D the column norms."""
        out = self.a.T @ b
        return out / (self.norms if out.ndim == 1 else self.norms[:, None])

    def _a(self, x: np.ndarray) -> np.ndarray:
        """(A D⁻¹) x."""
        return self.a @ (x / (self.norms if x.ndim == 1 else self.norms[:, None]))

    def _scaled_solve(self, b: np.ndarray, refine: bool = True) -> np.ndarray:
        if self.factor is None:
            x, *_ = scipy.linalg.lstsq(
                self.a / self.norms, b, lapack_driver="gelsy", check_finite=False
            )
            return x
        x = scipy.linalg.cho_solve(self.factor, self._at(b), check_finite=False)
        if not refine:
            return x
        # one refinement step on the true residual (semi-normal equations)
        return x + scipy.linalg.cho_solve(self.factor, self._at(b - self._a(x)))

    def solve(self, b: np.ndarray) -> np.ndarray:
        """``argmin_x ||A x − b||`` (``b`` of shape (m,) or (m, k)).

        Parameters
        ----------
        b : ndarray
            Right-hand side(s).

        Returns
        -------
        ndarray
            The solution(s), in the original (unscaled) column units.
        """
        x = self._scaled_solve(b)
        return x / (self.norms if x.ndim == 1 else self.norms[:, None])

    def project_out(self, m: np.ndarray, refine: bool = True) -> np.ndarray:
        """``(I − A A⁺) M``: the part of the columns of ``M`` outside the range of A.

        Parameters
        ----------
        m : ndarray, shape (m, k)
            Columns to project.
        refine : bool, optional
            One step of iterative refinement (needed for accurate residuals, not for
            Jacobians).

        Returns
        -------
        ndarray, shape (m, k)
            The projected columns.
        """
        return m - self._a(self._scaled_solve(m, refine))


def lstsq(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``argmin_x ||A x − b||`` for a tall real matrix (see the module docstring).

    Parameters
    ----------
    a : ndarray, shape (m, n)
        Design matrix.
    b : ndarray, shape (m,) or (m, k)
        Right-hand side(s).

    Returns
    -------
    ndarray
        The least-squares solution(s).
    """
    return Gram(a).solve(b)
