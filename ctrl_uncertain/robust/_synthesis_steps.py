"""Helpers of :func:`~ctrl_uncertain.robust.robust_h2syn`: the nominal controller of the
scaled plant, the reduced-order start, the stall warning, the final data-margin check,
the stable box size of a stage and the memo of exact scenarios."""

from __future__ import annotations

import warnings

import control
import numpy as np

from ..reduction.truncation import balanced_truncation
from ..uncertainty.uss import UncertainStateSpace
from ._scaling import _PlantScaling
from ._stabilise import stabilise_box
from .closedloop import _is_discrete
from .discrete import nominal_dh2syn
from .frf_checks import frf_loop_checks
from .frf_margins import FRFMargins

__all__: list[str] = []


def _reduced_start(K0, order: int, feedthrough: bool):
    """Balanced truncation of the nominal controller to ``order`` states.

    :func:`~ctrl_uncertain.reduction.balanced_truncation` in the controller's own time
    base (SLICOT ``AB09AD``, ``DICO='D'`` for a discrete controller: discrete gramians),
    its marginal/unstable part kept (it need not stabilise the nominal plant: the
    caller checks).  ``control.balred`` is always continuous
    (``DICO='C'``): on a discrete controller it counts every pole with Re z > 0 as
    unstable and cannot reduce below their number.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # reported below, once
            Kr = balanced_truncation(K0, order, modal=False)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        raise ValueError(
            f"order: balanced truncation of the nominal controller failed ({exc})"
        ) from exc
    if Kr.nstates < order:
        warnings.warn(
            f"robust_h2syn: the nominal controller has numerical order {Kr.nstates} < "
            f"order = {order}; designing at order {Kr.nstates}",
            stacklevel=3,
        )
    Dkeep = np.asarray(Kr.D) if feedthrough else np.zeros_like(np.asarray(Kr.D))
    # it may not stabilise the nominal plant: robust_h2syn then stabilises it first
    return control.ss(Kr.A, Kr.B, Kr.C, Dkeep, K0.dt)


def _warn_stalled(history: dict, alpha: float, n_bad: int) -> None:
    """Warn that the continuation ended before a robustly stable design of the full box."""
    n_it = len(history["cost"])
    its = f"{n_it} BFGS iterations" if n_it else "no BFGS step accepted"
    if alpha < 1.0:
        what = (
            f"the box reached size {alpha:.3g} < 1 (stages {np.round(history['stage_alpha'], 3)})"
        )
    else:
        what = f"a fresh sample of the full box still has {n_bad} unstable points"
    warnings.warn(
        f"robust_h2syn: the stages stalled ({its}): {what}; K is not shown robustly "
        "stable on the full box (see result.analysis; try more max_stages or max_iter, a "
        "smaller box, or check the plant's scaling and fixed modes near the stability "
        "boundary)",
        stacklevel=3,
    )


def _data_checks(margins: FRFMargins, K):
    """:func:`frf_loop_checks` of ``K`` (u = +K y) on the margins' FRFs and thresholds."""
    return frf_loop_checks(margins.batch, K, thresholds=margins.thresholds, warn=False)


def _check_margins(margins: FRFMargins, K, history: dict) -> None:
    """The final controller's data checks into ``history``; warn when they miss."""
    chk = _data_checks(margins, K)
    keys = ("all_stable", "n_unstable", "gain_margin_db", "phase_margin_deg", "max_sensitivity_db")
    history["frf_worst"] = {key: chk.worst[key] for key in keys}
    if np.any(chk.fragile):
        w, t = chk.worst, margins.thresholds
        warnings.warn(
            f"robust_h2syn: the design misses the data margins on "
            f"{int(np.sum(chk.fragile))} of {chk.fragile.size} FRFs (unstable on "
            f"{w['n_unstable']}, GM {w['gain_margin_db']:.2f} dB, PM "
            f"{w['phase_margin_deg']:.1f}°, max|S| {w['max_sensitivity_db']:.2f} dB; limits "
            f"{t.gain_db} dB, {t.phase_deg}°, {t.sensitivity_db} dB): raise margins.weight",
            stacklevel=3,
        )


