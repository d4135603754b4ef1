"""Model reduction by balanced truncation, and the canonical modal form (paper §IV).

Balanced truncation (square-root method, SLICOT ``AB09AD`` through slycot) is
applied to the stable part only: the marginal/unstable part (the rigid-body
double pole at 0 of a VCM response ``b0/s²``) is split off first and put back
unchanged, so the reduced model keeps it exactly. :func:`modal_form` brings
any realization to the canonical modal realization of DESIGN.md, in which the
entries of (A, B, C, D) are comparable across plants.

Discrete-time models (``dt`` set, e.g. the ZOH image of an identified model)
are handled the same way: ``AB09AD`` with ``DICO='D'``, the marginal part being
the poles on (or outside) the unit circle — the rigid body's double pole at
z = 1 — and the discrete canonical modal form described in :func:`modal_form`.
"""

from __future__ import annotations

import warnings

import control
import numpy as np
import scipy.linalg as sla
import slycot

from .._validation import check_positive_int, check_statespace
from ..linalg import balance_states, is_discrete, time_scale
from .h2 import marginal_split

__all__ = [
    "balanced_truncation",
    "hankel_singular_values",
    "mapped_frequency",
    "modal_form",
    "modal_form_discrete",
]

#: relative distance (to ω0) under which two poles count as repeated
_REPEAT_RTOL = 1e-7

#: distance from z = 1 under which marginal poles count as the rigid-body / integrator pole
_UNIT_TOL = 1e-5


def _scaled_stable_part(sys: control.StateSpace):
    """Stable part, time-scaled (continuous only) and balanced: (Ã, B̃, C̃, ω0, split)."""
    discrete = is_discrete(sys)
    split = marginal_split(sys.A, discrete=discrete)
    _, stab = split.parts(sys)
    a, b, c = (np.asarray(m, dtype=float) for m in (stab.A, stab.B, stab.C))
    w0 = 1.0 if discrete else time_scale(a)
    d = balance_states(a / w0)
    # G̃(s) = G(ω0 s): Ã = A/ω0, B̃ = B/ω0, C̃ = C, then a diagonal similarity
    at = (a / w0) / d[:, None] * d[None, :]
    bt = (b / w0) / d[:, None]
    ct = c * d[None, :]
    return at, bt, ct, w0, split


def _ab09ad(at, bt, ct, nr, dico="C"):
    n, m, p = at.shape[0], bt.shape[1], ct.shape[0]
    # square-root balance & truncate, continuous ("C") or discrete ("D") time, no
    # extra equilibration (the input is already time-scaled and balanced)
    return slycot.ab09ad(dico, "B", "N", n, m, p, at, bt, ct, nr=nr)


def _dico(sys) -> str:
    return "D" if is_discrete(sys) else "C"


def hankel_singular_values(sys: control.StateSpace) -> np.ndarray:
    """Hankel singular values of the stable part of ``sys``.

    The marginal/unstable part (e.g. the rigid-body mode) has no finite Hankel
    singular values and is excluded. The values are invariant under the time
    scaling used internally (``P̃Q̃ = PQ``).

    Parameters
    ----------
    sys : control.StateSpace
        Continuous- or discrete-time system.

    Returns
    -------
    numpy.ndarray
        Hankel singular values of the stable part, in decreasing order.

    Raises
    ------
    ValueError
        If ``sys`` has non-finite entries.

    Examples
    --------
    >>> import control
    >>> hsv = hankel_singular_values(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))
    >>> round(float(hsv[0]), 12)
    0.5
    """
    check_statespace(sys, "sys")
    at, bt, ct, _, _ = _scaled_stable_part(sys)
    if at.shape[0] == 0:
        return np.zeros(0)
    return np.asarray(_ab09ad(at, bt, ct, at.shape[0], _dico(sys))[4], dtype=float)


