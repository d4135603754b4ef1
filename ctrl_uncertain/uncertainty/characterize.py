"""Uncertainty characterisation and the §V.C methodology (paper §V, eqs. 32–38, 44–46).

A batch of plants gives one vector of parameter values per plant, ``V[j] = v_j``
(eq. 33).  The uncertain parameter vector is described as ``q = q̄ + M δ``,
``‖δ‖∞ ≤ 1`` (eq. 32), with ``M`` as "small" as possible (eq. 34):

* :func:`scalar_characterization` — diagonal ``M``, closed form (eq. 36);
* :func:`vectorial_characterization` — minimum volume with ``M`` symmetric (in
  per-parameter normalised coordinates by default), a log-det semidefinite
  program solved with cvxpy (eqs. 37–38);
* :func:`~ctrl_uncertain.uncertainty.reduction.reduce_dimension` — optimal affine
  subspace by SVD, cost curve ``J_k`` for every ``k`` (eqs. 39–43), in
  :mod:`.reduction` and re-exported here;
* :func:`characterize` — the paper's methodology (§V.C, eqs. 44–46), which
  chains the three and returns the final affine map ``q̂ = q₀ + G δ''``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from .._validation import as_finite_array, check_positive_int
from .persist import PersistentResult
from .reduction import DimensionReduction, _centred_rank, _check_measurements, reduce_dimension

__all__ = [
    "Characterization",
    "DimensionReduction",  # re-exported from .reduction
    "ScalarCharacterization",
    "VectorialCharacterization",
    "characterize",
    "reduce_dimension",  # re-exported from .reduction
    "scalar_characterization",
    "vectorial_characterization",
]

_SOLVERS = ("CLARABEL", "SCS")


def _check_rtol(rtol) -> None:
    if not isinstance(rtol, (int, float, np.floating)) or not 0 < rtol < 1:
        raise ValueError(f"rtol: must be a number in (0, 1), got {rtol!r}")


# --------------------------------------------------------------------------------------
# scalar characterisation, eq. 36
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, repr=False)
class ScalarCharacterization(PersistentResult):
    """Result of :func:`scalar_characterization` (eq. 36).

    Unpacks as ``qbar, M = result`` (the DESIGN API); ``fixed`` and ``m`` are
    extra attributes.

    Parameters
    ----------
    qbar : numpy.ndarray, shape (m,)
        Centre of the box, ``(max + min) / 2`` per parameter.
    M : numpy.ndarray, shape (m, m)
        Diagonal scaling, ``M[i, i] = (max - min) / 2``; ``0`` for fixed parameters.
    fixed : numpy.ndarray of bool, shape (m,)
        Parameters that do not vary across the plants (``m_i = 0``); they are not
        uncertain and are left out of δ.
    """

    qbar: np.ndarray
    M: np.ndarray
    fixed: np.ndarray

    def __iter__(self):
        """Iterate over ``(qbar, M)`` so that ``qbar, M = result`` works.

        Returns
        -------
        iterator
            Over ``qbar`` then ``M``.
        """
        return iter((self.qbar, self.M))

    @property
    def m(self) -> np.ndarray:
        """Half-ranges ``m_i`` (the diagonal of ``M``)."""
        return np.diag(self.M).copy()

    def summary(self) -> str:
        """One line: parameters, fixed ones, range of the half-ranges.

        Returns
        -------
        str
            E.g. ``"ScalarCharacterization (eq. 36): 12 parameters, 3 fixed, ..."``.
        """
        m = self.m[~self.fixed]
        spread = f", half-ranges {m.min():.3g} to {m.max():.3g}" if m.size else ""
        return (
            f"ScalarCharacterization (eq. 36): {self.qbar.size} parameters, "
            f"{int(np.sum(self.fixed))} fixed{spread}"
        )

    @property
    def free(self) -> np.ndarray:
        """Mask of the parameters that vary (complement of ``fixed``)."""
        return ~self.fixed


def scalar_characterization(V, rtol: float = 1e-12) -> ScalarCharacterization:
    """Scalar (box) characterisation of the uncertain parameters, eq. 36.

    Each parameter is ``q_i = q̄_i + m_i δ_i``, ``|δ_i| ≤ 1`` (eq. 35), with the
    smallest such interval: ``q̄_i = (max_j x_ij + min_j x_ij) / 2`` and
    ``m_i = (max_j x_ij - min_j x_ij) / 2``.

    Parameters
    ----------
    V : array_like, shape (n_plants, m)
        One row per plant, the measurement vectors ``v_j`` of eq. 33.
    rtol : float, optional
        A parameter whose half-range is at most ``rtol * max(|max|, |min|)`` is
        reported as fixed and gets ``m_i = 0`` exactly.

    Returns
    -------
    ScalarCharacterization
        Unpacks to ``(qbar, M)``; also carries the ``fixed`` mask.

    Raises
    ------
    ValueError
        If ``V`` is not a finite 2-d array with at least one row and column, or
        ``rtol`` is negative.

    Examples
    --------
    >>> qbar, M = scalar_characterization([[1.0, 5.0], [3.0, 5.0]])
    >>> qbar.tolist(), M.tolist()
    ([2.0, 5.0], [[1.0, 0.0], [0.0, 0.0]])
    """
    V = _check_measurements(V)
    if not np.isfinite(rtol) or rtol < 0:
        raise ValueError(f"rtol: must be a non-negative finite number, got {rtol}")
    hi = V.max(axis=0)
    lo = V.min(axis=0)
    # eq. 36: [q̄; m] = 1/2 [[1, 1], [1, -1]] [max; min]
    qbar = 0.5 * (hi + lo)
    m = 0.5 * (hi - lo)
    fixed = m <= rtol * np.maximum(np.abs(hi), np.abs(lo))
    m = np.where(fixed, 0.0, m)
    return ScalarCharacterization(qbar=qbar, M=np.diag(m), fixed=fixed)


# --------------------------------------------------------------------------------------
# vectorial characterisation, eqs. 37-38
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, repr=False)
class VectorialCharacterization(PersistentResult):
    """Result of :func:`vectorial_characterization` (eqs. 37–38).

    Unpacks as ``qbar, M = result``.

    Parameters
    ----------
    qbar : numpy.ndarray, shape (m,)
        Centre of the parallelotope, ``q̄ = M p`` (eq. 38).
    M : numpy.ndarray, shape (m, m)
        Shape matrix, ``M = Z⁻¹`` (eq. 38) in the coordinates the SDP was solved in,
        mapped back to the original ones (see ``normalize``).
    Z : numpy.ndarray, shape (m, m)
        ``M⁻¹`` in original coordinates.
    p : numpy.ndarray, shape (m,)
        ``Z q̄``.
    solver : str
        Solver that produced the accepted solution.
    status : str
        cvxpy status of that solve.
    solve_time : float
        Wall time of the accepted solve, seconds (cvxpy compile + solve).
    max_violation : float
        ``max_j ‖M⁻¹(v_j − q̄)‖∞ − 1`` after polishing (≤ ~1e-12).
    """

    qbar: np.ndarray
    M: np.ndarray
    Z: np.ndarray
    p: np.ndarray
    solver: str
    status: str
    solve_time: float
    max_violation: float

    def __iter__(self):
        """Iterate over ``(qbar, M)`` so that ``qbar, M = result`` works.

        Returns
        -------
        iterator
            Over ``qbar`` then ``M``.
        """
        return iter((self.qbar, self.M))

    @property
    def log_volume(self) -> float:
        """``log |det M|``: the log-volume of ``{M δ}`` up to the constant ``m log 2``."""
        return float(np.linalg.slogdet(self.M)[1])

    def summary(self) -> str:
        """One line: size, log-volume, solver and its status and time.

        Returns
        -------
        str
            E.g. ``"VectorialCharacterization (eqs. 37-38): 3 parameters, ..."``.
        """
        return (
            f"VectorialCharacterization (eqs. 37-38): {self.qbar.size} parameters, "
            f"log|det M| {self.log_volume:.4g}, {self.solver} {self.status} in "
            f"{self.solve_time:.2f} s, max violation {self.max_violation:.2g}"
        )


def _solve_logdet(X: np.ndarray, solver: str):
    """Solve eq. 37 on (already scaled) points ``X`` (n, m); return (Z, p, status, time)."""
    import cvxpy as cp

    n, m = X.shape
    Z = cp.Variable((m, m), PSD=True)
    p = cp.Variable(m)
    # row j of X @ Z is (Z x_j)^T because Z is symmetric; eq. 37: |Z v_j - p|_inf <= 1
    residual = X @ Z - np.ones((n, 1)) @ cp.reshape(p, (1, m), order="C")
    # log det Z has the same maximiser as (det Z)^(1/r) of eq. 37 (monotone transform)
    problem = cp.Problem(cp.Maximize(cp.log_det(Z)), [cp.abs(residual) <= 1])
    # single-threaded QDLDL: measured ~1.5x faster than the default multithreaded faer
    # KKT solver on these small dense problems (and it does not fight other processes)
    options = {"max_threads": 1, "direct_solve_method": "qdldl"} if solver == "CLARABEL" else {}
    t0 = time.perf_counter()
    problem.solve(solver=solver, **options)
    elapsed = time.perf_counter() - t0
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or Z.value is None:
        raise RuntimeError(f"{solver} returned status {problem.status!r}")
    return np.asarray(Z.value), np.asarray(p.value), str(problem.status), elapsed


def vectorial_characterization(
    V,
    solver: str = "CLARABEL",
    *,
    normalize: bool = True,
    rtol: float = 1e-9,
) -> VectorialCharacterization:
    """Minimum-volume (vectorial) characterisation, eqs. 37–38.

    Solves ``max log det Z`` subject to ``Z = Zᵀ ⪰ 0`` and
    ``‖Z v_j − p‖∞ ≤ 1`` for every plant ``j`` (eq. 37; ``log det`` has the same
    maximiser as the paper's ``(det Z)^{1/r}``), then ``M = Z⁻¹``, ``q̄ = M p``
    (eq. 38).  The solution is polished so that containment holds to rounding:
    ``p`` is set to the mid-range of ``Z v_j`` and ``Z`` rescaled so the widest
    row range is exactly 2.

    Parameters
    ----------
    V : array_like, shape (n_plants, m)
        Measurement vectors ``v_j`` as rows (eq. 33).
    solver : {"CLARABEL", "SCS"}, optional
        First solver to try.  If CLARABEL fails, SCS is tried with a warning.
    normalize : bool, optional
        If True (default), each parameter is centred and divided by its half-range
        before solving, and the result mapped back: ``M = S M̃`` with ``M̃``
        symmetric.  The symmetric restriction of eq. 37 is then imposed in
        dimensionless coordinates, which makes the result independent of each
        parameter's units and keeps the SDP well conditioned (parameters here span
        1e-2 … 1e10); ``M`` itself is not symmetric in general.  If False, the
        data are only centred and ``M`` is symmetric in the given coordinates (the
        paper's problem literally).
    rtol : float, optional
        Relative tolerance on singular values of the centred (scaled) data used to
        decide whether the points span the parameter space.

    Returns
    -------
    VectorialCharacterization
        Unpacks to ``(qbar, M)``.

    Raises
    ------
    ValueError
        If ``V`` is not finite and 2-d, ``solver`` or ``rtol`` is invalid, or the points do not
        span the space (fewer than ``m + 1`` plants, a parameter that does not
        vary, or points on a lower-dimensional affine set): then the optimal ``Z``
        is unbounded; use :func:`reduce_dimension` or :func:`characterize` first.
        Also if every solver fails, or the solution fails the containment check.

    Examples
    --------
    >>> V = [[-1.0, -1.0], [1.0, 1.0], [-0.5, 0.2], [0.5, -0.2]]
    >>> qbar, M = vectorial_characterization(V)
    >>> bool(abs(np.linalg.det(M)) < 1.0)   # the scalar box has det M = 1
    True
    """
    V = _check_measurements(V)
    _check_rtol(rtol)
    if not isinstance(solver, str) or solver.upper() not in _SOLVERS:
        raise ValueError(f"solver: expected one of {_SOLVERS}, got {solver!r}")
    solver = solver.upper()
    n, m = V.shape
    if n < m + 1:
        raise ValueError(
            f"V: {n} plants cannot span {m} parameters (need at least {m + 1}); the "
            "minimum-volume problem is unbounded. Reduce the dimension first "
            "(reduce_dimension / characterize)."
        )
    centre = 0.5 * (V.max(axis=0) + V.min(axis=0))
    if normalize:
        scale = 0.5 * (V.max(axis=0) - V.min(axis=0))
        flat = scale <= 1e-14 * np.maximum(np.abs(centre), np.finfo(float).tiny)
        if np.any(flat):
            raise ValueError(
                f"V: parameter(s) {np.flatnonzero(flat).tolist()} do not vary; the "
                "minimum-volume problem is unbounded. Remove them or use characterize "
                "(which marks them fixed) / reduce_dimension."
            )
    else:
        scale = np.ones(m)
    X = (V - centre) / scale
    rank, sv = _centred_rank(X, rtol)
    if rank < m:
        raise ValueError(
            f"V: the points lie on a {rank}-dimensional affine set in {m} dimensions "
            f"(singular values of the centred data {np.array2string(sv, precision=3)}); "
            "the minimum-volume problem is unbounded. Reduce the dimension first "
            "(reduce_dimension / characterize)."
        )
    import cvxpy as cp

    order = [solver] + [s for s in _SOLVERS if s != solver]
    failures = []
    for attempt in order:
        try:
            Zs, _, status, elapsed = _solve_logdet(X, attempt)
        except (cp.error.SolverError, RuntimeError, ValueError, ArithmeticError) as exc:
            failures.append(f"{attempt}: {exc}")
            if attempt != order[-1]:
                warnings.warn(
                    f"vectorial_characterization: {attempt} failed ({exc}); trying "
                    f"{order[order.index(attempt) + 1]}",
                    RuntimeWarning,
                    stacklevel=2,
                )
            continue
        break
    else:
        raise ValueError("vectorial_characterization: every solver failed: " + "; ".join(failures))
    # polish: exact symmetry, optimal p for this Z, and a rescale making the widest
    # row range of Z x_j exactly 2 -> containment holds to rounding
    Zs = 0.5 * (Zs + Zs.T)
    proj = X @ Zs  # row j: (Z x_j)^T
    row_range = proj.max(axis=0) - proj.min(axis=0)
    Zs = Zs * (2.0 / row_range.max())
    proj = X @ Zs
    ps = 0.5 * (proj.max(axis=0) + proj.min(axis=0))
    # eq. 38 in scaled coordinates: M̃ = Z̃⁻¹, q̄̃ = M̃ p̃;  v = c + S x  =>  M = S M̃
    Ms = np.linalg.inv(Zs)
    qs = Ms @ ps
    M = scale[:, None] * Ms
    qbar = centre + scale * qs
    Z = Zs / scale[None, :]
    p = Z @ qbar
    viol = float(np.max(np.abs(np.linalg.solve(M, (V - qbar).T)))) - 1.0
    if not viol <= 1e-8:  # containment is exact after polishing unless M is near singular
        raise ValueError(
            f"V: the {attempt} solution fails containment by {viol:.2e} (ill-conditioned "
            "data); reduce the dimension first (reduce_dimension / characterize)"
        )
    return VectorialCharacterization(
        qbar=qbar,
        M=M,
        Z=Z,
        p=p,
        solver=attempt,
        status=status,
        solve_time=elapsed,
        max_violation=viol,
    )


# --------------------------------------------------------------------------------------
# methodology, §V.C, eqs. 44-46
# --------------------------------------------------------------------------------------


@dataclass(frozen=True, repr=False)
class Characterization(PersistentResult):
    """Result of :func:`characterize`: ``q̂ = q₀ + G δ''``, ``‖δ''‖∞ ≤ 1`` (eq. 46).

    Parameters
    ----------
    q0 : numpy.ndarray, shape (m,)
        ``q̄ + M ȳ + M U_k q̄''`` (eq. 46); fixed parameters keep their value.
    G : numpy.ndarray, shape (m, k)
        ``M U_k M''`` (eq. 46); rows of fixed parameters are zero.
    fixed : numpy.ndarray of bool, shape (m,)
        Parameters that do not vary (left out of the reduction).
    scalar : ScalarCharacterization
        Initial box (eq. 36).
    reduction : DimensionReduction
        SVD of the normalised free parameters (eqs. 39–44).
    vectorial : VectorialCharacterization
        Minimum-volume characterisation of ``v''_j`` (eq. 45).
    deltas : numpy.ndarray, shape (n_plants, k)
        ``δ''_j`` of each plant's projection: every row has ``‖δ''_j‖∞ ≤ 1``.
    n_params : int
        ``k``, the number of uncertain parameters kept.
    rank : int
        Number of directions of variation of the normalised data.
    residuals : numpy.ndarray, shape (n_plants,)
        ``‖q₀ + G δ''_j − v_j‖₂`` per plant: the approximation error of eq. 46
        (rounding only when ``n_params`` equals ``rank``).
    """

    q0: np.ndarray
    G: np.ndarray
    fixed: np.ndarray
    scalar: ScalarCharacterization
    reduction: DimensionReduction
    vectorial: VectorialCharacterization
    deltas: np.ndarray
    n_params: int
    rank: int
    residuals: np.ndarray = field(repr=False)

    @property
    def cost_curve(self) -> np.ndarray:
        """``J_k`` for ``k = 0 … m_free`` in the normalised coordinates (eq. 41)."""
        return self.reduction.cost_curve

    @classmethod
    def _persist_types(cls) -> dict[str, type]:
        return {
            "ScalarCharacterization": ScalarCharacterization,
            "VectorialCharacterization": VectorialCharacterization,
            "DimensionReduction": DimensionReduction,
        }

    def summary(self) -> str:
        """A few lines: sizes, parameters kept, cost ratio, residuals.

        Returns
        -------
        str
            E.g. ``"Characterization (§V.C, eq. 46): 120 entries, ..."``.
        """
        curve = self.cost_curve
        ratio = curve[self.n_params] / curve[0] if curve.size and curve[0] > 0 else 0.0
        res = float(np.max(self.residuals)) if self.residuals.size else 0.0
        return (
            f"Characterization (§V.C, eq. 46): {self.q0.size} entries, "
            f"{int(np.sum(self.fixed))} fixed, {self.rank} directions of variation, "
            f"k = {self.n_params} kept (J_k/J_0 = {ratio:.3g}), "
            f"{self.deltas.shape[0]} plants, largest residual {res:.3g}"
        )

    def __call__(self, delta) -> np.ndarray:
        """Evaluate ``q₀ + G δ''`` (eq. 46).

        Parameters
        ----------
        delta : array_like, shape (k,) or (N, k)
            Perturbation(s) ``δ''``.

        Returns
        -------
        numpy.ndarray, shape (m,) or (N, m)
            Parameter vector(s).

        Raises
        ------
        ValueError
            If ``delta`` has the wrong width or non-finite entries.

        Examples
        --------
        >>> ch = characterize([[0.0, 1.0], [1.0, 3.0], [2.0, 4.0]])
        >>> np.allclose(ch(ch.deltas), [[0.0, 1.0], [1.0, 3.0], [2.0, 4.0]])
        True
        """
        delta = as_finite_array(delta, "delta")
        if delta.ndim not in (1, 2) or delta.shape[-1] != self.n_params:
            raise ValueError(
                f"delta: expected shape ({self.n_params},) or (N, {self.n_params}), "
                f"got {delta.shape}"
            )
        return delta @ self.G.T + self.q0


def characterize(
    V,
    n_params: int | None = None,
    *,
    solver: str = "CLARABEL",
    rtol: float = 1e-9,
) -> Characterization:
    """Uncertainty approximation methodology of §V.C (eqs. 36, 44–46).

    1. Scalar characterisation ``q̄, M`` (eq. 36); parameters that do not vary are
       fixed and left out.
    2. Normalise: ``y_j = M⁻¹ (v_j − q̄)`` (eq. 44), so each ``y_j ∈ [−1, 1]^m``.
    3. Reduce: ``ȳ``, ``U_k`` by SVD (eqs. 39–43); ``v''_j = U_kᵀ (y_j − ȳ)`` (eq. 45).
    4. Vectorial characterisation of ``v''_j``: ``q'' = q̄'' + M'' δ''`` (eqs. 37–38),
       solved in those (already dimensionless) coordinates as in the paper.
    5. Final map ``q̂ = (q̄ + M ȳ + M U_k q̄'') + M U_k M'' δ''`` (eq. 46).

    Parameters
    ----------
    V : array_like, shape (n_plants, m)
        Measurement vectors ``v_j`` as rows (eq. 33).
    n_params : int, optional
        Number ``k`` of uncertain parameters kept.  ``None`` keeps every direction
        of variation (the numerical rank of the centred normalised data), so every
        given plant is reproduced exactly.
    solver : {"CLARABEL", "SCS"}, optional
        SDP solver for step 4 (see :func:`vectorial_characterization`).
    rtol : float, optional
        Relative singular-value tolerance defining the rank.

    Returns
    -------
    Characterization
        ``q0``, ``G``, ``fixed``, ``cost_curve``, per-plant ``deltas`` and the
        intermediate results.

    Raises
    ------
    ValueError
        If ``V`` is not finite and 2-d, has no varying parameter, ``rtol`` is not in
        (0, 1), or ``n_params`` exceeds the number of directions of variation.

    Examples
    --------
    >>> V = [[1.0, 10.0, 7.0], [2.0, 20.0, 7.0], [3.0, 31.0, 7.0], [4.0, 39.0, 7.0]]
    >>> ch = characterize(V, n_params=1)
    >>> ch.G.shape, ch.fixed.tolist()
    ((3, 1), [False, False, True])
    """
    V = _check_measurements(V)
    _check_rtol(rtol)
    n, m = V.shape
    scalar = scalar_characterization(V)
    free = ~scalar.fixed
    if not free.any():
        raise ValueError("V: no parameter varies across the plants; nothing is uncertain")
    mfree = np.diag(scalar.M)[free]
    # eq. 44: y_j = M^{-1}(v_j - q̄) on the free parameters (fixed ones have m_i = 0)
    Y = (V[:, free] - scalar.qbar[free]) / mfree
    rank, _ = _centred_rank(Y, rtol)
    if n_params is None:
        k = rank
    else:
        k = check_positive_int(n_params, "n_params", minimum=1)
        if k > rank:
            raise ValueError(
                f"n_params: {k} exceeds the number of directions of variation ({rank}) of "
                f"the {n} plants; use n_params <= {rank} (or None)"
            )
    reduction = reduce_dimension(Y, k)
    # eq. 45: v''_j = U_k^T (y_j - ȳ)
    V2 = reduction.project(Y)
    vec = vectorial_characterization(V2, solver=solver, normalize=False, rtol=rtol)
    q2bar, M2 = vec.qbar, vec.M
    Mk = mfree[:, None] * reduction.basis  # M U_k (M diagonal on the free parameters)
    # eq. 46: q̂ = (q̄ + M ȳ + M U_k q̄'') + M U_k M'' δ''
    q0 = scalar.qbar.copy()
    q0[free] = scalar.qbar[free] + mfree * reduction.mean + Mk @ q2bar
    G = np.zeros((m, k))
    G[free] = Mk @ M2
    deltas = np.linalg.solve(M2, (V2 - q2bar).T).T
    residuals = np.linalg.norm(deltas @ G.T + q0 - V, axis=1)
    return Characterization(
        q0=q0,
        G=G,
        fixed=scalar.fixed.copy(),
        scalar=scalar,
        reduction=reduction,
        vectorial=vec,
        deltas=deltas,
        n_params=k,
        rank=rank,
        residuals=residuals,
    )
