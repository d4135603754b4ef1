"""Model-free closed-loop checks of a controller on every measured FRF (issue 15, item 3).

For a dual-stage controller ``K = [K_vcm; K_pzt]`` (one input, the PES) and every plant
of an :class:`~ctrl_uncertain.FRFBatch` (outputs: position; inputs: VCM and PZT), the
loop is formed from the data alone — no identified model:

    L = −sign (F_vcm K_vcm + F_pzt K_pzt),   S = 1/(1 + L),   T = 1 − S        (eq. N1)

with ``sign = +1`` for the package's ``u = +K y`` and ``−1`` for ``u = −K y``
(:mod:`ctrl_uncertain.robust.nyquist`).  The controller is evaluated at ``e^{jωT}``
(discrete, ``dt = T``; the data must then be sampled at ``T``, ``batch.measurement``)
or at ``jω`` (continuous controller, continuous data).  Per plant:

* Nyquist stability by the argument principle (eq. N2), the open-loop unstable poles
  counted (the controller's, plus ``plant_unstable``), the integrators at s = 0 / z = 1
  (the rigid body's double integrator, the controller's) handled by the indentation;
  below the band the plant is extended by its low-frequency asymptote ``a_j/(jω)^{r_j}``
  fitted to the lowest octave (``r_j`` from the data's slope unless given), above it
  ``|L| < 1`` is assumed (notes say when the data contradict either);
* every gain and phase crossing and the margins (min |PM_i|, min |GM_i|), max ``|S|``;
* the predicted PES from the data and the disturbance spectra
  (:mod:`ctrl_uncertain.robust.disturbances`): with ``e = S d + S F_vcm f − T n``,

      σ² = Σ_i ∫ |H_i(f)|² Φ_i(f) df,   H = S (position), S F_vcm (VCM input), T (noise),

  over the extended grid (the low-frequency asymptote below the band, the data on it;
  nothing above it — the open-loop share of each disturbance's power above the band is
  reported in the notes when above 1 %), RRO by its harmonics ``Σ a_h² |H(f_h)|² / 2``,
  and the 3σ PZT stroke (``G_pzt u_pzt = −L_pzt S (d + F_vcm f + n)``).  For sampled
  data this is the PES at the samples (the disturbances' power above Nyquist, which the
  samples alias, is not counted); :func:`~ctrl_uncertain.robust.sampled_pes` gives the
  exact intersample value on a known plant.

:func:`frf_loop_checks` returns all of it per plant and for the worst plant, and warns
when the data say the loop is fragile (defaults: GM < 4 dB, PM < 30°, max ``|S|`` > 6 dB,
or Nyquist-unstable).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np

from ..data.frf import FRFBatch
from .controller import _resolve_sign
from .disturbances import Disturbance, PeriodicDisturbance
from .frf_pes import predict
from .nyquist import NyquistCount, loop_margins, low_grid, nyquist_count

__all__ = [
    "FRFLoopCheck",
    "MarginThresholds",
    "controller_response",
    "frf_loop_checks",
]

_TWO_PI = 2.0 * np.pi


@dataclass(frozen=True)
class MarginThresholds:
    """Limits below which a loop is called fragile.

    Parameters
    ----------
    gain_db : float, optional
        Smallest acceptable gain margin (dB).
    phase_deg : float, optional
        Smallest acceptable phase margin (degrees).
    sensitivity_db : float, optional
        Largest acceptable max ``|S|`` (dB).

    Examples
    --------
    >>> MarginThresholds().gain_db
    4.0
    """

    gain_db: float = 4.0
    phase_deg: float = 30.0
    sensitivity_db: float = 6.0


def controller_response(K, omega) -> np.ndarray:
    """Frequency response of a controller: at ``e^{jωT}`` if discrete, ``jω`` if continuous.

    Parameters
    ----------
    K : control.StateSpace or control.TransferFunction
        Controller.
    omega : array_like
        Frequencies in rad/s.

    Returns
    -------
    numpy.ndarray, shape (outputs, inputs, L)
        ``K(e^{jωT})`` or ``K(jω)``.

    Raises
    ------
    ValueError
        If ``K`` is not a python-control LTI system with a numeric time base.

    Examples
    --------
    >>> import control
    >>> K = control.ss([[0.5]], [[1.0]], [[1.0], [2.0]], [[0.0], [0.0]], 0.1)
    >>> controller_response(K, [0.0])[:, 0, 0].real.round(6).tolist()   # 1/(z − 0.5) at z = 1
    [2.0, 4.0]
    """
    K = _as_ss(K, "K")
    w = np.asarray(omega, dtype=float).ravel()
    x = np.exp(1j * w * float(K.dt)) if K.isdtime(strict=True) else 1j * w
    A, B, C, D = (np.asarray(m, float) for m in (K.A, K.B, K.C, K.D))
    n = A.shape[0]
    if n == 0:
        return np.broadcast_to(D[..., None], D.shape + (w.size,)).astype(complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        try:
            res = np.linalg.solve(
                x[:, None, None] * np.eye(n) - A, np.broadcast_to(B, (w.size, *B.shape))
            )
            out = np.einsum("ik,lkj->ijl", C, res) + D[..., None]
        except np.linalg.LinAlgError:  # a pole on the grid: evaluate point by point
            out = np.empty((C.shape[0], B.shape[1], w.size), complex)
            for i, xi in enumerate(x):
                try:
                    out[..., i] = C @ np.linalg.solve(xi * np.eye(n) - A, B) + D
                except np.linalg.LinAlgError:
                    out[..., i] = np.inf
    return out


def _as_ss(K, name: str) -> control.StateSpace:
    if isinstance(K, control.TransferFunction):
        K = control.ss(K)
    if not isinstance(K, control.StateSpace):
        raise ValueError(
            f"{name}: expected a control.StateSpace or TransferFunction, got {type(K).__name__}"
        )
    if K.dt is True:
        raise ValueError(f"{name}: discrete time with an unspecified sample time (dt = True)")
    return K


def _vcm_pzt(labels: list) -> tuple[int, int]:
    """Indices of the VCM and PZT commands among ``labels`` (``u_vcm``/``u_pzt`` or
    ``vcm``/``pzt``), else ``(0, 1)``."""
    for v, p in (("u_vcm", "u_pzt"), ("vcm", "pzt")):
        if v in labels and p in labels:
            return labels.index(v), labels.index(p)
    return 0, 1


def _output_channels(K: control.StateSpace) -> tuple[int, int]:
    return _vcm_pzt(list(K.output_labels))


def _input_channels(batch: FRFBatch) -> tuple[int, int]:
    labels = list(batch.inputs)
    if "vcm" in labels and "pzt" in labels:
        return labels.index("vcm"), labels.index("pzt")
    return 0, 1


def _pole_frequencies(K: control.StateSpace, discrete: bool, T: float):
    """Controller poles as (frequencies in rad/s, unstable flags), and channel zeros' freqs."""
    poles = np.linalg.eigvals(np.asarray(K.A, float)) if K.nstates else np.zeros(0)
    zeros = []
    for j in range(K.noutputs):
        if K.nstates:
            z = control.ss(K.A, K.B, K.C[j : j + 1], K.D[j : j + 1], K.dt).zeros()
            zeros.extend(np.asarray(z)[np.isfinite(z)])
    zeros = np.array(zeros, dtype=complex)
    if discrete:
        with np.errstate(divide="ignore"):
            fp, fz = np.abs(np.log(poles.astype(complex))) / T, np.abs(np.log(zeros)) / T
        unstable = np.abs(poles) > 1.0
    else:
        fp, fz = np.abs(poles), np.abs(zeros)
        unstable = poles.real > 0
    return fp, unstable, fz


