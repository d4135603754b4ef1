"""Pointwise refinement of B and C with A fixed, against FRF data (paper eqs. 11-21).

The state matrix stays fixed (the identified eigenvalues); the algorithm
alternates between the input matrix and the output matrix, each half-step being
an exact weighted least-squares minimisation (eq. 21), so the cost history is
non-increasing. Entries of B and C that are structural zeros can be held at
zero so that the number of uncertain parameters does not grow (paper §III.B).
The H2 counterpart (eqs. 22-31) is :mod:`ctrl_uncertain.reduction.h2_refinement`.

Discrete-time models (``dt`` set; the paper's future work, Fig. 5 discussion)
are accepted too: the pointwise cost evaluates the model on the unit circle,
``G(e^{jωT})`` (data measured through a sampled loop are then matched without
the spurious zeros a continuous model needs near Nyquist). Mixing continuous
and discrete models, or different sample times, is an error.
"""

from __future__ import annotations

from collections.abc import Callable

import control
import numpy as np

from .._validation import as_finite_array, check_frequencies, check_statespace
from ..linalg import _scaled_lstsq, balance_states, is_discrete, time_scale
from .refinement import RefinementResult, _check_tol_iter, _free_masks

__all__ = ["check_sampled_data", "refine_pointwise"]


def _as_frf(data) -> tuple[np.ndarray, np.ndarray]:
    """Adapter: FRD, or anything with ``.omega`` and ``.frf`` → (omega, F[ny,nu,L])."""
    if isinstance(data, control.FrequencyResponseData):
        omega, frf = np.asarray(data.omega), np.asarray(data.frdata)
    elif hasattr(data, "omega") and hasattr(data, "frf"):
        omega, frf = np.asarray(data.omega), np.asarray(data.frf)
        if frf.ndim == 4:
            if frf.shape[0] != 1:
                raise ValueError(
                    f"data: expected the FRF of one plant, got a batch of {frf.shape[0]}; "
                    "select one plant (batch[p])"
                )
            frf = frf[0]
    else:
        raise TypeError(
            "data: expected a control.FrequencyResponseData or an object with "
            f".omega and .frf, got {type(data).__name__}"
        )
    omega = check_frequencies(omega, "data.omega", min_points=2)
    frf = as_finite_array(frf, "data.frf", dtype=complex)
    if frf.ndim != 3 or frf.shape[2] != omega.size:
        raise ValueError(f"data.frf: expected shape (ny, nu, {omega.size}), got {frf.shape}")
    return omega, frf


def _pointwise_weight(weight, omega: np.ndarray, frf: np.ndarray) -> np.ndarray:
    shape = frf.shape
    if isinstance(weight, str):
        if weight != "inverse":
            raise ValueError(f"weight: unknown option {weight!r}; use 'inverse', None or an array")
        mag = np.abs(frf)
        if np.any(mag == 0):
            raise ValueError("weight: 'inverse' needs |F| > 0 everywhere; data has exact zeros")
        return 1.0 / mag
    if weight is None:
        return np.ones(shape)
    if callable(weight):
        weight = weight(omega)
    w = as_finite_array(weight, "weight", dtype=complex)
    if np.all(w.imag == 0):
        w = w.real
    if w.shape == (shape[2],):
        return np.broadcast_to(w, shape).copy()
    if w.shape != shape:
        raise ValueError(f"weight: expected shape ({shape[2]},) or {shape}, got {w.shape}")
    return w