def _check_plants(plants, shape: tuple[int, int]) -> np.ndarray | None:
    """The ``plants`` argument as an array ``(N, *shape)`` of finite matrices, or None."""
    if plants is None:
        return None
    arr = np.asarray(plants, dtype=float)
    if arr.ndim != 3 or arr.shape[1:] != tuple(shape) or arr.shape[0] == 0:
        raise ValueError(
            f"plants: expected an array of shape (N, {shape[0]}, {shape[1]}), got "
            f"{np.shape(plants)}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError("plants: contains NaN or inf")
    return arr


def _too_slow(stage_alpha: list, alpha: float, max_stages: int) -> bool:
    """Would the box, growing as from the last stage to this one, miss the full box?

    ``alpha`` is this stage's box size; repeating the growth factor
    ``alpha / stage_alpha[-1]`` at each of the stages after this one must reach 1.
    """
    if not stage_alpha:
        return False
    growth = alpha / stage_alpha[-1]
    left = max_stages - len(stage_alpha) - 1
    return growth <= 1.0 or alpha * growth**left < 1.0


#: largest added sensor noise of the detuned start, relative to the plant's own (RMS)
_DETUNE_MAX = 2.0**12


def _with_sensor_noise(nom, nmeas: int, ncon: int, gain: float):
    """``nom`` with an extra white sensor noise, ``gain`` times the RMS of its own.

    One exogenous input per measurement, inserted before the controls, entering
    ``y_i`` only (``B₁``, ``D₁₁`` zero there): ``D₂₁ → [D₂₁, gain·diag(‖D₂₁,i‖)]``.
    """
    A, B, C, D = (np.asarray(m, float) for m in (nom.A, nom.B, nom.C, nom.D))
    ny, nu = D.shape
    nw = nu - ncon
    level = gain * np.linalg.norm(D[ny - nmeas :, :nw], axis=1)
    Dw = np.zeros((ny, nmeas))
    Dw[ny - nmeas :] = np.diag(level)
    Bn = np.hstack([B[:, :nw], np.zeros((A.shape[0], nmeas)), B[:, nw:]])
    Dn = np.hstack([D[:, :nw], Dw, D[:, nw:]])
    return control.ss(A, Bn, C, Dn, nom.dt)


def _detuned_start(nom, nmeas: int, ncon: int, feedthrough: bool, margins, prepare, K):
    """The nominal H2 controller of the least added sensor noise that keeps the margins.

    The H2 optimum of the nominal plant ignores the data margins (eq. M1); when it
    misses them on the measured FRFs (a fan or windage peak near the crossover asks for
    a loop that passes close to −1), the design would start deep inside the excluded
    disks, where the exterior penalty (eq. M2) dominates the cost and the optimisation
    stalls.  A larger sensor noise lowers the H2 controller's bandwidth and loop gain
    smoothly (the classical LQG detuning); the added noise's RMS ``g`` times the plant's
    own is doubled from 1/4 until the controller, after ``prepare`` (the reduction to
    the design's order), meets the thresholds on every FRF, then bisected three times
    in ``log g`` (to 9 %): the start nearest the H2 optimum inside the constraint.

    Returns ``(K, 0.0)`` when the given start ``K`` meets them, else the detuned
    ``(K_g, g)``, or ``(K, 0.0)`` when no ``g ≤ 2¹²`` meets them.
    """

    def fragile(K):
        return bool(np.any(_data_checks(margins, K).fragile))

    if not fragile(K):
        return K, 0.0

    def meets(gain):
        Pn = _with_sensor_noise(nom, nmeas, ncon, gain)
        joint = _PlantScaling.of_plant(UncertainStateSpace(Pn, []), nmeas, ncon)
        try:
            with warnings.catch_warnings():  # the reduction's order warning: said once
                warnings.simplefilter("ignore", UserWarning)
                Kg = prepare(_nominal_scaled(Pn, nmeas, ncon, feedthrough, joint))
        except ValueError:  # no stabilising solution (or reduction): not a start
            return None
        return None if fragile(Kg) else Kg

    lo, hi, K_hi = 0.0, 0.25, None
    while hi <= _DETUNE_MAX:
        K_hi = meets(hi)
        if K_hi is not None:
            break
        lo, hi = hi, 2.0 * hi
    if K_hi is None:
        return K, 0.0
    for _ in range(3 if lo > 0 else 0):
        mid = np.sqrt(lo * hi)
        K_mid = meets(mid)
        if K_mid is None:
            lo = mid
        else:
            hi, K_hi = mid, K_mid
    return K_hi, float(hi)


def _nominal_scaled(nom, nmeas: int, ncon: int, feedthrough: bool, sc: _PlantScaling):
    """The nominal H2 controller computed on the plant scaled by ``sc``."""
    n = nom.nstates
    S = sc.plant(np.block([[nom.A, nom.B], [nom.C, nom.D]]), n)
    Ps = control.ss(S[:n, :n], S[:n, n:], S[n:, :n], S[n:, n:], nom.dt)
    if _is_discrete(nom.dt):
        Ks = nominal_dh2syn(UncertainStateSpace(Ps, []), nmeas, ncon, feedthrough)
        return sc.controller_back(*(np.asarray(m) for m in (Ks.A, Ks.B, Ks.C, Ks.D)), nom.dt)
    try:
        Ks = control.h2syn(Ps, nmeas, ncon)
    except (ValueError, ArithmeticError) as exc:
        raise ValueError(f"P: control.h2syn failed on the scaled nominal plant ({exc})") from exc
    if np.any(np.asarray(Ks.D) != 0):
        warnings.warn("nominal_h2syn: h2syn returned D_K != 0; it is dropped", stacklevel=3)
    K = sc.controller_back(np.asarray(Ks.A), np.asarray(Ks.B), np.asarray(Ks.C))
    poles = nom.lft(K).poles()
    if poles.size and np.max(poles.real) >= 0:
        raise ValueError(
            "P: the nominal H2 controller does not stabilise the plant (check "
            "stabilisability/detectability and the rank conditions of control.h2syn)"
        )
    return K


def _margin_and_degree(a0: float) -> tuple[float, float]:
    """Stability margin and degree from a start's abscissa ``a0`` (scaled units).

    The margin is 1e-6 (1e-6 ω₀ rad/s; discrete: ln ρ < −1e-6) but never more than half
    the start's own: modes no controller moves (a narrowband RRO filter at
    ρ = 1 − 1e-10) would otherwise fail it at any box size.  The degree that
    :func:`~ctrl_uncertain.robust._stabilise.stabilise_box` aims at is half the start's
    (at least the margin).
    """
    margin = min(1e-6, -0.5 * a0) if a0 < 0 else 1e-6
    return margin, max(margin, -0.5 * a0)


def _stabilised_start(
    scen_for, abscissa, full, start, pack, unpack, k, order, feedthrough, discrete, max_iter
):
    """A truncated nominal controller made to stabilise the nominal plant.

    Balanced truncation keeps the controller's dominant input–output behaviour but not
    the loop's stability (its error bound is open-loop).  As HIFOO's first phase, the
    closed-loop eigenvalues of the nominal plant are moved inside half the stability
    degree of the full-order nominal design (``full``, scaled matrices) by
    :func:`~ctrl_uncertain.robust._stabilise.stabilise_box` on the one scenario δ = 0.
    """
    nominal = np.zeros((1, k))
    Dk_full = full[3] if feedthrough else None
    margin, degree = _margin_and_degree(float(abscissa(scen_for(nominal), *full[:3], Dk_full)[0]))
    th = stabilise_box(
        scen_for, nominal, nominal, pack(*start), pack, unpack, start[0].shape[0], degree,
        margin, abscissa, discrete, max_iter,
    )  # fmt: skip
    if th is None:
        raise ValueError(
            f"order: the order-{order} truncation of the nominal controller does not "
            "stabilise the nominal plant, and minimising its closed-loop spectral "
            "abscissa did not either; use a larger order"
        )
    return unpack(th, start[0].shape[0])


class _BoxLimit:
    """The largest box size ``α ≤ 1`` whose sample the controller stabilises (margin).

    ``scen_for(deltas, alpha=None)`` gives the scenarios (``alpha``: the given plants
    too, on their path), ``abscissa(scen, A_K, B_K, C_K, D_K)`` their closed loops'
    abscissae; ``given``: whether plants were given.  Called as
    ``alpha_max(deltas, A_K, B_K, C_K, D_K)``.
    """

    def __init__(self, scen_for, abscissa, given: bool, margin: float):
        self.scen_for, self.abscissa, self.given, self.margin = scen_for, abscissa, given, margin

    def all_stable(self, deltas, alpha, K, first) -> tuple[bool, np.ndarray]:
        """Whether every scenario of ``alpha * deltas`` (and the given plants) is stable.

        The given plants and the scenarios ``first`` (the last ones found unstable) are
        checked before the rest, which is needed only when they are all stable: the same
        answer as checking all at once, for a fraction of the eigenvalues.  Returns the
        answer and the scenarios found unstable (``first`` when all are stable).
        """
        if self.given:
            a = self.abscissa(self.scen_for(deltas[:0], alpha), *K)
            if not np.all(a < -self.margin):
                return False, first
        rest = np.setdiff1d(np.arange(deltas.shape[0]), first)
        for idx in (first, rest):
            if idx.size:
                a = self.abscissa(self.scen_for(alpha * deltas[idx]), *K)
                if not np.all(a < -self.margin):
                    return False, idx[a >= -self.margin]
        return True, first

    def __call__(self, deltas, Ak, Bk, Ck, Dk) -> float:
        K = (Ak, Bk, Ck, Dk)
        ok, bad = self.all_stable(deltas, 1.0, K, np.zeros(0, dtype=int))
        if ok:
            return 1.0
        # to 2 % of the limit (the step backs off 5 % from it), at most 12 halvings
        lo, hi = 0.0, 1.0
        for _ in range(12):
            if hi - lo <= 0.02 * hi:
                break
            mid = 0.5 * (lo + hi)
            ok, bad = self.all_stable(deltas, mid, K, bad)
            lo, hi = (mid, hi) if ok else (lo, mid)
        return lo


class _ScenarioMemo:
    """``scenarios(deltas)`` computed once per δ.

    The stages ask for the same δ many times: the vertices and the kept worst points at
    every stage, a stage's sample in its stability test and (at α = 1) in its costs, the
    first phase's points, and the two final analyses (the robust and the nominal
    controller on the same samples).  For sampled problems each is an exact
    discretisation (matrix exponentials), so each distinct row of ``deltas`` is computed
    once; a callable that gives each δ's matrices independently of the others (as every
    plant model does) gives the same values.  At most ``max_bytes`` of matrices are
    held, the oldest dropped first.
    """

    def __init__(self, scenarios, shape: tuple[int, int], max_bytes: float = 2e8):
        self.scenarios, self.shape = scenarios, shape
        self.max_size = max(1, int(max_bytes // (8 * shape[0] * shape[1])))
        self.held: dict[bytes, np.ndarray] = {}  # insertion order: oldest first

    def __call__(self, deltas) -> np.ndarray:
        d = np.ascontiguousarray(deltas, dtype=float)
        if d.ndim != 2:  # not a batch of δ: the callable's own answer (or error)
            return self.scenarios(deltas)
        keys = [row.tobytes() for row in d]
        new: dict[bytes, int] = {}  # δ not held yet -> its first row
        for i, key in enumerate(keys):
            if key not in self.held:
                new.setdefault(key, i)
        if new:
            S = np.asarray(self.scenarios(d[list(new.values())]), dtype=float)
            if S.shape != (len(new), *self.shape):
                raise ValueError(
                    f"scenarios: returned shape {S.shape}, expected {(len(new), *self.shape)}"
                )
            self.held.update(zip(new, S, strict=True))
        out = np.empty((len(keys), *self.shape))
        for i, key in enumerate(keys):
            out[i] = self.held[key]
        for old in list(self.held)[: max(0, len(self.held) - self.max_size)]:
            del self.held[old]
        return out