@dataclass(frozen=True, eq=False)
class FRFLoopCheck:
    """Result of :func:`frf_loop_checks`: the loop of every measured plant.

    Parameters
    ----------
    omega : numpy.ndarray
        The band (rad/s).
    loop : numpy.ndarray, shape (P, L)
        Return ratio ``L`` (eq. N1).
    loop_vcm, loop_pzt : numpy.ndarray, shape (P, L)
        The VCM and PZT paths, ``−sign F_j K_j`` (``loop = loop_vcm + loop_pzt``).
    sensitivity : numpy.ndarray, shape (P, L)
        ``S = 1/(1 + L)``.
    nyquist : tuple of NyquistCount
        The count per plant.
    margins : tuple of LoopMargins
        Every crossing per plant (frequencies in Hz).
    max_sensitivity_db : numpy.ndarray
        ``max |S|`` per plant, dB.
    peak_sensitivity_hz : numpy.ndarray
        Where it is reached.
    variances : dict
        Predicted variance per disturbance name, each an array over plants (unit²);
        empty without disturbances.
    stroke_variance : numpy.ndarray
        Predicted PZT stroke variance per plant (``nan`` without disturbances).
    thresholds : MarginThresholds
        The fragility limits.
    notes : tuple of tuple of str
        Per plant: the Nyquist count's notes (also in :attr:`nyquist`) and those of the
        PES prediction.
    plants : tuple of str
        Plant names.
    sign : int
        The controller's sign convention.

    Examples
    --------
    >>> FRFLoopCheck.__name__
    'FRFLoopCheck'
    """

    omega: np.ndarray
    loop: np.ndarray
    loop_vcm: np.ndarray
    loop_pzt: np.ndarray
    sensitivity: np.ndarray
    nyquist: tuple
    margins: tuple
    max_sensitivity_db: np.ndarray
    peak_sensitivity_hz: np.ndarray
    variances: dict
    stroke_variance: np.ndarray
    thresholds: MarginThresholds
    notes: tuple
    plants: tuple
    sign: int

    @property
    def stable(self) -> np.ndarray:
        """Per plant, Nyquist-stable (``Z = 0``)."""
        return np.array([c.stable for c in self.nyquist])

    @property
    def reliable(self) -> np.ndarray:
        """Per plant, the count rests on no violated or doubtful assumption (no notes of
        :attr:`nyquist`)."""
        return np.array([not c.notes for c in self.nyquist])

    @property
    def top_gain_db(self) -> np.ndarray:
        """Per plant, ``20 log10 |L|`` at the top of the band: what is left for the
        unmeasured dynamics above it (continuous data) before ``|L| = 1``."""
        return 20.0 * np.log10(np.abs(self.loop[:, -1]))

    @property
    def unstable_poles(self) -> np.ndarray:
        """Per plant, the closed-loop unstable poles ``Z``."""
        return np.array([c.unstable for c in self.nyquist])

    @property
    def gain_margin_db(self) -> np.ndarray:
        """Per plant, ``min |GM_i|`` (dB)."""
        return np.array([m.gain_margin for m in self.margins])

    @property
    def phase_margin_deg(self) -> np.ndarray:
        """Per plant, ``min |PM_i|`` (degrees)."""
        return np.array([m.phase_margin for m in self.margins])

    @property
    def crossover_hz(self) -> np.ndarray:
        """Per plant, the highest gain crossover (Hz; ``nan`` if none)."""
        return np.array(
            [m.gain_crossovers.max() if m.gain_crossovers.size else np.nan for m in self.margins]
        )

    @property
    def sigma(self) -> np.ndarray:
        """Per plant, the predicted PES σ (NRRO and RRO together), position unit."""
        if not self.variances:
            return np.full(len(self.plants), np.nan)
        return np.sqrt(np.sum(list(self.variances.values()), axis=0))

    @property
    def three_sigma(self) -> np.ndarray:
        """Per plant, ``3σ`` of the predicted PES."""
        return 3.0 * self.sigma

    @property
    def stroke_three_sigma(self) -> np.ndarray:
        """Per plant, ``3σ`` of the predicted PZT stroke."""
        return 3.0 * np.sqrt(self.stroke_variance)

    @property
    def fragile(self) -> np.ndarray:
        """Per plant: unstable, or a margin beyond the thresholds."""
        t = self.thresholds
        return (
            ~self.stable
            | (self.gain_margin_db < t.gain_db)
            | (self.phase_margin_deg < t.phase_deg)
            | (self.max_sensitivity_db > t.sensitivity_db)
        )

    @property
    def worst(self) -> dict:
        """Worst case over the plants: stability, margins, max ``|S|``, 3σ, stroke."""
        return {
            "all_stable": bool(np.all(self.stable)),
            "n_unstable": int(np.sum(~self.stable)),
            "gain_margin_db": float(np.min(self.gain_margin_db)),
            "phase_margin_deg": float(np.min(self.phase_margin_deg)),
            "max_sensitivity_db": float(np.max(self.max_sensitivity_db)),
            "three_sigma": float(np.max(self.three_sigma)),
            "stroke_three_sigma": float(np.max(self.stroke_three_sigma)),
        }

    def summary(self) -> str:
        """One line per plant and one for the worst case.

        Returns
        -------
        str
            Stability, margins, max ``|S|``, crossover and predicted 3σ.
        """
        lines = [
            f"{'plant':10s} {'Z':>2s} {'GM dB':>6s} {'PM deg':>6s} {'|S| dB':>6s} "
            f"{'fc Hz':>7s} {'3sigma':>8s}"
        ]
        for i, name in enumerate(self.plants):
            lines.append(
                f"{name:10s} {self.unstable_poles[i]:2d} {self.gain_margin_db[i]:6.2f} "
                f"{self.phase_margin_deg[i]:6.1f} {self.max_sensitivity_db[i]:6.2f} "
                f"{self.crossover_hz[i]:7.0f} {self.three_sigma[i]:8.4g}"
            )
        w = self.worst
        lines.append(
            f"{'worst':10s} {w['n_unstable']:2d} {w['gain_margin_db']:6.2f} "
            f"{w['phase_margin_deg']:6.1f} {w['max_sensitivity_db']:6.2f} {'':7s} "
            f"{w['three_sigma']:8.4g}"
        )
        return "\n".join(lines)