def refine_pointwise(
    sys: control.StateSpace,
    data,
    weight: str | np.ndarray | Callable | None = "inverse",
    fixed="zeros",
    max_iter: int = 50,
    tol: float = 1e-10,
) -> RefinementResult:
    """Pointwise optimisation of B and C against measured FRF data (eqs. 11-21).

    With A fixed, minimise ``J^p_mr = Σ_lk Σ_i |α_i W_lk(jω_i) (G_lk - F_lk)(jω_i)|²``
    (eq. 13, trapezoidal ``2α_i² = ω_{i+1} - ω_{i-1}``, eq. 12) alternately over
    B (weighted least squares on stacked real/imaginary parts, eqs. 17-21) and C
    (the same problem for the transposed system), until the relative change of
    the cost is below ``tol``. D is kept fixed as given (it is subtracted from
    the data).

    Parameters
    ----------
    sys : control.StateSpace
        Starting model; its A and D are kept. Continuous time (``G(jω)``) or
        discrete time (``G(e^{jω dt})``, frequencies below the Nyquist
        frequency π/dt).
    data : control.FrequencyResponseData or FRF-like
        FRF of one plant: an FRD (``frdata`` (ny, nu, L), ``omega`` rad/s) or
        any object with ``.omega`` (L,) and ``.frf`` (ny, nu, L) or (1, ny, nu, L).
        If it carries a ``.measurement`` with a sample time (an
        :class:`~ctrl_uncertain.data.frf.FRFBatch`), a discrete ``sys`` must have
        that ``dt``.
    weight : {"inverse"}, None, array_like or callable, optional
        ``W`` of eq. 11. ``"inverse"``: ``1/|F|`` (the paper's choice, Fig. 5);
        None: unweighted; an array of shape (L,) or (ny, nu, L); or a callable
        ``omega -> array`` of one of those shapes.
    fixed : {"zeros"}, None or (mask_B, mask_C), optional
        ``"zeros"``: entries of B and C that are exactly zero stay zero; None:
        every entry free; or boolean masks (True = entry held at its value).
    max_iter : int, optional
        Maximum number of (B, C) iterations.
    tol : float, optional
        Stop when ``|J_k - J_{k-1}| <= tol * J_{k-1}``.

    Returns
    -------
    RefinementResult
        ``.sys`` the refined model, ``.cost`` the history of ``J^p_mr``.

    Raises
    ------
    ValueError
        On shape mismatch between ``sys`` and ``data``, non-finite input, a bad
        ``weight`` or ``fixed``, out-of-range ``max_iter``/``tol``, or (discrete
        ``sys``) data at or above the Nyquist frequency or measured with another
        sample time.
    TypeError
        If ``sys`` or ``data`` has the wrong type.

    Examples
    --------
    >>> import control, numpy as np
    >>> true = control.ss([[0, 1], [-1e8, -2e2]], [[0], [1e8]], [[1, 0]], [[0]])
    >>> w = np.linspace(1e3, 2e4, 400)
    >>> frd = control.frd(true(1j * w), w)
    >>> start = control.ss(true.A, true.B * 1.3, true.C, true.D)
    >>> res = refine_pointwise(start, frd)
    >>> bool(res.cost[-1] < 1e-12 * res.cost[0])
    True
    """
    check_statespace(sys, "sys")
    omega, frf = _as_frf(data)
    discrete = is_discrete(sys)
    dt = check_sampled_data(sys, data, omega) if discrete else 0.0
    ny, nu = sys.noutputs, sys.ninputs
    if frf.shape[:2] != (ny, nu):
        raise ValueError(
            f"data: FRF has {frf.shape[0]} outputs x {frf.shape[1]} inputs, sys has {ny} x {nu}"
        )
    w = _pointwise_weight(weight, omega, frf)
    max_iter, tol = _check_tol_iter(max_iter, tol)
    a, b, c, dmat = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    free_b, free_c = _free_masks(fixed, b, c)
    n = a.shape[0]

    # balanced coordinates: diagonal similarity, keeps structural zeros
    dsc = balance_states(a / time_scale(a))
    ab = a / dsc[:, None] * dsc[None, :]
    bb = b / dsc[:, None]
    cb = c * dsc[None, :]

    # trapezoidal weights, eq. 12: 2 α_i² = ω_{i+1} - ω_{i-1} (one-sided at ends)
    dw = np.empty_like(omega)
    dw[0] = omega[1] - omega[0]
    dw[-1] = omega[-1] - omega[-2]
    dw[1:-1] = omega[2:] - omega[:-2]
    alpha = np.sqrt(dw / 2.0)
    wa = w * alpha[None, None, :]  # (ny, nu, L): α_i W_lk(jω_i)
    target = wa * (frf - dmat[:, :, None])  # ψ of eq. 18 with the fixed D removed
    # resolvent for every frequency at once: R_i = (x_i I - A)^-1, (L, n, n),
    # x_i = jω_i (continuous) or e^{jω_i dt} (discrete)
    x_pts = np.exp(1j * omega * dt) if discrete else 1j * omega
    res = np.linalg.inv(x_pts[:, None, None] * np.eye(n)[None] - ab[None])

    def cost_of(bb_, cb_):
        g = np.einsum("lx,ixy,yk->lki", cb_, res, bb_)
        return float(np.sum(np.abs(wa * g - target) ** 2))

    history = [cost_of(bb, cb)]
    floor = 1e-26 * float(np.sum(np.abs(target) ** 2))
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - ``it`` is reported
        # B step (eqs. 17-21): Φ_k rows (l, i) = α_i W_lk c_l R_i, unknown b_k
        x = np.einsum("lx,ixy->liy", cb, res)  # (ny, L, n): c_l R_i
        for k in range(nu):
            phi = (wa[:, k, :, None] * x).reshape(ny * omega.size, n)
            psi = target[:, k, :].reshape(-1)
            fr = free_b[:, k]
            if fr.any():
                rhs = psi - phi[:, ~fr] @ bb[~fr, k]
                bb[fr, k] = _scaled_lstsq(phi[:, fr], rhs)
        # C step: the transposed problem, rows (k, i) = α_i W_lk (R_i b_k)ᵀ
        y = np.einsum("ixy,yk->kix", res, bb)  # (nu, L, n): (R_i b_k)ᵀ
        for l_ in range(ny):
            phi = (wa[l_, :, :, None] * y).reshape(nu * omega.size, n)
            psi = target[l_].reshape(-1)
            fr = free_c[l_]
            if fr.any():
                rhs = psi - phi[:, ~fr] @ cb[l_, ~fr]
                cb[l_, fr] = _scaled_lstsq(phi[:, fr], rhs)
        history.append(cost_of(bb, cb))
        # converged: relative change below tol, or an exact fit (rounding level)
        if abs(history[-2] - history[-1]) <= tol * history[-2] or history[-1] <= floor:
            converged = True
            break

    out = control.ss(
        a,
        bb * dsc[:, None],
        cb / dsc[None, :],
        dmat,
        sys.dt,
        inputs=list(sys.input_labels),
        outputs=list(sys.output_labels),
    )
    return RefinementResult(out, np.array(history), it, converged, omega, frf, w)