def balanced_truncation(
    sys: control.StateSpace, order: int, *, modal: bool = True, return_hsv: bool = False
):
    """Balanced truncation of the stable part, marginal part kept (paper §IV, ref. [10]).

    Parameters
    ----------
    sys : control.StateSpace
        Continuous- or discrete-time model, e.g. the unfused modal model with
        redundant pairs of modes (discrete: ``AB09AD`` with ``DICO='D'``; the
        marginal part is the poles with ``|z| >= 1 − 1e-6``).
    order : int
        Total order of the reduced model, marginal states included.
    modal : bool, optional
        If True (default), return the result in canonical modal form
        (:func:`modal_form`), the parameterisation of the later stages.
    return_hsv : bool, optional
        Also return the Hankel singular values of the stable part.

    Returns
    -------
    control.StateSpace
        Reduced model, same ``dt``; D is that of ``sys``. With ``return_hsv=True``
        a tuple ``(reduced, hsv)``.

    Raises
    ------
    ValueError
        If ``order`` is not in ``1..sys.nstates``, the marginal part has more
        states than ``order``, ``sys`` has non-finite entries, or (``modal=True``)
        the reduced model has no canonical modal form (see :func:`modal_form`).

    Warns
    -----
    UserWarning
        If the stable part has fewer than ``order - n_marginal`` Hankel singular
        values above the numerical threshold; the minimal order is returned.

    Examples
    --------
    >>> import control
    >>> g = control.ss([[-1.0, 0], [0, -50.0]], [[1.0], [1e-3]], [[1.0, 1e-3]], [[0.0]])
    >>> balanced_truncation(g, 1).nstates
    1
    """
    check_statespace(sys, "sys")
    n = sys.nstates
    order = check_positive_int(order, "order")
    if order > n:
        raise ValueError(f"order: must be between 1 and sys.nstates = {n}, got {order}")
    at, bt, ct, w0, split = _scaled_stable_part(sys)
    m = split.n_marginal
    if m > order:
        raise ValueError(
            f"order: the marginal/unstable part of sys has {m} states, more than order = {order}"
        )
    marg, _ = split.parts(sys)
    nr_req = order - m
    if nr_req > 0:
        nr, ar, br, cr, hsv = _ab09ad(at, bt, ct, nr_req, _dico(sys))
        if nr < nr_req:
            warnings.warn(
                f"balanced_truncation: stable part has numerical order {nr} < {nr_req}; "
                f"returning order {nr + m}",
                stacklevel=2,
            )
        ar, br, cr = ar[:nr, :nr], br[:nr], cr[:, :nr]
    else:
        ar, br, cr = np.zeros((0, 0)), np.zeros((0, sys.ninputs)), np.zeros((sys.noutputs, 0))
        hsv = hankel_singular_values(sys) if return_hsv else None
    # undo the time scaling: Ĝ(s) = G̃_r(s/ω0) = C_r (sI - ω0 A_r)^-1 ω0 B_r
    a_red = sla.block_diag(marg.A, ar * w0)
    b_red = np.vstack([marg.B, br * w0])
    c_red = np.hstack([marg.C, cr])
    red = control.ss(a_red, b_red, c_red, sys.D, sys.dt)
    if modal:
        red = modal_form(red)
    if return_hsv:
        return red, np.asarray(hsv, dtype=float)
    return red


def _block_normalise(mk, bk, ck, label):
    """Canonical 2x2 block: z = O x with O = [r; r M], r = first nonzero row of C.

    The similarity freedom of a block is its commutant T = αI + βM; choosing
    z1 = r x, z2 = r M x (= ż1) fixes it so that C's row r becomes [1, 0] and
    O M O⁻¹ = [[0, 1], [-det M, tr M]] (Cayley-Hamilton): states (x, ẋ).
    """
    norms = np.linalg.norm(ck, axis=1)
    if not np.any(norms > 0):
        raise ValueError(f"sys: {label} is unobservable; the modal form is not unique")
    r = ck[int(np.argmax(norms > 1e-8 * norms.max()))]
    o = np.vstack([r, r @ mk])
    sv = np.linalg.svd(o / np.linalg.norm(o, axis=1, keepdims=True), compute_uv=False)
    if sv[-1] < 1e-10 * sv[0]:
        raise ValueError(
            f"sys: {label} is not observable in position from its first output row; "
            "the canonical modal form is undefined"
        )
    return o @ bk, np.linalg.solve(o.T, ck.T).T


