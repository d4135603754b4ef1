"""Interconnections of an affine uncertain model with certain LTI systems.

An :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace` is affine in δ,
``[A B; C D](δ) = S₀ + Σ δ_i S_i``. Every product of system matrices below is
checked to stay affine (:mod:`.affine`: exactly when the symmetric quadratic
coefficients ``X_i M Y_j + X_j M Y_i`` vanish); a non-affine result raises
:class:`ValueError` naming the product. What this means for the usual
interconnections:

* **series / parallel** of an uncertain model with a *certain* system: every
  product has one certain factor, so the result is always affine.  The state
  matrix is block-triangular (series) or block-diagonal (parallel) and the
  uncertain blocks are untouched.  Two uncertain models are accepted when the
  quadratic terms vanish (parameters are matched by name).
* **lower LFT** ``F_l(P(δ), K)`` (and :func:`feedback`, which is an LFT): with
  ``ẋ_K = A_K x_K + B_K y``, ``u = C_K x_K + D_K y`` and the loop matrix
  ``R = (I − D₂₂ D_K)⁻¹``, ``R̃ = I + D_K R D₂₂``::

      A_cl = [[A + B₂ R̃ D_K C₂,  B₂ R̃ C_K],
              [B_K R C₂,         A_K + B_K R D₂₂ C_K]]
      B_cl = [[B₁ + B₂ R̃ D_K D₂₁], [B_K R D₂₁]]
      C_cl = [C₁ + D₁₂ R̃ D_K C₂,  D₁₂ R̃ C_K]
      D_cl = D₁₁ + D₁₂ R̃ D_K D₂₁

  (Zhou, Doyle & Glover, *Robust and Optimal Control*, 1996, §10.1).
  - ``R`` must not depend on δ (``D₂₂(δ) D_K`` constant), otherwise the inverse
    is rational in δ: refused.
  - With a **strictly proper controller** (``D_K = 0``, e.g. every H2-optimal
    controller of a plant with ``D₁₁ = 0``) ``R = R̃ = I`` and every product has
    exactly one plant factor (``B₂ C_K``, ``B_K C₂``, ``B_K D₂₂ C_K``, ``B_K D₂₁``,
    ``D₁₂ C_K``): the closed loop is affine **whatever** depends on δ, even ``D``.
  - With ``D_K ≠ 0`` the terms ``B₂ D_K C₂``, ``B₂ D_K D₂₁``, ``D₁₂ D_K C₂`` and
    ``D₁₂ D_K D₂₁`` are bilinear; they stay affine when, in each, at most one
    factor is uncertain.  For the modal HDD model ``B`` holds the modal constants
    and ``C = [1, 0]`` per block is certain, so ``B₂ D_K C₂`` is affine; an
    uncertain feedthrough ``D`` makes ``D₁₂ D_K D₂₁``-type terms quadratic.

The functions accept ``UncertainStateSpace``, ``control.StateSpace`` or
``control.TransferFunction`` operands (certain systems are converted with
:func:`control.ss`) and return an ``UncertainStateSpace`` built with
``UncertainStateSpace(nominal, basis, names)``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ._registry import is_uncertain
from .affine import (
    AffineMatrix,
    AffineSystem,
    affine_block,
    affine_eye,
    affine_zeros,
    as_operand,
    check_dt,
    finish,
    lift,
    names_union,
    ranges_union,
    result_class,
)

if TYPE_CHECKING:  # annotations only: uss.py imports this module for its operators
    from .uss import UncertainStateSpace

__all__ = ["append", "feedback", "lft", "parallel", "select", "series"]


def series(sys1, sys2) -> UncertainStateSpace:
    """Series connection ``sys2 · sys1`` (the output of ``sys1`` drives ``sys2``).

    With states ``(x₁, x₂)``::

        A = [[A₁, 0], [B₂ C₁, A₂]]   B = [[B₁], [B₂ D₁]]
        C = [D₂ C₁, C₂]              D = D₂ D₁

    (the argument order of :func:`control.series`).  Affine whenever one
    operand is certain; two uncertain operands are accepted when the products
    ``B₂C₁``, ``B₂D₁``, ``D₂C₁``, ``D₂D₁`` stay affine.

    Parameters
    ----------
    sys1 : UncertainStateSpace, control.StateSpace or control.TransferFunction
        First system.
    sys2 : UncertainStateSpace, control.StateSpace or control.TransferFunction
        Second system; ``sys2.ninputs == sys1.noutputs``.

    Returns
    -------
    UncertainStateSpace
        The connection, parameters the union (by name) of the operands'.

    Raises
    ------
    ValueError
        If the sizes or time bases do not match, an operand has an unsupported
        type, or the result is not affine in δ.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> g = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.5, 0.0])])
    >>> w = control.ss(-10.0, 10.0, 1.0, 0.0)
    >>> series(g, w).nominal.nstates
    2
    """
    op1, op2 = as_operand(sys1, "sys1"), as_operand(sys2, "sys2")
    names = names_union(op1, op2)
    a, b = lift(op1, names), lift(op2, names)
    check_dt(a, b, "sys2")
    (n1, p1, _), (n2, _, m2) = a.dims, b.dims
    if m2 != p1:
        raise ValueError(f"sys2: has {m2} inputs but sys1 has {p1} outputs")
    k = len(names)
    A = affine_block([[a.A, affine_zeros(n1, n2, k)], [b.B.mul(a.C, "series B2*C1"), b.A]])
    B = affine_block([[a.B], [b.B.mul(a.D, "series B2*D1")]])
    C = affine_block([[b.D.mul(a.C, "series D2*C1"), b.C]])
    D = b.D.mul(a.D, "series D2*D1")
    return finish(
        AffineSystem(A, B, C, D, a.inputs, b.outputs, a.dt),
        names,
        result_class(op1, op2),
        ranges_union(op1, op2),
    )


def parallel(sys1, sys2, sign: float = 1.0) -> UncertainStateSpace:
    """Parallel connection ``sys1 + sign · sys2`` (common inputs, summed outputs).

    ``A = diag(A₁, A₂)``, ``B = [B₁; B₂]``, ``C = [C₁, sign C₂]``,
    ``D = D₁ + sign D₂``: always affine.

    Parameters
    ----------
    sys1 : UncertainStateSpace, control.StateSpace or control.TransferFunction
        First system.
    sys2 : UncertainStateSpace, control.StateSpace or control.TransferFunction
        Second system, same numbers of inputs and outputs.
    sign : float, optional
        +1 (sum) or −1 (difference).

    Returns
    -------
    UncertainStateSpace
        The connection.

    Raises
    ------
    ValueError
        If the sizes or time bases differ, ``sign`` is not ±1, or an operand has
        an unsupported type.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> g = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.5, 0.0])])
    >>> parallel(g, control.ss([], [], [], [[2.0]])).nominal.D.tolist()
    [[2.0]]
    """
    if sign not in (1, -1):
        raise ValueError(f"sign: must be +1 or -1, got {sign}")
    op1, op2 = as_operand(sys1, "sys1"), as_operand(sys2, "sys2")
    names = names_union(op1, op2)
    a, b = lift(op1, names), lift(op2, names)
    check_dt(a, b, "sys2")
    (n1, p1, m1), (n2, p2, m2) = a.dims, b.dims
    if (p1, m1) != (p2, m2):
        raise ValueError(f"sys2: (outputs, inputs) = {(p2, m2)} differ from sys1's {(p1, m1)}")
    k = len(names)
    A = affine_block([[a.A, affine_zeros(n1, n2, k)], [affine_zeros(n2, n1, k), b.A]])
    B = affine_block([[a.B], [b.B]])
    C = affine_block([[a.C, b.C.scale(sign)]])
    D = a.D + b.D.scale(sign)
    return finish(
        AffineSystem(A, B, C, D, a.inputs, a.outputs, a.dt),
        names,
        result_class(op1, op2),
        ranges_union(op1, op2),
    )


def append(*systems) -> UncertainStateSpace:
    """Block-diagonal stacking (inputs and outputs side by side), like :func:`control.append`.

    Parameters
    ----------
    *systems : UncertainStateSpace, control.StateSpace or control.TransferFunction
        Systems to stack (at least one).

    Returns
    -------
    UncertainStateSpace
        ``diag(sys₁, sys₂, …)``: always affine.

    Raises
    ------
    ValueError
        If no system is given, the time bases differ, or an operand has an
        unsupported type.

    Examples
    --------
    >>> import control
    >>> append(control.ss(-1.0, 1.0, 1.0, 0.0), control.ss(-2.0, 1.0, 1.0, 0.0)).shape
    (2, 2, 2)
    """
    if not systems:
        raise ValueError("systems: give at least one system")
    ops = [as_operand(s, f"systems[{i}]") for i, s in enumerate(systems)]
    names = names_union(*ops)
    lifted = [lift(op, names) for op in ops]
    k = len(names)
    for s in lifted[1:]:
        check_dt(lifted[0], s, "systems")

    def diag(mats: list[AffineMatrix]) -> AffineMatrix:
        rows = []
        for i, mi in enumerate(mats):
            rows.append(
                [
                    mi if j == i else affine_zeros(mi.shape[0], mj.shape[1], k)
                    for j, mj in enumerate(mats)
                ]
            )
        return affine_block(rows)

    A = diag([s.A for s in lifted])
    B = diag([s.B for s in lifted])
    C = diag([s.C for s in lifted])
    D = diag([s.D for s in lifted])
    inputs = [lab for s in lifted for lab in s.inputs]
    outputs = [lab for s in lifted for lab in s.outputs]
    return finish(
        AffineSystem(A, B, C, D, inputs, outputs, lifted[0].dt),
        names,
        result_class(*ops),
        ranges_union(*ops),
    )


def select(sys, inputs=None, outputs=None) -> UncertainStateSpace:
    """Subsystem from chosen inputs to chosen outputs (states kept): always affine.

    Parameters
    ----------
    sys : UncertainStateSpace or control.StateSpace
        The system.
    inputs : sequence of int or str, optional
        Input indices or labels to keep (default all), in the order given.
    outputs : sequence of int or str, optional
        Output indices or labels to keep (default all).

    Returns
    -------
    UncertainStateSpace
        The subsystem.

    Raises
    ------
    ValueError
        If an index or label does not exist.

    Examples
    --------
    >>> import control
    >>> g = control.ss([[-1.0, 0], [0, -2.0]], np.eye(2), np.eye(2), np.zeros((2, 2)))
    >>> select(g, inputs=[1], outputs=[0]).shape
    (2, 1, 1)
    """
    op = as_operand(sys, "sys")
    names = names_union(op)
    s = lift(op, names)

    def idx(sel, labels, what):
        if sel is None:
            return list(range(len(labels)))
        out = []
        for item in sel:
            if isinstance(item, str):
                if item not in labels:
                    raise ValueError(f"{what}: no signal named {item!r} (have {labels})")
                out.append(labels.index(item))
            elif isinstance(item, (int, np.integer)) and 0 <= int(item) < len(labels):
                out.append(int(item))
            else:
                raise ValueError(f"{what}: invalid index {item!r} for {len(labels)} signals")
        return out

    ii, oo = idx(inputs, s.inputs, "inputs"), idx(outputs, s.outputs, "outputs")
    n = s.dims[0]
    allx = list(range(n))
    out = AffineSystem(
        s.A,
        s.B[allx, ii],
        s.C[oo, allx],
        s.D[oo, ii],
        [s.inputs[i] for i in ii],
        [s.outputs[o] for o in oo],
        s.dt,
    )
    return finish(out, names, result_class(op), ranges_union(op))


def lft(P, K, nmeas: int | None = None, ncon: int | None = None) -> UncertainStateSpace:
    """Lower LFT ``F_l(P(δ), K)``: close the last inputs/outputs of ``P`` with ``K``.

    ``P`` has inputs ``[w; u]`` (``ncon`` controls last) and outputs ``[z; y]``
    (``nmeas`` measurements last); ``u = K y``.  The closed-loop matrices are
    those of the module docstring; the result is affine when ``D₂₂(δ) D_K`` is
    constant and every product has at most one uncertain factor — always the
    case for a strictly proper certain controller.

    Parameters
    ----------
    P : UncertainStateSpace or control.StateSpace
        Generalised plant.
    K : UncertainStateSpace, control.StateSpace or control.TransferFunction
        Controller, ``nmeas`` inputs and ``ncon`` outputs.
    nmeas : int, optional
        Number of measurements; default ``K.ninputs``.
    ncon : int, optional
        Number of controls; default ``K.noutputs``.

    Returns
    -------
    UncertainStateSpace
        Closed loop from ``w`` to ``z``, states ``(x_P, x_K)``.

    Raises
    ------
    ValueError
        If the sizes do not match, the algebraic loop ``I − D₂₂ D_K`` is singular
        or depends on δ, or the closed loop is not affine in δ.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> g = control.ss(0.0, [[1.0, 1.0]], [[1.0], [1.0]], 0.0)     # w, u -> z, y
    >>> S1 = np.zeros((3, 3)); S1[0, 2] = 0.5                       # uncertain B2
    >>> P = UncertainStateSpace(g, [S1])
    >>> cl = lft(P, control.ss([], [], [], [[-2.0]]))
    >>> float(cl.nominal.A[0, 0]), float(cl([1.0]).A[0, 0])
    (-2.0, -3.0)
    """
    opP, opK = as_operand(P, "P"), as_operand(K, "K")
    names = names_union(opP, opK)
    p, c = lift(opP, names), lift(opK, names)
    check_dt(p, c, "K")
    n, ny_all, nu_all = p.dims
    nk, kout, kin = c.dims
    nmeas = kin if nmeas is None else int(nmeas)
    ncon = kout if ncon is None else int(ncon)
    if (kin, kout) != (nmeas, ncon):
        raise ValueError(
            f"K: has {kin} inputs and {kout} outputs, expected nmeas = {nmeas} inputs "
            f"and ncon = {ncon} outputs"
        )
    if not (0 < nmeas <= ny_all and 0 < ncon <= nu_all):
        raise ValueError(
            f"nmeas, ncon: ({nmeas}, {ncon}) invalid for P with {ny_all} outputs and "
            f"{nu_all} inputs"
        )
    k = len(names)
    nz, nw = ny_all - nmeas, nu_all - ncon
    X, W, U, Z, Y = slice(0, n), slice(0, nw), slice(nw, nu_all), slice(0, nz), slice(nz, ny_all)
    B1, B2 = p.B[X, W], p.B[X, U]
    C1, C2 = p.C[Z, X], p.C[Y, X]
    D11, D12, D21, D22 = p.D[Z, W], p.D[Z, U], p.D[Y, W], p.D[Y, U]
    Ak, Bk, Ck, Dk = c.A, c.B, c.C, c.D
    loop = D22.mul(Dk, "lft D22*DK")
    if not loop.is_const():
        raise ValueError(
            "K: D22(delta) * D_K depends on delta, so (I - D22 D_K)^-1 is not affine; "
            "use a strictly proper controller (D_K = 0)"
        )
    E = np.eye(nmeas) - loop.c[0]
    if np.linalg.cond(E) > 1e12:
        raise ValueError("K: the algebraic loop I - D22 D_K is singular (ill-posed feedback)")
    R = AffineMatrix.const(np.linalg.inv(E), k)
    Rt = affine_eye(ncon, k) + Dk.mul(R, "lft DK*R").mul(D22, "lft DK*R*D22")
    RtDk = Rt.mul(Dk, "lft Rt*DK")
    RtCk = Rt.mul(Ck, "lft Rt*CK")
    BkR = Bk.mul(R, "lft BK*R")
    A = affine_block(
        [
            [p.A + B2.mul(RtDk, "lft B2*DK").mul(C2, "lft B2*DK*C2"), B2.mul(RtCk, "lft B2*CK")],
            [BkR.mul(C2, "lft BK*C2"), Ak + BkR.mul(D22, "lft BK*D22").mul(Ck, "lft BK*D22*CK")],
        ]
    )
    B = affine_block(
        [
            [B1 + B2.mul(RtDk, "lft B2*DK").mul(D21, "lft B2*DK*D21")],
            [BkR.mul(D21, "lft BK*D21")],
        ]
    )
    C = affine_block(
        [[C1 + D12.mul(RtDk, "lft D12*DK").mul(C2, "lft D12*DK*C2"), D12.mul(RtCk, "lft D12*CK")]]
    )
    D = D11 + D12.mul(RtDk, "lft D12*DK").mul(D21, "lft D12*DK*D21")
    return finish(
        AffineSystem(A, B, C, D, p.inputs[:nw], p.outputs[:nz], p.dt),
        names,
        result_class(opP, opK),
        ranges_union(opP, opK),
    )


def feedback(sys1, sys2, sign: float = -1.0) -> UncertainStateSpace:
    """Feedback loop ``y = sys1 (r + sign · sys2 y)``, like :func:`control.feedback`.

    Built as the lower LFT of ``[[sys1, sign·sys1], [sys1, sign·sys1]]`` (one
    copy of the states of ``sys1``) with ``sys2``, so the affinity rules of
    :func:`lft` apply: affine for a strictly proper certain ``sys2``; with a
    feedthrough in ``sys2`` only if ``D₁(δ) D₂`` is constant and the products
    ``B₁ D₂ C₁``, ``B₁ D₂ D₁``, ``D₁ D₂ C₁`` stay affine.

    Parameters
    ----------
    sys1 : UncertainStateSpace, control.StateSpace or control.TransferFunction
        Forward system.
    sys2 : UncertainStateSpace, control.StateSpace or control.TransferFunction
        Feedback system, ``sys1.noutputs`` inputs and ``sys1.ninputs`` outputs.
    sign : float, optional
        −1 (negative feedback, default) or +1.

    Returns
    -------
    UncertainStateSpace
        Closed loop from ``r`` to ``y``.

    Raises
    ------
    ValueError
        If ``sign`` is not ±1, sizes mismatch, or the loop is not affine in δ.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> g = UncertainStateSpace(control.ss(0.0, 1.0, 1.0, 0.0), [[[0.0, 0.5], [0.0, 0.0]]])
    >>> cl = feedback(g, control.ss([], [], [], [[2.0]]))
    >>> float(cl.nominal.A[0, 0]), float(cl([1.0]).A[0, 0])
    (-2.0, -3.0)
    """
    if sign not in (1, -1):
        raise ValueError(f"sign: must be +1 or -1, got {sign}")
    op1, op2 = as_operand(sys1, "sys1"), as_operand(sys2, "sys2")
    names = names_union(op1, op2)
    g = lift(op1, names)
    n, ny, nu = g.dims
    k2_in = op2.shape[2] if is_uncertain(op2) else op2.ninputs
    k2_out = op2.shape[1] if is_uncertain(op2) else op2.noutputs
    if (k2_in, k2_out) != (ny, nu):
        raise ValueError(f"sys2: has {k2_in} inputs and {k2_out} outputs, expected {ny} and {nu}")
    aug = AffineSystem(
        g.A,
        affine_block([[g.B, g.B.scale(sign)]]),
        affine_block([[g.C], [g.C]]),
        affine_block([[g.D, g.D.scale(sign)], [g.D, g.D.scale(sign)]]),
        list(g.inputs) + [f"v[{i}]" for i in range(nu)],
        list(g.outputs) + [f"m[{i}]" for i in range(ny)],
        g.dt,
    )
    try:
        return lft(
            finish(aug, names, result_class(op1, op2), ranges_union(op1, op2)),
            op2,
            nmeas=ny,
            ncon=nu,
        )
    except ValueError as exc:  # name the argument of this function, not lft's
        msg = str(exc)
        raise ValueError("sys2:" + msg[2:] if msg.startswith("K:") else msg) from exc
