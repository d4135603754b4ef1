"""Guaranteed H2 cost over the whole box from Lyapunov certificates.

Piecewise Taylor certificate (``method="taylor"``, the default in continuous time)
----------------------------------------------------------------------------------
On each sub-box of an adaptive partition, ``X(δ) = X₀ + Σ δ_i X_i`` is the
first-order Taylor expansion of the gramian about the sub-box centre (``k + 1``
Lyapunov equations), with a margin ``Q`` added to the source term that provably
dominates the second-order remainder of ``A X + X Aᵀ + B Bᵀ`` (matrix absolute
values of its δ_iδ_j coefficients); the cost ``tr(C(δ) X(δ) C(δ)ᵀ)`` is bounded by
its Bernstein coefficients, and sub-boxes are bisected until the bound is within
``rtol`` of the largest H2 norm met.  No SDP is solved; every leaf certificate is
re-checked in numpy.  Derivation, conditions (V1), (V2) and cost in
:mod:`ctrl_uncertain.robust._bound_taylor`.  The certificate's excess over the
true norm shrinks like the square of the sub-box width, which is why it reaches
the lightly damped HDD loop's whole box in seconds, where the single affine SDP
certificates below need minutes per sub-box.

Guaranteed cost with a common Lyapunov matrix (quadratic H2 performance)
------------------------------------------------------------------------
If a common ``X ≻ 0`` satisfies, for every δ of the box,

    (L1)  [[A(δ) X + X A(δ)ᵀ, B(δ)], [B(δ)ᵀ, −I]] ≺ 0
    (L2)  [[Z, C(δ) X], [X C(δ)ᵀ, X]] ⪰ 0,

then ``A(δ)X + XA(δ)ᵀ + B(δ)B(δ)ᵀ ≺ 0`` (Schur complement of L1) gives
``X ≻ P(δ)`` (the gramian) and robust stability, and
``‖T(δ)‖₂² = tr(C P Cᵀ) ≤ tr(C X Cᵀ) ≤ tr Z`` (Schur complement of L2):
``√tr Z`` bounds the H2 norm on the whole box.  Both matrices are affine in
``(A, B, C)`` jointly for fixed ``(X, Z)``, hence affine in δ, so holding them at
the ``2^k`` vertices implies them on the convex hull, i.e. the box
(Boyd, El Ghaoui, Feron & Balakrishnan, *Linear Matrix Inequalities in System
and Control Theory*, SIAM 1994, §6.2 and §10.2; Paganini & Feron, "Linear
matrix inequality methods for robust H2 analysis: a survey with comparisons",
in *Advances in LMI Methods in Control*, SIAM 2000).  ``method="vertex"``.

Affine parameter-dependent Lyapunov matrix (``method="pdlf"``)
--------------------------------------------------------------
One common ``X`` must dominate the gramian at every δ; for lightly damped modes
whose frequencies move by a few per cent against a fixed controller the gramian
changes by orders of magnitude across the box and no common ``X`` exists (the
HDD loop is quadratically stable on about a tenth of its box).  With
``X(δ) = X₀ + Σ δ_i X_i`` and matrices ``M_i``:

    (P1)  A_v X_v + X_v A_vᵀ + Σ_i M_i + B_v B_vᵀ ≺ 0       at every vertex v
    (P2)  A_i X_i + X_i A_iᵀ + M_i ⪰ 0,   M_i ⪰ 0            for every parameter i

imply ``A(δ)X(δ) + X(δ)A(δ)ᵀ + B(δ)B(δ)ᵀ ≺ 0`` on the whole box.  Proof:
``g(δ) = [[A X + X Aᵀ + Σ δ_i² M_i, B], [Bᵀ, −I]]`` is quadratic in each δ_i
with second derivative ``2 diag(A_i X_i + X_i A_iᵀ + M_i, 0) ⪰ 0`` (P2), so
``vᵀ g(δ) v`` is convex in each δ_i separately and its maximum over the box
sits at a vertex, where ``g ≺ 0`` is (P1) by a Schur complement; hence ``g ≺ 0``
on the box, and so is the same matrix without the ``δ_i² M_i ⪰ 0`` terms
(Gahinet, Apkarian & Chilali, "Affine parameter-dependent Lyapunov functions
and real parametric uncertainty", *IEEE TAC* 41(3), 1996, multi-convexity).
``X(δ) ≻ 0`` at the vertices (checked) gives ``X(δ) ≻ 0`` on the box, hence
robust stability and ``X(δ) ⪰ P(δ)``, so
``‖T(δ)‖₂² ≤ p(δ) = tr(C(δ) X(δ) C(δ)ᵀ)``, a polynomial of degree ≤ 3 in each
δ_i.  Its maximum over the box is bounded rigorously by the largest of its
Bernstein coefficients (the Bernstein basis is non-negative and sums to one),
refined by branch and bound on sub-boxes until the gap to the largest value
found is below 1e-6 (Garloff, "The Bernstein algorithm", *Interval Comput.*
2, 1993).  With ``X_i = 0``, ``M_i = 0`` this is the common-X test, so the
bound is never looser (up to solver accuracy).  ``X_i`` may be restricted to a
subspace ``U`` of dimension ``r`` (``rank``), the dominant directions of the
vertex gramians' deviation from the nominal one: any feasible point is still a
certificate, and the SDP stays small enough for an interior-point solver at
HDD size (38 states).

Full-block scalings (``method="scaling"``, many parameters)
-----------------------------------------------------------
Writing the δ_i-term of an LMI as ``δ_i (L_i M_i + M_iᵀ L_iᵀ)`` with ``L_i``
constant (a rank factorisation of the basis matrix, ``M_i`` linear in ``X``),
for any ``S_i ≻ 0`` and ``|δ_i| ≤ 1``

    δ_i (L_i M_i + M_iᵀ L_iᵀ) ⪯ L_i S_i L_iᵀ + M_iᵀ S_i⁻¹ M_i,

so ``[[F₀ + Σ L_i S_i L_iᵀ, M₁ᵀ, …], [M₁, −S₁, …], …] ⪯ 0`` implies
``F(δ) ⪯ 0`` on the box (Young's inequality and a Schur complement; the
scaled-bounded-real / D-scaling relaxation, e.g. Scherer, "LMI relaxations in
robust control", *Eur. J. Control* 12, 2006).  It is more conservative than the
vertex test but grows linearly in k.

Verification
------------
The solver's objective is never reported.  The certificate is checked in numpy
and, where a solver residual violates it slightly, repaired so that it holds
exactly: violated directions of (P2) are added to ``M_i`` (a positive
semidefinite correction, the smallest that restores (P2)), then ``(X, M)`` is
enlarged by a factor ``c ≥ 1`` until every vertex condition holds
(``c Y_v + B_v B_vᵀ ⪯ (c − 1) λ_max(Y_v) I + η I ⪯ 0``, ``Y_v`` the part without
``B``).  The bound is then recomputed from the certificate: ``c · max_δ p(δ)`` (Bernstein)
for ``pdlf``, ``max_δ tr(C(δ) X C(δ)ᵀ)`` for a
common ``X`` (a convex quadratic in δ: its maximum sits at a vertex and is
enumerated exactly).
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import control
import cvxpy as cp
import numpy as np
import scipy.linalg as sla
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from .._validation import check_positive_int
from ..uncertainty.uss import UncertainStateSpace
from ._bound_sdp import at, pdlf_sdp, scaling_sdp, verify_common, verify_pdlf, vertex_sdp
from ._bound_sdp import corners as _corners
from ._bound_taylor import adaptive_bound, vertex_h2
from .closedloop import ClosedLoopScaling, _h2_scaled, _is_discrete

__all__ = ["GuaranteedBound", "guaranteed_h2_bound"]

MAX_SDP_VERTICES = 64
#: pdlf: X(δ) varies in every direction up to this many states, else in _PDLF_RANK
_PDLF_IPM_STATES = 20
_PDLF_RANK = 24
_TAYLOR_MAX_PARAMS = 8


@dataclass(frozen=True)
class GuaranteedBound:
    """Result of :func:`guaranteed_h2_bound`.

    Parameters
    ----------
    bound : float
        Upper bound of ``‖T(δ)‖₂`` over the whole box (``inf`` if not certified).
    certified : bool
        Whether the LMIs were feasible and verified: robust stability and the
        bound hold on the box.
    method : str
        ``"pdlf"``, ``"vertex"`` or ``"scaling"``.
    X : numpy.ndarray or None
        The Lyapunov certificate in the closed loop's own coordinates and units:
        shape (n, n) for a common matrix, (k + 1, n, n) for ``pdlf``
        (``X(δ) = X[0] + Σ δ_i X[i]``); see :meth:`lyapunov_matrix`.
    solve_time : float
        Seconds spent in the SDP solver (``taylor``: in the whole computation).
    status : str
        Solver status.
    inflation : float
        Factor ``c ≥ 1`` by which the solver's ``X`` was enlarged to pass the
        numerical check (1 when it passed as is).
    pieces : tuple of GuaranteedBound
        With ``split > 1`` or ``method="taylor"``: the certificate of every
        sub-box, in its own coordinates ``δ' = (δ − centre) / half_width``, else
        empty.
    centres : numpy.ndarray or None
        The sub-box centres, shape (number of pieces, k).
    half_widths : numpy.ndarray or None
        The sub-box half widths, shape (number of pieces, k).

    Examples
    --------
    >>> GuaranteedBound(1.0, True, "vertex", None, 0.0, "optimal").certified
    True
    """

    bound: float
    certified: bool
    method: str
    X: np.ndarray | None
    solve_time: float
    status: str
    inflation: float = 1.0
    pieces: tuple = ()
    centres: np.ndarray | None = None
    half_widths: np.ndarray | None = None

    def lyapunov_matrix(self, delta) -> np.ndarray:
        """The certificate ``X(δ)``: ``A(δ)X(δ) + X(δ)A(δ)ᵀ + B(δ)B(δ)ᵀ ⪯ 0`` on the box.

        Parameters
        ----------
        delta : array_like, shape (k,)
            A point of the box.

        Returns
        -------
        numpy.ndarray
            ``X(δ)`` (the common ``X`` for ``vertex`` and ``scaling``).

        Raises
        ------
        ValueError
            If there is no certificate or ``delta`` has the wrong length.

        Examples
        --------
        >>> b = GuaranteedBound(1.0, True, "pdlf", np.array([np.eye(2), np.eye(2)]), 0.0, "ok")
        >>> b.lyapunov_matrix([0.5]).tolist()
        [[1.5, 0.0], [0.0, 1.5]]
        """
        if self.pieces:
            d = np.asarray(delta, dtype=float).reshape(-1)
            if d.shape[0] != self.centres.shape[1]:
                raise ValueError(
                    f"delta: expected {self.centres.shape[1]} values, got {d.shape[0]}"
                )
            # the piece holding δ (the one nearest in its own scaled coordinates)
            j = int(np.argmin(np.max(np.abs(self.centres - d) / self.half_widths, axis=1)))
            return self.pieces[j].lyapunov_matrix((d - self.centres[j]) / self.half_widths[j])
        if self.X is None:
            raise ValueError("delta: there is no certificate (the bound is not certified)")
        if self.X.ndim == 2:
            return self.X
        d = np.asarray(delta, dtype=float).reshape(-1)
        if d.shape[0] != self.X.shape[0] - 1:
            raise ValueError(f"delta: expected {self.X.shape[0] - 1} values, got {d.shape[0]}")
        return at(self.X, d)


def _whitened(cl: UncertainStateSpace, scaling: ClosedLoopScaling, discrete: bool):
    """Time-scaled, balanced, gramian-whitened stacks ``As, Bs, Cs`` and the maps back.

    ``x = diag(d) L x̃`` with ``P₀ = L Lᵀ`` the scaled nominal gramian, and the output
    divided by the nominal norm, so that the nominal ``X ≈ I`` and the bound ≈ 1.
    """
    n, k = cl.shape[0], cl.n_params
    S0 = scaling.apply(cl.matrices(np.zeros((1, k))))[0]
    h0sq, absc = _h2_scaled(S0[None], n, discrete)
    if not np.isfinite(h0sq[0]):
        raise ValueError(
            f"cl: the nominal closed loop is unstable (abscissa {absc[0] * scaling.w0:.4g})"
        )
    BBt = S0[:n, n:] @ S0[:n, n:].T
    if discrete:
        P0 = sla.solve_discrete_lyapunov(S0[:n, :n], BBt)
    else:
        P0 = sla.solve_continuous_lyapunov(S0[:n, :n], -BBt)
    lam, V = np.linalg.eigh(0.5 * (P0 + P0.T))
    root = np.sqrt(np.clip(lam, 1e-12 * max(lam[-1], 1e-300), None))
    Lm, Li = V * root[None, :], V.T / root[:, None]
    hn = np.sqrt(max(h0sq[0], 1e-300))
    basis = np.concatenate([S0[None], scaling.apply(cl.basis) if k else np.zeros((0,) + S0.shape)])
    Sh = basis.copy()
    Sh[:, :n, :n] = Li @ basis[:, :n, :n] @ Lm
    Sh[:, :n, n:] = Li @ basis[:, :n, n:]
    Sh[:, n:, :n] = basis[:, n:, :n] @ Lm / hn
    return Sh[:, :n, :n], Sh[:, :n, n:], Sh[:, n:, :n], hn, scaling.d[:, None] * Lm


def _sub_box_bound(packed, dt, basis, options) -> GuaranteedBound:
    """One sub-box certificate from plain arrays (picklable for process executors)."""
    A, B, C, D = packed
    sub = UncertainStateSpace(control.ss(A, B, C, D, dt), list(basis))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return guaranteed_h2_bound(sub, **options)


def _piecewise(cl, split, options, progress, executor) -> GuaranteedBound:
    """Certify the ``split^k`` sub-boxes of the box (see ``split``), in order."""
    k, h = cl.n_params, 1.0 / split
    ticks = -1.0 + h * (2.0 * np.arange(split) + 1.0)  # centres of the parts of [-1, 1]
    centres = np.stack(np.meshgrid(*[ticks] * k, indexing="ij"), axis=-1).reshape(-1, k)
    basis = h * np.asarray(cl.basis)
    jobs = []
    for c in centres:
        s = cl(c)
        jobs.append(((s.A, s.B, s.C, s.D), cl.dt, basis, options))
    bar = tqdm(total=len(jobs), desc="sub-box certificates", disable=not progress, unit="box")
    pieces = []
    if executor is None:
        for job in jobs:
            pieces.append(_sub_box_bound(*job))
            bar.update()
            if not pieces[-1].certified:
                break  # one uncertified sub-box leaves the whole box uncertified
    else:
        futures = [executor.submit(_sub_box_bound, *job) for job in jobs]
        for f in futures:
            pieces.append(f.result())
            bar.update()
    bar.close()
    name = pieces[0].method
    t = sum(p.solve_time for p in pieces)
    failed = [i for i, p in enumerate(pieces) if not p.certified]  # serial: stops at one
    if failed:
        i = failed[0]
        warnings.warn(
            f"guaranteed_h2_bound: sub-box {i + 1} of {len(centres)} (centre "
            f"{np.round(centres[i], 3).tolist()}) has no verified certificate",
            stacklevel=3,
        )
        return GuaranteedBound(np.inf, False, name, None, t, pieces[i].status)
    return GuaranteedBound(
        max(p.bound for p in pieces),
        True,
        name,
        None,
        t,
        "; ".join(sorted({p.status for p in pieces})),
        max(p.inflation for p in pieces),
        pieces=tuple(pieces),
        centres=centres,
        half_widths=np.full(centres.shape, h),
    )


def _gramian_subspace(As, Bs, rank: int) -> np.ndarray:
    """Dominant ``rank`` directions of the vertex gramians' deviations from the nominal one."""
    n, k = As.shape[1], As.shape[0] - 1
    if rank >= n or k == 0:
        return np.eye(n)
    dev = []
    for d in _corners(k):
        Bv = at(Bs, d)
        P = sla.solve_continuous_lyapunov(at(As, d), -(Bv @ Bv.T))
        dev.append(0.5 * (P + P.T) - np.eye(n))  # whitened: nominal gramian = I
    return np.linalg.svd(np.hstack(dev))[0][:, :rank]


