"""H2 refinement of B and C with A fixed, against a full-order model (paper eqs. 22-31).

Like the pointwise refinement (:mod:`ctrl_uncertain.reduction.pointwise`, eqs.
11-21) it alternates between B̂ and Ĉ, each half-step an exact minimisation (the
closed form of eq. 30 from the gramians of eqs. 28 and 31), so the cost history
is non-increasing. Discrete-time models use the Stein gramians and the discrete
H2 norm (:mod:`ctrl_uncertain.reduction.h2`, eq. H2d).
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla

from .._validation import check_statespace
from ..linalg import check_same_timebase, is_discrete, solve_observability_gramian, time_scale
from .h2 import MARGINAL_RTOL, h2_norm, marginal_split
from .refinement import RefinementResult, _check_tol_iter, _free_masks

__all__ = ["h2_cost", "refine_h2"]


def _as_weight(w, name: str, ref=None) -> control.StateSpace:
    if isinstance(w, control.TransferFunction):
        if w.ninputs != 1 or w.noutputs != 1:
            raise ValueError(f"{name}: weights must be SISO, got {w.noutputs}x{w.ninputs}")
        num = np.trim_zeros(np.atleast_1d(np.asarray(w.num[0][0], float)), "f")
        den = np.trim_zeros(np.atleast_1d(np.asarray(w.den[0][0], float)), "f")
        if num.size > den.size:
            raise ValueError(f"{name}: weight is improper (numerator degree > denominator)")
        w = control.ss(w)
    if not isinstance(w, control.StateSpace):
        raise ValueError(f"{name}: expected a control LTI system, got {type(w).__name__}")
    if w.ninputs != 1 or w.noutputs != 1:
        raise ValueError(f"{name}: weights must be SISO systems")
    if ref is not None:
        check_same_timebase(name, w, ref, "full")
    if not np.all(np.isfinite(w.A)) or not (
        np.all(np.isfinite(w.B)) and np.all(np.isfinite(w.C)) and np.all(np.isfinite(w.D))
    ):
        raise ValueError(f"{name}: weight has non-finite entries")
    if w.nstates and is_discrete(w):
        if np.max(np.abs(np.linalg.eigvals(w.A))) >= 1.0 - MARGINAL_RTOL:
            raise ValueError(f"{name}: weight is not stable (eq. 23 needs a stable W)")
    elif w.nstates and np.max(np.linalg.eigvals(w.A / time_scale(w.A)).real) >= -MARGINAL_RTOL:
        raise ValueError(f"{name}: weight is not stable (eq. 23 needs a stable W)")
    return w


def _parse_weights(weights, ny: int, nu: int, ref=None):
    if weights is None:
        return None
    if isinstance(weights, (control.TransferFunction, control.StateSpace)):
        w = _as_weight(weights, "weights", ref)
        return [[w] * nu for _ in range(ny)]
    try:
        rows = list(weights)
        ok = len(rows) == ny and all(len(list(r)) == nu for r in rows)
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(f"weights: expected None, one SISO LTI or a ({ny}, {nu}) nested list")
    return [
        [_as_weight(w, f"weights[{i}][{j}]", ref) for j, w in enumerate(r)]
        for i, r in enumerate(rows)
    ]


def _eval(sys_like, s: np.ndarray) -> np.ndarray:
    a, b, c = sys_like
    n = a.shape[0]
    if n == 0:
        return np.zeros((s.size, c.shape[0], b.shape[1]), complex)
    return c[None] @ np.linalg.solve(s[:, None, None] * np.eye(n) - a[None], b[None])


def _prepare(full, reduced, weights):
    check_statespace(full, "full")
    check_statespace(reduced, "reduced")
    if (full.noutputs, full.ninputs) != (reduced.noutputs, reduced.ninputs):
        raise ValueError(
            f"reduced: has {reduced.noutputs}x{reduced.ninputs} channels, "
            f"full has {full.noutputs}x{full.ninputs}"
        )
    check_same_timebase("reduced", reduced, full, "full")
    discrete = is_discrete(full)
    ny, nu = full.noutputs, full.ninputs
    wts = _parse_weights(weights, ny, nu, full)
    sf = marginal_split(full.A, discrete=discrete)
    sr = marginal_split(reduced.A, discrete=discrete)
    fm, fs = sf.parts(full)
    rm, _ = sr.parts(reduced)
    # marginal (rigid-body / unstable) parts must agree, else J_mr is infinite
    if discrete:
        s = np.exp(1j * np.array([0.01, 0.1, 1.0]))
    else:
        s = 1j * time_scale(full.A) * np.array([0.01, 0.1, 1.0])
    gm = _eval((fm.A, fm.B, fm.C), s)
    hm = _eval((rm.A, rm.B, rm.C), s)
    ref = max(np.max(np.abs(gm)), np.max(np.abs(_eval((fs.A, fs.B, fs.C), s))), 1e-300)
    if fm.nstates != rm.nstates or np.max(np.abs(gm - hm)) > 1e-8 * ref:
        raise ValueError(
            f"reduced: its marginal/unstable part ({rm.nstates} states) differs from "
            f"the full model's ({fm.nstates} states); J_mr (eq. 24) would be infinite. "
            "Keep the rigid-body block identical in both models"
        )
    dd = np.asarray(full.D, float) - np.asarray(reduced.D, float)
    dref = max(np.max(np.abs(full.D)), 1e-300) if full.D.size else 1.0
    for i in range(ny):
        for j in range(nu):
            # discrete: a D difference is finite but outside the (B, C) problem; require equality
            dw = 1.0 if wts is None or discrete else float(np.asarray(wts[i][j].D).ravel()[0])
            if abs(dw * dd[i, j]) > 1e-12 * dref:
                raise ValueError(
                    f"reduced: feedthrough D[{i}, {j}] differs from full's"
                    + (
                        "; discrete-time J_mr here needs equal D"
                        if discrete
                        else " and the weight is not strictly proper there; "
                        "J_mr (eq. 24) would be infinite"
                    )
                )
    return wts, fs, sr


def _error_channel(fs, a_r, b_r, c_r, w, i, j) -> control.StateSpace:
    """Realization (27) of H̄_ij = W_ij (G_ij - Ĝ_ij) on the stable parts."""
    ns, nr = fs.nstates, a_r.shape[0]
    ci, chi = fs.C[i : i + 1], c_r[i : i + 1]
    if w is None:
        ah = sla.block_diag(fs.A, a_r)
        ch = np.hstack([ci, -chi])
        return control.ss(ah, np.vstack([fs.B[:, j : j + 1], b_r[:, j : j + 1]]), ch, 0, fs.dt)
    nw = w.nstates
    ah = np.zeros((nw + ns + nr,) * 2)
    ah[:nw, :nw] = w.A
    ah[:nw, nw : nw + ns] = w.B @ ci
    ah[:nw, nw + ns :] = -w.B @ chi
    ah[nw : nw + ns, nw : nw + ns] = fs.A
    ah[nw + ns :, nw + ns :] = a_r
    bh = np.vstack([np.zeros((nw, 1)), fs.B[:, j : j + 1], b_r[:, j : j + 1]])
    ch = np.hstack([w.C, w.D @ ci, -w.D @ chi])
    return control.ss(ah, bh, ch, 0, fs.dt)


def _stable_cost(fs, a_r, b_r, c_r, wts) -> float:
    ny, nu = c_r.shape[0], b_r.shape[1]
    if wts is None:
        err = control.ss(
            sla.block_diag(fs.A, a_r), np.vstack([fs.B, b_r]), np.hstack([fs.C, -c_r]), 0, fs.dt
        )
        return h2_norm(err) ** 2 if err.nstates else 0.0
    return float(
        sum(
            h2_norm(_error_channel(fs, a_r, b_r, c_r, wts[i][j], i, j)) ** 2
            for i in range(ny)
            for j in range(nu)
        )
    )


def _b_step(fs, a_hat, b_hat, c_hat, split, wts, free_b) -> np.ndarray:
    """Optimal free entries of B̂ given Ĉ (eqs. 27-31), marginal part held fixed."""
    m = split.n_marginal
    ls, rs, lm = split.tinv[m:], split.t[:, m:], split.tinv[:m]
    a_s = ls @ a_hat @ rs
    c_s = c_hat @ rs
    ns, nr = fs.nstates, a_s.shape[0]
    ny, nu = c_hat.shape[0], b_hat.shape[1]
    b_new = b_hat.copy()
    q_all = None
    discrete = is_discrete(fs)
    if wts is None:
        # Σ_i Q_ij (eq. 31) without weights is the gramian for all outputs at once
        q_all = solve_observability_gramian(
            sla.block_diag(fs.A, a_s), np.hstack([fs.C, -c_s]), discrete
        )
    for j in range(nu):
        if q_all is not None:
            q23, q33 = q_all[:ns, ns:], q_all[ns:, ns:]
        else:
            q23, q33 = np.zeros((ns, nr)), np.zeros((nr, nr))
            for i in range(ny):
                h = _error_channel(fs, a_s, np.zeros((nr, nu)), c_s, wts[i][j], i, j)
                q = solve_observability_gramian(h.A, h.C, discrete)  # eq. 28 (Stein if discrete)
                nw = h.nstates - ns - nr
                q23 += q[nw : nw + ns, nw + ns :]
                q33 += q[nw + ns :, nw + ns :]
        fr = free_b[:, j]
        if not fr.any():
            continue
        f = np.eye(b_hat.shape[0])[:, fr]  # b̂_j = b̂_cur + F Δz
        e = lm @ f  # marginal part L_m b̂_j held fixed: Δz ∈ null(E)
        cs = np.linalg.norm(np.vstack([e, ls @ f]), axis=0)
        cs[cs == 0] = 1.0
        if e.shape[0]:
            en = e / cs[None, :]
            rn = np.linalg.norm(en, axis=1)
            rn[rn == 0] = 1.0
            nsp = sla.null_space(en / rn[:, None]) / cs[:, None]
        else:
            nsp = np.eye(f.shape[1])
        if nsp.shape[1] == 0:
            continue
        # J_j(b̂) = const + 2 b_jᵀ Q23 L_s b̂ + b̂ᵀ L_sᵀ Q33 L_s b̂ (eq. 29, cost of eq. 24);
        # with b̂ = b̂_cur + F N y the stationarity condition is H y = -g, which for
        # L_s = F = N = I is exactly eq. 30: b̂_j = -(Q33)^-1 Q23ᵀ b_j
        p = ls @ f @ nsp
        hmat = p.T @ q33 @ p
        g = p.T @ (q33 @ (ls @ b_hat[:, j]) + q23.T @ fs.B[:, j])
        sc = np.sqrt(np.abs(np.diag(hmat)))
        sc[sc == 0] = 1.0
        y = np.linalg.lstsq(hmat / np.outer(sc, sc), -g / sc, rcond=None)[0] / sc
        b_new[:, j] = b_hat[:, j] + f @ (nsp @ y)
    return b_new


def _transpose_parts(fs, split, wts):
    fst = control.ss(fs.A.T, fs.C.T, fs.B.T, fs.D.T, fs.dt)
    spt = type(split)(split.tinv.T, split.t.T, split.n_marginal, split.permutation)
    wt = None if wts is None else [list(r) for r in zip(*wts, strict=True)]
    return fst, spt, wt


def h2_cost(full: control.StateSpace, reduced: control.StateSpace, weights=None) -> float:
    """Model-reduction cost ``J_mr = Σ_ij ‖W̄_ij (G_ij - Ĝ_ij)‖₂²`` (eq. 24).

    The marginal/unstable parts (e.g. a rigid-body ``b0/s²`` block) of both
    models must be identical; they cancel and the cost is that of the stable
    parts, computed with time scaling and state balancing (see :mod:`.h2`).
    Discrete-time models (same ``dt``) use the discrete H2 norm (eq. H2d of
    :mod:`.h2`); their marginal part is ``|z| >= 1 − 1e-6`` (rigid body: z = 1).

    Parameters
    ----------
    full : control.StateSpace
        Full-order model ``G``, continuous or discrete time.
    reduced : control.StateSpace
        Reduced model ``Ĝ``, same inputs and outputs.
    weights : None, control LTI or nested list, optional
        ``W̄_ij`` of eq. 23: None (all ones), one stable proper SISO system for
        every channel, or an (ny, nu) nested list of them.

    Returns
    -------
    float
        ``J_mr`` (squared H2 norms, not their square root).

    Raises
    ------
    ValueError
        If the marginal parts or (where the weight is not strictly proper) the
        feedthroughs differ (infinite cost), on mismatched shapes, for an
        unstable, improper or non-SISO weight, or when the models (or weights)
        mix continuous and discrete time or different sample times.

    Examples
    --------
    >>> import control
    >>> g = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]])
    >>> round(h2_cost(g, control.ss([[-1.0]], [[0.5]], [[1.0]], [[0.0]])), 12)
    0.125
    """
    wts, fs, sr = _prepare(full, reduced, weights)
    _, rs = sr.parts(reduced)
    return _stable_cost(fs, rs.A, rs.B, rs.C, wts)


def refine_h2(
    full: control.StateSpace,
    reduced: control.StateSpace,
    weights=None,
    max_iter: int = 100,
    tol: float = 1e-12,
    fixed="zeros",
) -> RefinementResult:
    """H2-optimal refinement of B̂ and Ĉ of a reduced model with Â fixed (eqs. 22-31).

    Alternates the closed-form input update ``b̂_j = -(Q_j^33)⁻¹ (Q_j^23)ᵀ b_j``
    (eq. 30, with the gramians of the error realization (27) from eq. 28,
    summed over outputs, eq. 31) and the same update on the transposed systems
    for Ĉ, until the relative change of ``J_mr`` (eq. 24) is below ``tol``.
    The marginal part of the reduced model (rigid-body block) must equal the
    full model's and is kept exactly; only the stable part is optimised.
    Discrete-time models work the same way with the Stein gramians (eq. 28
    with ``Aᵀ Q A − Q + Cᵀ C = 0``; eq. 30 is unchanged).

    Parameters
    ----------
    full : control.StateSpace
        Full-order model ``G``, continuous or discrete time.
    reduced : control.StateSpace
        Starting reduced model ``Ĝ`` (e.g. from balanced truncation); its Â and
        D are kept.
    weights : None, control LTI or nested list, optional
        ``W̄_ij`` of eq. 23 (see :func:`h2_cost`).
    max_iter : int, optional
        Maximum number of (B̂, Ĉ) iterations.
    tol : float, optional
        Relative cost change at which to stop.
    fixed : {"zeros"}, None or (mask_B, mask_C), optional
        Entries of B̂, Ĉ held at their value: ``"zeros"`` (structural zeros of
        the reduced model), None, or boolean masks (True = held).

    Returns
    -------
    RefinementResult
        ``.sys`` the refined reduced model, ``.cost`` the history of ``J_mr``.

    Raises
    ------
    ValueError
        As :func:`h2_cost`, and for a bad ``fixed``, ``max_iter`` or ``tol``.

    Examples
    --------
    >>> import control
    >>> g = control.ss([[-1.0, 0], [0, -1.1]], [[1.0], [1.0]], [[1.0, 1.0]], [[0.0]])
    >>> r = control.ss([[-1.05]], [[1.0]], [[1.0]], [[0.0]])
    >>> res = refine_h2(g, r)
    >>> bool(res.cost[-1] < res.cost[0])
    True
    """
    wts, fs, sr = _prepare(full, reduced, weights)
    max_iter, tol = _check_tol_iter(max_iter, tol)
    a_hat = np.asarray(reduced.A, float)
    b_hat, c_hat = np.asarray(reduced.B, float).copy(), np.asarray(reduced.C, float).copy()
    free_b, free_c = _free_masks(fixed, b_hat, c_hat)
    fst, srt, wtt = _transpose_parts(fs, sr, wts)
    m = sr.n_marginal

    def cost(b_, c_):
        return _stable_cost(
            fs, sr.tinv[m:] @ a_hat @ sr.t[:, m:], sr.tinv[m:] @ b_, c_ @ sr.t[:, m:], wts
        )

    history = [cost(b_hat, c_hat)]
    # an exact match (rounding level of ‖G_s‖²) counts as converged
    floor = 1e-24 * (h2_norm(control.ss(fs.A, fs.B, fs.C, 0, fs.dt)) ** 2 if fs.nstates else 0.0)
    converged, it = False, 0
    for it in range(1, max_iter + 1):  # noqa: B007 - ``it`` is reported
        b_hat = _b_step(fs, a_hat, b_hat, c_hat, sr, wts, free_b)
        # Ĉ: the B̂ problem for the transposed systems and weights (§IV)
        c_hat = _b_step(fst, a_hat.T, c_hat.T, b_hat.T, srt, wtt, free_c.T).T
        history.append(cost(b_hat, c_hat))
        if abs(history[-2] - history[-1]) <= tol * history[-2] or history[-1] <= floor:
            converged = True
            break
    out = control.ss(a_hat, b_hat, c_hat, reduced.D, reduced.dt)
    return RefinementResult(out, np.array(history), it, converged)