# ------------------------------------------------------------------- H2


def check_sampled_data(sys: control.StateSpace, data, omega: np.ndarray) -> float:
    """Check FRF data against a discrete model; return its sample time.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete-time model (``dt`` > 0, or True for an unspecified sample time 1).
    data : object
        The data object; if it has a ``.measurement`` with a ``sample_time``
        (an :class:`~ctrl_uncertain.data.frf.FRFBatch`) it must equal ``sys.dt``.
    omega : ndarray, shape (L,)
        The data's frequencies, rad/s.

    Returns
    -------
    float
        The sample time (1.0 when ``sys.dt`` is True).

    Raises
    ------
    ValueError
        If the data reach the Nyquist frequency π/dt or were measured with
        another sample time.
    """
    dt = 1.0 if sys.dt is True else float(sys.dt)
    mts = getattr(getattr(data, "measurement", None), "sample_time", None)
    if mts is not None and sys.dt is not True and not np.isclose(mts, dt, rtol=1e-12):
        raise ValueError(
            f"sys: dt = {dt:g} s differs from the data's measurement sample time {mts:g} s"
        )
    if omega[-1] >= np.pi / dt:
        raise ValueError(
            f"data.omega: reaches {omega[-1]:g} rad/s, not below the Nyquist frequency "
            f"{np.pi / dt:g} rad/s of sys (dt = {dt:g})"
        )
    return dt