def _to_block_coordinates(a, b, c, split, bases):
    """(A, B, C) in the coordinates of the sorted block bases (shared by both time bases).

    T = split.t @ [bases]; its inverse goes through the well-conditioned factors.
    """
    basis = np.hstack(bases)
    tt = split.t @ basis
    tinv = np.linalg.solve(basis, split.tinv)
    return tinv @ a @ tt, tinv @ b, c @ tt


def modal_form(sys: control.StateSpace) -> control.StateSpace:
    """Canonical modal realization of any realization (DESIGN.md, paper eqs. 1, 6).

    One 2x2 block ``[[0, 1], [-ωn², -2ζωn]]`` per complex pole pair (states
    (x, ẋ)), a rigid-body block ``[[0, 1], [0, 0]]`` for a double pole at 0,
    and 1x1 blocks for real poles; blocks sorted by ωn (rigid body first).
    Within each block, the similarity freedom (the commutant ``αI + βA_k``) is
    fixed by making the first nonzero row of the block's C equal to ``[1, 0]``
    (real poles: ``[1]``), so C picks position and B's second block row holds
    the modal constants (B's first row is nonzero only for a mode with a
    numerator zero). The realization is unique; D is unchanged.

    Discrete time (``sys.dt`` set): one 2x2 block per complex pole pair
    ``p, p̄`` of A (z-domain), ``[[0, 1], [-|p|², 2 Re p]]`` (states (x_k,
    x_{k+1}) of the mode's position), a rigid-body block ``[[0, 1], [-1, 2]]``
    for a double pole at z = 1, and 1x1 blocks ``[p]`` for real poles. Blocks
    are sorted by the mapped continuous frequency ``ωn = |ln p| / T`` (then
    ``ζ = −Re(ln p)/|ln p|``), and normalised exactly as in continuous time
    (the first nonzero row of the block's C is ``[1, 0]``). For a ZOH image
    (:func:`control.c2d` ``'zoh'``) of a continuous model in canonical form the
    blocks come in the same order as the continuous ones.

    Parameters
    ----------
    sys : control.StateSpace
        Continuous- or discrete-time system with distinct poles (apart from a
        rigid-body double pole at 0, or at z = 1 in discrete time).

    Returns
    -------
    control.StateSpace
        The same transfer function in canonical modal form, same ``dt``.

    Raises
    ------
    ValueError
        For repeated poles (other than a rigid-body pair), a marginal part
        other than one integrator or one rigid-body block, or a block that is
        unobservable in position (canonical form undefined).

    Examples
    --------
    >>> import control
    >>> g = control.tf([3e9], [1, 2e3, 1e10])
    >>> m = modal_form(control.ss(g))
    >>> import numpy as np
    >>> np.allclose(m.A, [[0, 1], [-1e10, -2e3]]), np.allclose(m.B.ravel(), [0, 3e9])
    (True, True)
    >>> m.C.ravel().tolist()
    [1.0, 0.0]
    """
    check_statespace(sys, "sys")
    if is_discrete(sys):
        return modal_form_discrete(sys)
    a, b, c = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C))
    n = a.shape[0]
    if n == 0:
        return control.ss(a, b, c, sys.D)
    w0 = time_scale(a)
    split = marginal_split(a)
    m = split.n_marginal
    blocks = []  # (wn, zeta, kind, basis columns in the split's coordinates)
    if m:
        am = split.tinv[:m] @ a @ split.t[:, :m]
        ev = np.linalg.eigvals(am)
        if m > 2 or np.max(np.abs(ev)) > 1e-6 * w0:
            raise ValueError(
                f"sys: marginal/unstable part with poles {np.round(ev, 6)}; modal_form "
                "supports one integrator or one rigid-body double pole at 0"
            )
        if m == 2 and np.linalg.norm(am) <= 1e-12 * w0:
            raise ValueError("sys: two separate integrators (repeated pole at 0, not rigid body)")
        blocks.append((0.0, 0.0, "rigid" if m == 2 else "integrator", np.eye(n)[:, :m]))
    ns = n - m
    if ns:
        a_s = split.tinv[m:] @ a @ split.t[:, m:]
        d = balance_states(a_s / w0)
        ev, vec = np.linalg.eig((a_s / w0) / d[:, None] * d[None, :])
        gaps = np.abs(ev[:, None] - ev[None, :]) + np.eye(ns)
        if np.min(gaps) < _REPEAT_RTOL:
            i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
            raise ValueError(
                f"sys: repeated poles {ev[i] * w0:.6g} and {ev[j] * w0:.6g}; "
                "the modal form is not unique (defective or repeated mode)"
            )
        lift = np.zeros((n, ns))
        lift[m:] = np.eye(ns)
        for k in np.flatnonzero(ev.imag >= 0):
            lam = ev[k] * w0
            v = d[:, None] * vec[:, k : k + 1]  # eigenvector of the unbalanced a_s
            if ev[k].imag > 0:
                basis = np.hstack([v.real, v.imag])
                wn = abs(lam)
                blocks.append((wn, -lam.real / wn, "pair", lift @ basis))
            else:
                blocks.append((abs(lam.real), 1.0, "real", lift @ v.real))
    blocks.sort(key=lambda blk: (blk[0], blk[1]))
    a_new, b_new, c_new = _to_block_coordinates(a, b, c, split, [blk[3] for blk in blocks])
    ao = np.zeros((n, n))
    bo, co = np.zeros_like(b), np.zeros_like(c)
    pos = 0
    for wn, zeta, kind, cols in blocks:
        k = cols.shape[1]
        sl = slice(pos, pos + k)
        mk, bk, ck = a_new[sl, sl], b_new[sl], c_new[:, sl]
        label = f"mode at wn = {wn:.6g} rad/s" if kind != "rigid" else "rigid-body mode"
        if k == 2:
            bo[sl], co[:, sl] = _block_normalise(mk, bk, ck, label)
            # the companion block from the (accurate, balanced) eigenvalues
            ao[sl, sl] = [[0.0, 1.0], [0.0 - wn**2, 0.0 - 2.0 * zeta * wn]]
        else:
            nz = np.flatnonzero(np.abs(ck[:, 0]) > 0)
            if nz.size == 0:
                raise ValueError(f"sys: {label} is unobservable; the modal form is not unique")
            scale = ck[nz[0], 0]
            bo[sl], co[:, sl] = bk * scale, ck / scale
            ao[sl, sl] = mk if kind == "integrator" else -wn
            if kind == "integrator":
                ao[sl, sl] = 0.0
        # exact structure: C picks position ([1, 0] on the normalising row)
        r = int(np.argmax(np.linalg.norm(ck, axis=1) > 1e-8 * np.linalg.norm(ck, axis=1).max()))
        co[r, sl] = [1.0, 0.0][:k]
        pos += k
    return control.ss(ao, bo, co, sys.D)


