"""Result type and checks shared by the pointwise and the H2 refinement of B and C."""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .._validation import as_finite_array, check_positive_int

__all__ = ["RefinementResult"]


@dataclass(frozen=True)
class RefinementResult:
    """Result of :func:`refine_pointwise` or :func:`refine_h2`.

    Parameters
    ----------
    sys : control.StateSpace
        Refined model (same A and D as the starting model).
    cost : numpy.ndarray
        Cost after every iteration, starting with the initial model's cost;
        non-increasing. ``J^p_mr`` (eq. 13) or ``J_mr`` (eq. 24).
    n_iter : int
        Number of (B, C) iterations done.
    converged : bool
        Whether the relative cost change fell below ``tol``.
    omega : numpy.ndarray or None
        Pointwise only: frequencies of the data (rad/s).
    data : numpy.ndarray or None
        Pointwise only: the FRF ``F`` (ny, nu, L) fitted.
    weight : numpy.ndarray or None
        Pointwise only: the weight ``W`` (ny, nu, L) used (eq. 11).

    Examples
    --------
    See :func:`refine_pointwise` and :func:`refine_h2`, which return it.
    """

    sys: control.StateSpace
    cost: np.ndarray
    n_iter: int
    converged: bool
    omega: np.ndarray | None = None
    data: np.ndarray | None = None
    weight: np.ndarray | None = None


# ----------------------------------------------------------------- helpers
def _free_masks(fixed, b: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks of the free (optimised) entries of B and C."""
    if fixed is None:
        return np.ones(b.shape, bool), np.ones(c.shape, bool)
    if isinstance(fixed, str):
        if fixed != "zeros":
            raise ValueError(f"fixed: unknown option {fixed!r}; use 'zeros', None or (B, C) masks")
        return b != 0, c != 0
    try:
        fb, fc = fixed
    except (TypeError, ValueError) as exc:
        raise ValueError("fixed: expected 'zeros', None or a pair of boolean masks") from exc
    fb, fc = np.asarray(fb), np.asarray(fc)
    if fb.shape != b.shape or fc.shape != c.shape:
        raise ValueError(
            f"fixed: mask shapes {fb.shape}, {fc.shape} do not match B {b.shape}, C {c.shape}"
        )
    if fb.dtype != bool or fc.dtype != bool:
        raise ValueError("fixed: masks must be boolean arrays (True = entry held fixed)")
    return ~fb, ~fc


def _check_tol_iter(max_iter, tol) -> tuple[int, float]:
    max_iter = check_positive_int(max_iter, "max_iter")
    tol = float(as_finite_array(tol, "tol"))
    if tol < 0:
        raise ValueError(f"tol: must be >= 0, got {tol}")
    return max_iter, tol


# -------------------------------------------------------------- pointwise