def _low_frequency_plant(batch, iv, ip, integrators):
    """``(a, r)``: ``F_j ≈ a_j / (jω)^{r_j}`` on the lowest octave, per plant and channel."""
    w = batch.omega
    sel = w <= 2.0 * w[0]
    if np.count_nonzero(sel) < 3:
        sel = np.arange(w.size) < min(3, w.size)
    F = batch.frf[:, 0, [iv, ip], :][:, :, sel]  # (P, 2, n)
    notes = [[] for _ in range(batch.n_plants)]
    if integrators is None:
        lw = np.log(w[sel])
        lm = np.log(np.abs(F))
        slope = ((lm - lm.mean(-1, keepdims=True)) * (lw - lw.mean())).sum(-1) / (
            (lw - lw.mean()) ** 2
        ).sum()
        r = np.clip(np.round(-slope), 0, None).astype(int)  # (P, 2)
        for p in range(batch.n_plants):
            if np.any(np.abs(-slope[p] - r[p]) > 0.25):
                notes[p].append(
                    f"low-frequency slopes {(-slope[p]).round(2).tolist()} of the data are "
                    "not integer numbers of integrators; pass integrators="
                )
    else:
        r = np.broadcast_to(np.asarray(integrators, int), (batch.n_plants, 2)).copy()
    a = np.mean(F * (1j * w[sel]) ** r[..., None], axis=-1)  # (P, 2)
    return a, r, notes