def guaranteed_h2_bound(
    cl: UncertainStateSpace,
    method: str = "auto",
    scaling: ClosedLoopScaling | None = None,
    margin: float = 1e-6,
    solver: str = "auto",
    eps: float = 1e-4,
    max_iters: int = 5000,
    rank: int | None = None,
    split: int = 1,
    progress: bool = False,
    executor=None,
    rtol: float = 2e-3,
    max_cells: int = 2000,
) -> GuaranteedBound:
    """Guaranteed H2 cost of an affine closed loop over the whole box ‖δ‖∞ ≤ 1.

    ``"taylor"`` (the default in continuous time) builds a piecewise affine
    parameter-dependent Lyapunov certificate in closed form, without an SDP: on
    each sub-box of an adaptive partition, the centre's gramian and its first
    derivatives (``k + 1`` Lyapunov equations) plus a margin that provably
    dominates the second-order remainder
    (:mod:`ctrl_uncertain.robust._bound_taylor`); sub-boxes are bisected until the
    bound is within ``rtol`` of the largest H2 norm met.  On the 38-state HDD loop
    (k = 3) this takes seconds and comes within 0.1 % of the worst vertex.

    The other methods solve the SDP of their certificate (module docstring): an affine
    parameter-dependent Lyapunov matrix (``"pdlf"``), a common one at every
    vertex (``"vertex"``) or with full-block scalings (``"scaling"``), on the
    time-scaled, balanced closed loop with the output normalised by the nominal
    norm and the states whitened by the nominal gramian (``P₀ = L Lᵀ``,
    ``x = L x̂``, so that ``X ≈ I``).  Interior-point CLARABEL forms dense
    barrier Hessians of every PSD cone: on the 38-state HDD loop (k = 3, 8
    vertices) the common-X ``vertex`` form takes about a minute, ``pdlf`` about
    460 s and 3.5 GB (measured on 2 cores, issue 17), and ``pdlf`` with
    ``split=2`` about 1300 s; ``"taylor"`` gets a tighter bound in seconds.
    First-order SCS (on request, or ``"auto"`` for ``scaling`` above 16 states)
    needs far less memory; at its lower accuracy the certificate may fail the
    numerical check, and CLARABEL is then tried.  Solver accuracy only affects tightness: the
    certificate is verified and, if needed, repaired in numpy, so the returned
    bound is rigorous.

    Parameters
    ----------
    cl : UncertainStateSpace
        Closed loop with ``D = 0`` (see :func:`closed_loop`).
    method : {"auto", "taylor", "pdlf", "vertex", "scaling"}, optional
        ``"auto"``: ``taylor`` if ``2^k ≤ 64``, else ``scaling``; discrete-time
        loops (``cl.dt > 0``) support ``"vertex"`` only (the Stein-inequality
        form of :func:`vertex_sdp`), which ``"auto"`` selects.  ``taylor``
        accepts up to 8 parameters.
    scaling : ClosedLoopScaling, optional
        Default: from the nominal ``A``.
    margin : float, optional
        Strictness margin ε of the Lyapunov inequality in whitened units
        (``⪯ −ε I``); it absorbs the solver's residuals so that the numerical
        check passes.
    solver : {"auto", "CLARABEL", "SCS"}, optional
        ``"auto"``: CLARABEL for ``vertex`` and ``pdlf`` (any size) and for
        ``scaling`` up to 16 states; SCS for ``scaling`` above 16 states.  The
        other solver is tried if the first one's certificate does not verify.
    eps : float, optional
        SCS tolerance (``eps_abs = eps_rel``).
    max_iters : int, optional
        SCS iteration limit.
    rank : int, optional
        ``pdlf`` only: dimension ``r`` of the subspace in which ``X(δ)`` varies
        (module docstring).  Default: every state up to 20 states, else 24.
    split : int, optional
        Divide every axis of the box into ``split`` equal parts and certify each
        of the ``split^k`` sub-boxes on its own (each is again an affine box
        around its centre); the bound is the largest sub-box bound and holds on
        the whole box.  A piecewise certificate reaches boxes that no single one
        covers, at ``split^k`` times the cost (``scaling`` is then recomputed
        per sub-box).  ``taylor``: the initial partition of its adaptive search.
    progress : bool, optional
        Show a progress bar over the sub-boxes (``split > 1`` or ``taylor``).
    executor : concurrent.futures.Executor, optional
        Solve the sub-boxes in parallel (e.g. a ``ProcessPoolExecutor``; each
        job carries plain arrays); default serially, stopping at the first
        sub-box without a certificate.  Not used by ``taylor``.
    rtol : float, optional
        ``taylor`` only: refine the partition until the bound is within
        ``1 + rtol`` of the largest H2 norm met at vertices and sub-box centres
        (or ``max_cells`` is reached; the bound is rigorous either way).
    max_cells : int, optional
        ``taylor`` only: largest number of sub-box certificates computed.

    Returns
    -------
    GuaranteedBound
        The bound and certificate; ``bound = inf``, ``certified = False`` (with a
        warning) if the SDP is infeasible or its solution does not verify, or
        (``taylor``) if a sub-box centre is unstable or ``max_cells`` sub-boxes
        leave one without a certificate.

    Raises
    ------
    ValueError
        If ``method`` or ``solver`` is unknown, ``margin``, ``eps`` or ``rtol`` is
        not positive, ``max_cells`` is not a positive integer, a continuous loop
        has a feedthrough, or the nominal closed loop is unstable.

    Examples
    --------
    >>> import control
    >>> cl = UncertainStateSpace(control.ss(-2.0, 1.0, 1.0, 0.0), [np.diag([1.0, 0.0])])
    >>> res = guaranteed_h2_bound(cl)  # worst at δ = 1: ‖1/(s + 1)‖₂ = 1/√2
    >>> res.method, res.certified, bool(1 / np.sqrt(2) <= res.bound <= 1.002 / np.sqrt(2))
    ('taylor', True, True)
    """
    if method not in ("auto", "taylor", "pdlf", "vertex", "scaling"):
        raise ValueError(
            f"method: expected 'auto', 'taylor', 'pdlf', 'vertex' or 'scaling', got {method!r}"
        )
    if not (np.isfinite(rtol) and rtol > 0):
        raise ValueError(f"rtol: must be a positive number, got {rtol}")
    max_cells = check_positive_int(max_cells, "max_cells")
    if not (np.isfinite(margin) and margin > 0):
        raise ValueError(f"margin: must be a positive number, got {margin}")
    if solver not in ("auto", "CLARABEL", "SCS"):
        raise ValueError(f"solver: expected 'auto', 'CLARABEL' or 'SCS', got {solver!r}")
    if not (np.isfinite(eps) and eps > 0):
        raise ValueError(f"eps: must be a positive number, got {eps}")
    max_iters = check_positive_int(max_iters, "max_iters")
    split = check_positive_int(split, "split")
    n = cl.shape[0]
    k = cl.n_params
    discrete = _is_discrete(cl.dt)
    if not discrete and (np.any(cl.nominal.D != 0) or np.any(cl.basis[:, n:, n:] != 0)):
        raise ValueError(
            "cl: the continuous closed loop has a feedthrough D, so its H2 norm is infinite"
        )
    if method == "auto":
        method = "vertex" if discrete else "taylor" if 2**k <= MAX_SDP_VERTICES else "scaling"
    if discrete and method != "vertex":
        raise ValueError(f"method: discrete-time loops support 'vertex' only, got {method!r}")
    if split > 1 and k and split**k > 4096:
        raise ValueError(f"split: {split}**{k} sub-boxes is too many (at most 4096)")
    if method == "taylor":
        if k > _TAYLOR_MAX_PARAMS:
            raise ValueError(f"method: 'taylor' supports at most 8 parameters, got {k}")
        if scaling is None:
            scaling = ClosedLoopScaling.from_matrix(cl.nominal.A)
        return _taylor_bound(cl, scaling, rtol, max_cells, split, progress)
    if split > 1 and k:
        options = dict(method=method, margin=margin, solver=solver, eps=eps)
        options.update(max_iters=max_iters, rank=rank)
        return _piecewise(cl, split, options, progress, executor)
    if solver == "auto":
        solver = "SCS" if method == "scaling" and n > 16 else "CLARABEL"
    if scaling is None:
        scaling = ClosedLoopScaling.from_matrix(cl.nominal.A, discrete)
    As, Bs, Cs, hn, T = _whitened(cl, scaling, discrete)
    if method == "pdlf":
        if k and np.max(np.linalg.eigvals(at(As, _corners(k))).real) >= 0:
            warnings.warn(
                "guaranteed_h2_bound: a vertex is unstable; no certificate exists", stacklevel=2
            )
            return GuaranteedBound(np.inf, False, method, None, 0.0, "unstable vertex")
        if rank is None:
            rank = n if n <= _PDLF_IPM_STATES else _PDLF_RANK
        rank = check_positive_int(rank, "rank")
        prob, read = pdlf_sdp(As, Bs, Cs, margin, _gramian_subspace(As, Bs, rank))
    elif method == "vertex":
        prob, read = vertex_sdp(As, Bs, Cs, margin, discrete)
    else:
        prob, read = scaling_sdp(As, Bs, Cs, margin)

    t0 = time.perf_counter()
    status, val, Xw, infl = "error", None, None, np.inf
    for name in dict.fromkeys((solver, "SCS" if solver == "CLARABEL" else "CLARABEL")):
        # CLARABEL at default settings: looser tolerances fail the numerical check
        opts = {"eps_abs": eps, "eps_rel": eps, "max_iters": max_iters} if name == "SCS" else {}
        try:
            prob.solve(solver=name, **opts)
        except cp.error.SolverError as exc:
            status = f"solver error: {exc}"
            continue
        status = str(prob.status)
        if status.startswith("infeasible") and not status.endswith("inaccurate"):
            break  # no certificate of this form exists: another solver will not help
        cert = read()
        if cert.get("X") is None:
            continue
        if method == "pdlf":
            val, Xw, infl = verify_pdlf(As, Bs, Cs, cert)
        else:
            val, Xw, infl = verify_common(As, Bs, Cs, cert["X"], method, discrete)
            if val is not None and cert.get("Z") is not None:
                val = min(val, infl * float(np.trace(cert["Z"])))
        if val is not None:
            break
    solve_time = time.perf_counter() - t0
    if val is None:
        warnings.warn(
            f"guaranteed_h2_bound: no verified Lyapunov certificate ({method} SDP status "
            f"{status}); the closed loop may not be robustly stable on the box, or the "
            "certificate is too conservative",
            stacklevel=2,
        )
        return GuaranteedBound(np.inf, False, method, None, solve_time, status, infl)
    bound = np.sqrt(scaling.w0) * hn * np.sqrt(max(val, 0.0))
    return GuaranteedBound(
        float(bound), True, method, _to_original(Xw, T), solve_time, status, infl
    )