def mapped_frequency(p, dt) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ωn and ζ of z-domain poles, through ``s = ln(p) / T``.

    Parameters
    ----------
    p : array_like
        Discrete poles (nonzero).
    dt : float or True
        Sample time T (``True``: unspecified, taken as 1).

    Returns
    -------
    wn, zeta : ndarray
        ``ωn = |ln p| / T`` and ``ζ = −Re(ln p) / |ln p|`` (0 and 0 at p = 1).
    """
    t = 1.0 if dt is True else float(dt)
    lam = np.log(np.asarray(p, dtype=complex)) / t
    wn = np.abs(lam)
    zeta = np.where(wn > 0, -lam.real / np.where(wn > 0, wn, 1.0), 0.0)
    return wn, zeta


def modal_form_discrete(sys: control.StateSpace) -> control.StateSpace:
    """Canonical discrete modal realization (see the module docstring).

    Parameters
    ----------
    sys : control.StateSpace
        Discrete-time system with distinct poles, apart from a rigid-body
        double pole at z = 1.

    Returns
    -------
    control.StateSpace
        The same transfer function, same ``dt``, in canonical modal form.

    Raises
    ------
    ValueError
        For repeated poles (other than a rigid-body pair at z = 1), a marginal
        part other than one integrator or one rigid-body block at z = 1, a pole
        at z = 0 (no mapped frequency), or a block unobservable in position.
    """
    a, b, c = (np.asarray(x, dtype=float) for x in (sys.A, sys.B, sys.C))
    n = a.shape[0]
    if n == 0:
        return control.ss(a, b, c, sys.D, sys.dt)
    split = marginal_split(a, discrete=True)
    m = split.n_marginal
    blocks = []  # (wn, zeta, kind, pole, basis columns)
    if m:
        am = split.tinv[:m] @ a @ split.t[:, :m]
        ev = np.linalg.eigvals(am)
        if m > 2 or np.max(np.abs(ev - 1.0)) > _UNIT_TOL:
            raise ValueError(
                f"sys: marginal/unstable part with poles {np.round(ev, 8)}; modal_form "
                "supports one integrator or one rigid-body double pole at z = 1"
            )
        if m == 2 and np.linalg.norm(am - np.eye(2)) <= 1e-12:
            raise ValueError("sys: two separate integrators (repeated pole at z = 1, not rigid)")
        kind = "rigid" if m == 2 else "integrator"
        blocks.append((0.0, 0.0, kind, 1.0 + 0j, np.eye(n)[:, :m]))
    ns = n - m
    if ns:
        a_s = split.tinv[m:] @ a @ split.t[:, m:]
        d = balance_states(a_s)
        ev, vec = np.linalg.eig(a_s / d[:, None] * d[None, :])
        gaps = np.abs(ev[:, None] - ev[None, :]) + np.eye(ns)
        if np.min(gaps) < _REPEAT_RTOL:
            i, j = np.unravel_index(np.argmin(gaps), gaps.shape)
            raise ValueError(
                f"sys: repeated poles {ev[i]:.8g} and {ev[j]:.8g}; "
                "the modal form is not unique (defective or repeated mode)"
            )
        if np.min(np.abs(ev)) < 1e-300:
            raise ValueError("sys: pole at z = 0 (a pure delay state) has no mapped frequency")
        wn, zeta = mapped_frequency(ev, sys.dt)
        lift = np.zeros((n, ns))
        lift[m:] = np.eye(ns)
        for k in np.flatnonzero(ev.imag >= 0):
            v = d[:, None] * vec[:, k : k + 1]
            if ev[k].imag > 0:
                blocks.append((wn[k], zeta[k], "pair", ev[k], lift @ np.hstack([v.real, v.imag])))
            else:
                blocks.append((wn[k], zeta[k], "real", ev[k], lift @ v.real))
    blocks.sort(key=lambda blk: (blk[0], blk[1]))
    a_new, b_new, c_new = _to_block_coordinates(a, b, c, split, [blk[4] for blk in blocks])
    ao = np.zeros((n, n))
    bo, co = np.zeros_like(b), np.zeros_like(c)
    pos = 0
    for wn_k, _, kind, pole, cols in blocks:
        k = cols.shape[1]
        sl = slice(pos, pos + k)
        mk, bk, ck = a_new[sl, sl], b_new[sl], c_new[:, sl]
        label = "rigid-body mode" if kind == "rigid" else f"mode at mapped wn = {wn_k:.6g} rad/s"
        if k == 2:
            bo[sl], co[:, sl] = _block_normalise(mk, bk, ck, label)
            # companion block z² − 2 Re p z + |p|² from the (balanced) eigenvalues
            ao[sl, sl] = [[0.0, 1.0], [-(abs(pole) ** 2), 2.0 * pole.real]]
            if kind == "rigid":
                ao[sl, sl] = [[0.0, 1.0], [-1.0, 2.0]]
        else:
            nz = np.flatnonzero(np.abs(ck[:, 0]) > 0)
            if nz.size == 0:
                raise ValueError(f"sys: {label} is unobservable; the modal form is not unique")
            scale = ck[nz[0], 0]
            bo[sl], co[:, sl] = bk * scale, ck / scale
            ao[sl, sl] = 1.0 if kind == "integrator" else pole.real
        norms = np.linalg.norm(ck, axis=1)
        r = int(np.argmax(norms > 1e-8 * norms.max()))
        co[r, sl] = [1.0, 0.0][:k]
        pos += k
    return control.ss(ao, bo, co, sys.D, sys.dt)