def frf_loop_checks(
    batch: FRFBatch,
    K,
    sign: int | None = None,
    *,
    disturbances=None,
    integrators=None,
    plant_unstable: int = 0,
    thresholds: MarginThresholds | None = None,
    warn: bool = True,
) -> FRFLoopCheck:
    """Closed-loop checks of a dual-stage controller on every measured FRF (module docstring).

    Parameters
    ----------
    batch : FRFBatch
        Measured FRFs, one output (position), inputs VCM and PZT (by label, else in
        that order); sampled (``batch.measurement.sample_time = T``) for a discrete
        controller, continuous for a continuous one.
    K : control.StateSpace, Controller or control.TransferFunction
        Controller, one input (PES, ``pes = +position``), outputs VCM and PZT (labels
        ``u_vcm``/``u_pzt`` or ``vcm``/``pzt``, else in that order); discrete with
        ``dt = T`` or continuous.
    sign : {1, -1}, optional
        ``+1``: ``u = +K y``, the package's convention; ``−1``: ``u = −K y``
        (:func:`control.feedback`).  ``L = −sign G K``, ``S = 1/(1 + L)`` (eq. N1).
        Default: a :class:`~ctrl_uncertain.robust.Controller`'s own sign, else +1; a
        value contradicting a Controller's sign is refused.
    disturbances : sequence of Disturbance or PeriodicDisturbance, optional
        For the predicted PES (units of :mod:`~ctrl_uncertain.robust.disturbances`);
        none: margins and stability only.
    integrators : tuple of int, optional
        Plant poles at s = 0 (z = 1) per input (VCM, PZT), e.g. ``(2, 0)`` for the rigid
        body; default read from the data's low-frequency slope.
    plant_unstable : int, optional
        Plant poles in the open right half-plane (outside the unit circle); 0 for a
        disk drive.
    thresholds : MarginThresholds, optional
        Fragility limits (default GM 4 dB, PM 30°, max ``|S|`` 6 dB).
    warn : bool, optional
        Warn when a plant's loop is fragile.

    Returns
    -------
    FRFLoopCheck
        Per plant and worst case.

    Raises
    ------
    ValueError
        If the batch is not one-output two-input, the controller's size or time base
        does not match the data, ``sign`` is not ±1 or contradicts a Controller's own
        sign, or an argument is of the wrong type.

    Examples
    --------
    >>> import control, ctrl_uncertain as cu
    >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=2, seed=0)
    >>> s = control.tf("s"); wc = 2 * np.pi * 600.0
    >>> kv = 3 * wc**2 / 2e9 * (s + wc / 3) / (s + 3 * wc) / (1 + s / (2 * np.pi * 3e3))
    >>> K = control.ss(control.tf([[kv.num[0][0]], [[0.0]]], [[kv.den[0][0]], [[1.0]]]))
    >>> chk = frf_loop_checks(batch, K, sign=-1, warn=False)
    >>> bool(chk.stable.all()), bool(chk.phase_margin_deg.min() > 30)
    (True, True)
    """
    if not isinstance(batch, FRFBatch):
        raise ValueError(f"batch: expected an FRFBatch, got {type(batch).__name__}")
    if batch.n_outputs != 1 or batch.n_inputs != 2:
        raise ValueError(
            f"batch: expected 1 output and 2 inputs (vcm, pzt), got {batch.n_outputs} and "
            f"{batch.n_inputs}"
        )
    sign = _resolve_sign(K, sign)
    K = _as_ss(K, "K")
    if K.ninputs != 1 or K.noutputs != 2:
        raise ValueError(
            f"K: expected 1 input (PES) and 2 outputs, got {K.ninputs} and {K.noutputs}"
        )
    thresholds = MarginThresholds() if thresholds is None else thresholds
    if not isinstance(thresholds, MarginThresholds):
        raise ValueError(
            f"thresholds: expected a MarginThresholds, got {type(thresholds).__name__}"
        )
    discrete = K.isdtime(strict=True)
    meas = batch.measurement
    sampled = meas is not None and meas.sampled
    if discrete != sampled:
        raise ValueError(
            "K: a discrete controller needs sampled data and a continuous one continuous "
            f"data (K.dt = {K.dt}, batch measured "
            f"{f'at T = {meas.sample_time:g} s' if sampled else 'in continuous time'})"
        )
    T = float(K.dt) if discrete else 0.0
    if discrete and not np.isclose(T, meas.sample_time, rtol=1e-9, atol=0):
        raise ValueError(f"K: dt = {T} differs from the data's sample time {meas.sample_time}")
    dists = list(disturbances) if disturbances is not None else []
    for i, d in enumerate(dists):
        if not isinstance(d, (Disturbance, PeriodicDisturbance)):
            raise ValueError(f"disturbances[{i}]: expected a Disturbance, got {type(d).__name__}")
    iv, ip = _input_channels(batch)
    kv, kp = _output_channels(K)
    w = batch.omega
    # controller: poles (open-loop unstable ones, integrators), lowest pole/zero
    fp, unst, fz = _pole_frequencies(K, discrete, T)
    integ = fp < 1e-6 * w[0]
    P_count = int(np.sum(unst & ~integ)) + int(plant_unstable)
    finite = np.concatenate([fp[~integ], fz[fz > 1e-6 * w[0]]])
    w_lo = 1e-3 * min(w[0], finite.min() if finite.size else w[0])
    wl = low_grid(w_lo, w[0])
    Kb = controller_response(K, w)[[kv, kp], 0, :]  # (2, L)
    Kl = controller_response(K, wl)[[kv, kp], 0, :]
    a, r, notes = _low_frequency_plant(batch, iv, ip, integrators)
    G = batch.frf[:, 0, [iv, ip], :]  # (P, 2, L)
    Gl = a[..., None] / (1j * wl) ** r[..., None]  # (P, 2, Ml)
    Lv, Lp = -sign * G[:, 0] * Kb[0], -sign * G[:, 1] * Kb[1]
    Ltot = Lv + Lp
    Llow = -sign * (Gl[:, 0] * Kl[0] + Gl[:, 1] * Kl[1])
    S = 1.0 / (1.0 + Ltot)
    counts, margins = [], []
    f_hz = w / _TWO_PI
    for p in range(batch.n_plants):
        c = nyquist_count(Ltot[p], wl, Llow[p], P_count, discrete)
        counts.append(
            NyquistCount(
                c.unstable,
                c.open_loop_unstable,
                c.integrators,
                c.phase_change,
                c.residual,
                (*notes[p], *c.notes),
            )
        )
        margins.append(loop_margins(f_hz, Ltot[p]))
    imax = np.argmax(np.abs(S), axis=-1)
    max_s = 20.0 * np.log10(np.abs(S[np.arange(S.shape[0]), imax]))
    variances, stroke, pes_notes = {}, np.full(batch.n_plants, np.nan), ()
    if dists:
        variances, stroke, pes_notes = predict(
            dists, wl, w, Llow, Ltot, Gl, G, Lp, Kl, sign, sampled
        )
    check = FRFLoopCheck(
        omega=w,
        loop=Ltot,
        loop_vcm=Lv,
        loop_pzt=Lp,
        sensitivity=S,
        nyquist=tuple(counts),
        margins=tuple(margins),
        max_sensitivity_db=max_s,
        peak_sensitivity_hz=f_hz[imax],
        variances=variances,
        stroke_variance=stroke,
        thresholds=thresholds,
        notes=tuple((*c.notes, *pes_notes) for c in counts),
        plants=tuple(batch.plants),
        sign=int(sign),
    )
    if warn and np.any(check.fragile):
        bad = [check.plants[i] for i in np.flatnonzero(check.fragile)]
        wst = check.worst
        warnings.warn(
            f"frf_loop_checks: the data say the loop is fragile on {len(bad)} of "
            f"{len(check.plants)} plants ({', '.join(bad[:5])}{', ...' if len(bad) > 5 else ''}): "
            f"unstable on {wst['n_unstable']}, worst GM {wst['gain_margin_db']:.2f} dB, "
            f"PM {wst['phase_margin_deg']:.1f}°, max|S| {wst['max_sensitivity_db']:.2f} dB "
            f"(limits {thresholds.gain_db} dB, {thresholds.phase_deg}°, "
            f"{thresholds.sensitivity_db} dB)",
            stacklevel=2,
        )
    return check