def _to_original(Xw: np.ndarray, T: np.ndarray) -> np.ndarray:
    """A whitened certificate (one matrix or a stack) in the closed loop's coordinates.

    ``x = T x̃`` and time unit 1/ω₀: ``A X + X Aᵀ + B Bᵀ = ω₀ T (Ã X̃ + X̃ Ãᵀ + B̃ B̃ᵀ) Tᵀ``.
    """
    return T @ Xw @ T.T if Xw.ndim == 2 else np.einsum("ab,ibc,dc->iad", T, Xw, T)


def _taylor_bound(cl, scaling, rtol, max_cells, split=1, progress=False) -> GuaranteedBound:
    """Whole-box bound of a continuous closed loop by adaptive Taylor certificates.

    Parameters
    ----------
    cl : UncertainStateSpace
        Continuous-time closed loop with ``D = 0``.
    scaling : ClosedLoopScaling
        Time and state scaling.
    rtol, max_cells, split, progress
        See :func:`adaptive_bound`.

    Returns
    -------
    GuaranteedBound
        ``method="taylor"``, one piece per leaf of the partition (certificates
        in the closed loop's coordinates); uncertified (with a warning) if a
        vertex or a sub-box centre is unstable or a leaf has no certificate.
    """
    As, Bs, Cs, hn, T = _whitened(cl, scaling, False)
    unit = np.sqrt(scaling.w0) * hn  # whitened squared norm -> H2 norm: unit * sqrt(·)
    t0 = time.perf_counter()
    # 38-state eigendecompositions: threaded BLAS only adds overhead (10-100x on a busy machine)
    with threadpool_limits(limits=1, user_api="blas"):
        h2v = vertex_h2(As, Bs, Cs)
        if not np.all(np.isfinite(h2v)):
            warnings.warn(
                "guaranteed_h2_bound: a vertex is unstable; no certificate exists", stacklevel=3
            )
            return GuaranteedBound(np.inf, False, "taylor", None, 0.0, "unstable vertex")
        leaves, _, status = adaptive_bound(
            As, Bs, Cs, float(np.max(h2v)), rtol, max_cells, split, progress
        )
    elapsed = time.perf_counter() - t0
    worst = max(c.bound2 for c in leaves)
    if not np.isfinite(worst):
        warnings.warn(
            f"guaranteed_h2_bound: no verified taylor certificate ({status}, {len(leaves)} "
            "sub-boxes); the closed loop may not be robustly stable on the box",
            stacklevel=3,
        )
        return GuaranteedBound(np.inf, False, "taylor", None, elapsed, status)
    pieces = tuple(
        GuaranteedBound(
            float(unit * np.sqrt(c.bound2)), True, "taylor", _to_original(c.X, T), 0.0, status
        )
        for c in leaves
    )
    return GuaranteedBound(
        float(unit * np.sqrt(worst)),
        True,
        "taylor",
        None,
        elapsed,
        f"{status} ({len(leaves)} sub-boxes)",
        pieces=pieces,
        centres=np.array([c.centre for c in leaves]),
        half_widths=np.array([c.half for c in leaves]),
    )
