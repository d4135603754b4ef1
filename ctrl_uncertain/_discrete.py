"""Discrete-time helpers: canonical modal form in the z-domain.

Used by :func:`ctrl_uncertain.reduce.modal_form` for systems with ``dt`` set.
The canonical form mirrors the continuous one of DESIGN.md: one 2x2 companion
block per complex pole pair ``p, p̄``,

    A_k = [[0, 1], [−|p|², 2 Re p]]      (Cayley–Hamilton: z² − 2 Re p z + |p|²),

whose states are the mode's position at samples k and k+1, with the first
nonzero row of the block's C equal to ``[1, 0]``; ``[[0, 1], [−1, 2]]`` for the
ZOH image of a rigid body (double pole at z = 1), 1x1 blocks for real poles.
Blocks are sorted by the mapped continuous frequency ``ωn = |ln p| / T``.
"""

from __future__ import annotations

import control
import numpy as np

from .h2 import balance_states, marginal_split
from .reduce import _REPEAT_RTOL, _block_normalise, _to_block_coordinates

__all__ = ["check_sampled_data", "modal_form_discrete", "mapped_frequency"]

#: distance from z = 1 under which marginal poles count as the rigid-body / integrator pole
_UNIT_TOL = 1e-5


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


def check_sampled_data(sys: control.StateSpace, data, omega: np.ndarray) -> float:
    """Check FRF data against a discrete model; return its sample time.

    Parameters
    ----------
    sys : control.StateSpace
        Discrete-time model (``dt`` > 0, or True for an unspecified sample time 1).
    data : object
        The data object; if it has a ``.measurement`` with a ``sample_time``
        (an :class:`~ctrl_uncertain.frf.FRFBatch`) it must equal ``sys.dt``.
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
