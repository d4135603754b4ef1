"""A classical dual-stage track-following controller, designed from the measured FRFs.

The baseline every robust design is printed beside (issue 15, item 6): the common
**parallel** structure, both actuators driven by the PES, ``L = L_vcm + L_pzt``
(:mod:`ctrl_uncertain.robust.nyquist`, eq. N1), designed by the PQ method (Schroeck &
Messner 1999): the overall loop is ``L = L_pzt (1 + PQ)`` with ``PQ = L_vcm / L_pzt``, so
the PZT loop sets the crossover and the PQ loop the hand-off between the actuators.

Design rules (``f_c`` crossover, ``f_h`` hand-off, frequencies in Hz)
------------------------------------------------------------------
R1. **PZT path** ``K_pzt = k_p · (1/s) · LP₂(r_p f_c) · notches``: the PZT's response is
    a gain below its first resonance, so with one integrator the PZT loop falls at
    −20 dB/decade through ``f_c`` with a phase of about −90° minus the hold, the delay
    and the low-pass; the PZT handles no DC (``K_pzt S → 0`` at DC, below).
R2. **VCM path** ``K_vcm = k_v · (s + 2π f_h / 4)/s · LP₂(3 f_h) · notches``: with the rigid
    body ``b/s²``, ``PQ ≈ (b k_v / g k_p) (s + ω_h/4) / s²`` — a loop of slope −20
    dB/decade at ``f_h`` with about 75° of phase margin less the low-pass (no destructive
    interference of the actuators, ``|1 + PQ| > 1`` near ``f_h``).  At low frequency
    ``L ≈ L_vcm ∝ 1/s³``: integral action and the rigid body's double integrator.
R3. **Gains**: ``k_p`` puts ``|L_pzt| = 1`` at ``f_c`` and ``k_v`` puts ``|L_vcm| = |L_pzt|``
    at ``f_h``, both on the median over the measured plants.
R4. **Notches** at the identified lightly damped modes above ``1.5 f_c`` (``ζ < 0.1``, a
    ``ModalFit`` of the batch), in each path whose channel holds the mode and whose loop
    it lifts within ``targets.gain_db + 3`` dB of 0 dB on some measured plant; and at the
    peaks of the measured loop above ``1.5 f_c`` that no identified mode explains (aliased
    or unlisted modes: local maxima standing 1 dB, or 8 noise levels, out of the data).
    The notch ``(s² + 2ζ_z ω s + ω²)/(s² + 2ζ_p ω s + ω²)`` is centred on the batch's mean
    natural frequency, its zeros damped by the mode's own ζ or the batch's relative spread
    ``Δω/2ω`` if larger (so that every plant's peak falls in it), its poles start at
    ``ζ_p = 4 ζ_z`` and widen by 1.6 at a time (depth and width grow together, up to
    ``ζ_p = 0.5``: wider is a low-pass) until the worst plant's path in the mode's band is
    ``targets.gain_db + 6`` dB below 0 dB.  A notch's phase lag below its centre is paid
    for at the crossover, which the search (R5) weighs.
R5. **Search**: ``f_c`` on a logarithmic grid up to ``0.3 f_Nyquist`` (sampled data) or a
    quarter of the band's top (continuous data), ``f_h = f_c / r`` for ``r`` in
    ``handoff_ratios``; every candidate is checked on every measured FRF
    (:func:`~ctrl_uncertain.robust.frf_loop_checks`) and the one that meets ``targets``
    (default GM 6 dB, PM 35°, max ``|S|`` 5.5 dB: a little inside the fragility limits) with the
    smallest worst-plant predicted 3σ (with ``disturbances``) or else the highest ``f_c``
    is kept; the PZT low-pass ``r_p f_c`` (``r_p`` in ``lowpass_ratios``, at most 0.8 of
    Nyquist) is searched the same way.  A candidate whose Nyquist count rests on a doubtful
    assumption (a note, e.g. ``|L| ≥ 1`` at the band's top) does not meet the targets.

Sampled data (``batch.measurement`` with ``T``): the design is **directly discrete** —
every factor is mapped by the matched pole-zero rule ``z = e^{sT}`` (zeros at infinity to
``z = −1``), so the notches sit exactly on their frequencies, and the loop is checked on
the sampled FRFs, whose hold and delay it therefore includes.  Continuous data: a
continuous controller.  The controller is returned in the package's convention
``u = +K y`` (:attr:`ClassicalDesign.K`; :attr:`ClassicalDesign.K_negative` is ``−K``,
for ``u = −K y``), input ``pes``, outputs ``u_vcm``, ``u_pzt``.
"""

from __future__ import annotations

import itertools
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.signal import find_peaks

from .._validation import as_finite_array
from ..data.frf import FRFBatch
from .controller import Controller
from .frf_checks import FRFLoopCheck, MarginThresholds, frf_loop_checks

__all__ = ["ClassicalDesign", "Notch", "classical_design"]

_TWO_PI = 2.0 * np.pi
_ZETA_MAX = 0.5  # a notch wider than this is a low-pass, not a notch


@dataclass(frozen=True)
class Notch:
    """A notch filter of the classical design (rule R4).

    Parameters
    ----------
    path : {"vcm", "pzt"}
        The controller path it is in.
    freq_hz : float
        Centre frequency.
    zeta_num : float
        Damping of its zeros (``ζ_z``).
    zeta_den : float
        Damping of its poles (``ζ_p``); depth ``ζ_p / ζ_z``.
    source : str
        The identified mode it stands for, or ``"data"`` for a measured peak.

    Examples
    --------
    >>> round(Notch("pzt", 6100.0, 0.005, 0.05, "torsion1").depth_db, 1)
    20.0
    """

    path: str
    freq_hz: float
    zeta_num: float
    zeta_den: float
    source: str

    @property
    def depth_db(self) -> float:
        """Attenuation at the centre, dB."""
        return float(20.0 * np.log10(self.zeta_den / self.zeta_num))


@dataclass(frozen=True, eq=False)
class ClassicalDesign:
    """Result of :func:`classical_design`.

    Parameters
    ----------
    K : Controller
        The controller, ``u = +K·pes`` (package convention, ``pes = +position``; sign
        +1), input ``pes``, outputs ``u_vcm``, ``u_pzt``; discrete at the data's sample
        time or continuous.  ``control.feedback(G, K.negative)`` is the loop.
    crossover_hz : float
        Design crossover ``f_c``.
    handoff_hz : float
        Design hand-off ``f_h``.
    notches : tuple of Notch
        The notches placed.
    check : FRFLoopCheck
        The chosen controller checked on every measured FRF.
    candidates : list of dict
        Every candidate of the search with its worst-case margins, 3σ and whether it met
        the targets.
    met_targets : bool
        The chosen candidate meets the targets on every measured FRF.

    Examples
    --------
    >>> ClassicalDesign.__name__
    'ClassicalDesign'
    """

    K: control.StateSpace
    crossover_hz: float
    handoff_hz: float
    notches: tuple
    check: FRFLoopCheck
    candidates: list = field(repr=False)
    met_targets: bool = True

    @property
    def K_negative(self) -> control.StateSpace:
        """``−K``, for ``u = −K y`` (:func:`control.feedback` convention)."""
        K = self.K
        if isinstance(K, Controller):
            return K.negative
        return control.ss(
            K.A,
            K.B,
            -np.asarray(K.C),
            -np.asarray(K.D),
            K.dt,
            inputs=list(K.input_labels),
            outputs=list(K.output_labels),
        )


# ---------------------------------------------------------------- factors and responses
@dataclass(frozen=True)
class _Factor:
    """``Π(s − z_i) / Π(s − p_i)`` in the s-plane (zeros may be fewer than poles)."""

    zeros: tuple
    poles: tuple


def _lowpass(f: float, zeta: float = 0.7) -> _Factor:
    w = _TWO_PI * f
    r = w * (-zeta + 1j * np.sqrt(1 - zeta**2))
    return _Factor((), (r, np.conj(r)))


def _notch(n: Notch) -> _Factor:
    w = _TWO_PI * n.freq_hz

    def pair(z):
        r = w * (-z + 1j * np.sqrt(1 - z * z))
        return (r, np.conj(r))

    return _Factor(pair(n.zeta_num), pair(n.zeta_den))


def _map(factor: _Factor, T: float | None):
    """Zeros, poles and the gain that makes the factor's DC (or high-frequency) gain 1."""
    z = np.array(factor.zeros, complex)
    p = np.array(factor.poles, complex)
    if T is None:
        return z, p
    zd = np.exp(z * T)
    pd = np.exp(p * T)
    extra = p.size - z.size  # zeros at infinity -> z = -1 (matched pole-zero rule)
    return np.concatenate([zd, -np.ones(extra)]), pd


def _response(factors, x: np.ndarray, T: float | None) -> np.ndarray:
    """Product of the factors at ``x`` (``jω`` or ``e^{jωT}``), each of unit reference gain.

    The reference is ``x₀ = 0`` (``z = 1``) for factors without a pole there, else the
    factor ``(s + a)/s`` is normalised at high frequency (``(z − e^{−aT})/(z − 1)``
    times 1).
    """
    out = np.ones_like(x, dtype=complex)
    for f in factors:
        z, p = _map(f, T)
        num = np.prod(x[:, None] - z[None, :], axis=1) if z.size else np.ones_like(x)
        den = np.prod(x[:, None] - p[None, :], axis=1) if p.size else np.ones_like(x)
        out = out * num / den * _ref_gain(z, p, T)
    return out


def _ref_gain(z, p, T) -> float:
    x0 = 1.0 if T is not None else 0.0
    if np.any(np.abs(p - x0) < 1e-12):  # an integrator: unit high-frequency gain
        return 1.0
    num = np.prod(x0 - z) if z.size else 1.0
    den = np.prod(x0 - p) if p.size else 1.0
    return float(np.real(den / num))


def _statespace(factors, gain: float, T: float | None) -> control.StateSpace:
    """Cascade of the factors as first/second-order real sections."""
    sys = control.ss([], [], [], [[gain]], T if T is not None else 0)
    for f in factors:
        z, p = _map(f, T)
        num = np.real(np.poly(z)) if z.size else np.array([1.0])
        den = np.real(np.poly(p)) if p.size else np.array([1.0])
        sec = control.tf(num * _ref_gain(z, p, T), den, T if T is not None else 0)
        sys = control.series(sys, control.ss(sec)) if sys.nstates else control.ss(sec) * gain
    return sys


# -------------------------------------------------------------------------- the design
def _paths(fc, fh, notches, T, nyq, lp_ratio):
    """Factors of the PZT and VCM paths for crossover ``fc`` and hand-off ``fh`` (R1, R2)."""
    f_lp = min(lp_ratio * fc, 0.8 * nyq)
    kp = [_Factor((), (0.0,)), _lowpass(f_lp)]
    kv = [_Factor((-_TWO_PI * fh / 4.0,), (0.0,)), _lowpass(min(3.0 * fh, 0.8 * nyq))]
    kp += [_notch(n) for n in notches if n.path == "pzt"]
    kv += [_notch(n) for n in notches if n.path == "vcm"]
    return kv, kp


def _gains(G, w, kv_resp, kp_resp, fc, fh):
    """``k_p``, ``k_v`` of rule R3 (medians over the plants, interpolated on the grid)."""
    ic = np.argmin(np.abs(w - _TWO_PI * fc))
    ih = np.argmin(np.abs(w - _TWO_PI * fh))
    kp = 1.0 / np.median(np.abs(G[:, 1, ic] * kp_resp[ic]))
    kv = np.median(np.abs(G[:, 1, ih] * kp * kp_resp[ih]) / np.abs(G[:, 0, ih] * kv_resp[ih]))
    return kv, kp


def _mode_table(fit):
    """``[(name, wn (P,), zeta (P,), paths)]`` of the resonant modes of a fit; ``paths`` the
    inputs (``"vcm"``, ``"pzt"``) whose channel holds the mode on some plant."""
    if fit is None:
        return []
    models = getattr(fit, "models", fit)
    table: dict = {}
    for m in models:
        labels = list(getattr(m, "inputs", ("vcm", "pzt")))
        for mode in m.modes:
            if mode.kind != "resonant":
                continue
            res = np.abs(np.asarray(mode.residues)[0])
            present = {lab for lab, r in zip(labels, res, strict=False) if r > 0}
            row = table.setdefault(mode.name, ([], [], set()))
            row[0].append(mode.wn)
            row[1].append(mode.zeta)
            row[2].update(present)
    return [(name, np.array(wn), np.array(z), frozenset(p)) for name, (wn, z, p) in table.items()]


def _noise_db(G) -> float:
    """Relative noise of the data in dB, from the roughness of ``ln |F|`` along frequency.

    The second difference of a smooth response is small next to that of independent
    noise (variance ``6 ν²`` for noise of relative level ν), so ``ν ≈ MAD/0.6745/√6``.
    """
    d2 = np.diff(np.log(np.abs(G)), 2, axis=-1)
    nu = np.median(np.abs(d2)) / 0.6745 / np.sqrt(6.0)
    return float(20.0 * np.log10(1.0 + nu))


@dataclass
class _Site:
    """A resonance to gain-stabilise: its band, centre, the zeros' damping, the source."""

    lo: float
    hi: float
    centre: float
    zeta_z: float
    source: str
    paths: frozenset = frozenset({"vcm", "pzt"})


def _sites(modes, G, w, fc, prominence, level_near, paths_total):
    """Identified lightly damped modes above ``1.5 f_c`` and unexplained measured peaks."""
    sites = []
    for name, wn, zeta, on in modes:
        if np.max(zeta) >= 0.1 or wn.min() < 1.5 * _TWO_PI * fc:
            continue
        lo, hi = wn.min() * (1 - 3 * zeta.max()), wn.max() * (1 + 3 * zeta.max())
        spread = (wn.max() - wn.min()) / (2.0 * wn.mean())
        zz = max(float(zeta.min()), spread)
        sites.append(_Site(lo, hi, float(wn.mean()), zz, name, on))
    worst_db = 20.0 * np.log10(paths_total.max(axis=0))
    found, _ = find_peaks(worst_db, prominence=prominence)
    for i in found:
        if w[i] < 1.5 * _TWO_PI * fc or worst_db[i] <= 20.0 * np.log10(level_near):
            continue
        if any(s.lo <= w[i] <= s.hi for s in sites):
            continue
        window = np.abs(w - w[i]) < 0.05 * w[i]
        peaks_w = w[np.argmax(np.where(window, paths_total, 0), axis=1)]
        spread = np.ptp(peaks_w) / (2.0 * np.mean(peaks_w))
        lo, hi = peaks_w.min() * 0.97, peaks_w.max() * 1.03
        sites.append(_Site(lo, hi, float(np.mean(peaks_w)), max(spread, 0.005), "data"))
    return sites


def _place_notches(G, w, fc, fh, modes, targets, T, nyq, lp_ratio):
    """Rule R4: notch every resonance that lifts a path near 0 dB, widening until it doesn't.

    A notch starts with its zeros on the mode (``ζ_z`` = the mode's damping, or the batch's
    spread if larger) and poles ``ζ_p = 4 ζ_z``; while the worst plant's path still
    exceeds the target level in the band, ``ζ_p`` grows by 1.6 (up to 0.7: depth and width
    grow together).
    """
    prominence = max(1.0, 8.0 * _noise_db(G))  # a resonance stands out of the noise
    near = 10 ** (-(targets.gain_db + 3.0) / 20.0)
    level = 10 ** (-(targets.gain_db + 6.0) / 20.0)
    x = np.exp(1j * w * T) if T is not None else 1j * w
    notches: dict = {}  # (source, path) -> Notch
    sites = None
    for _ in range(12):
        kv_f, kp_f = _paths(fc, fh, list(notches.values()), T, nyq, lp_ratio)
        rv, rp = _response(kv_f, x, T), _response(kp_f, x, T)
        kv, kp = _gains(G, w, rv, rp, fc, fh)
        paths = {"vcm": np.abs(G[:, 0] * kv * rv), "pzt": np.abs(G[:, 1] * kp * rp)}
        if sites is None:
            total = np.abs(G[:, 0] * kv * rv + G[:, 1] * kp * rp)
            sites = _sites(modes, G, w, fc, prominence, near, total)
        changed = False
        for site in sites:
            band = (w >= site.lo) & (w <= site.hi)
            if not band.any():
                continue
            for p, mag in paths.items():
                if p not in site.paths or mag[:, band].max() <= level * 1.0001:
                    continue
                key = (site.source, p)
                old = notches.get(key)
                if old is None:
                    if mag[:, band].max() <= near:
                        continue
                    zz = site.zeta_z
                    notches[key] = Notch(
                        p, site.centre / _TWO_PI, zz, min(4.0 * zz, _ZETA_MAX), site.source
                    )
                    changed = True
                elif old.zeta_den < _ZETA_MAX:
                    notches[key] = Notch(
                        p,
                        old.freq_hz,
                        old.zeta_num,
                        min(1.6 * old.zeta_den, _ZETA_MAX),
                        site.source,
                    )
                    changed = True
        if not changed:
            break
    return list(notches.values())


def _integral_part(f: _Factor, T) -> tuple[float, float]:
    """``(d, c)`` with the integrating factor ``= d + c I`` (``I = 1/s`` or ``1/(z − 1)``)."""
    z, p = _map(f, T)
    if T is None:  # (s − z)/s = 1 − z/s, or 1/s
        return (1.0, float(-z[0].real)) if z.size else (0.0, 1.0)
    return 1.0, float((1.0 - z[0]).real)  # (z − z₀)/(z − 1) = 1 + (1 − z₀)/(z − 1)


def _controller(kv_f, kp_f, kv: float, kp: float, T) -> control.StateSpace:
    """``[K_vcm; K_pzt]`` with **one** shared integrator state, in the package's sign.

    Two integrators driven by the same PES would leave their difference uncontrollable (a
    closed-loop pole at s = 0 / z = 1), so each path's first factor is written
    ``d + c I`` around a common ``I`` and the rest of the path follows it.
    """
    dt = T if T is not None else 0
    (dv, cv), (dp, cp) = _integral_part(kv_f[0], T), _integral_part(kp_f[0], T)
    Rv, Rp = _statespace(kv_f[1:], kv, T), _statespace(kp_f[1:], kp, T)
    # shared integrator q: q' = y (q⁺ = q + y); path inputs w_v = dv y + cv q, w_p = dp y + cp q
    aq = 1.0 if T is not None else 0.0
    nv, np_ = Rv.nstates, Rp.nstates
    Av, Bv, Cv, Dv = (np.asarray(m, float) for m in (Rv.A, Rv.B, Rv.C, Rv.D))
    Ap, Bp, Cp, Dp = (np.asarray(m, float) for m in (Rp.A, Rp.B, Rp.C, Rp.D))
    A = np.zeros((1 + nv + np_, 1 + nv + np_))
    A[0, 0] = aq
    A[1 : 1 + nv, 0] = Bv[:, 0] * cv
    A[1 : 1 + nv, 1 : 1 + nv] = Av
    A[1 + nv :, 0] = Bp[:, 0] * cp
    A[1 + nv :, 1 + nv :] = Ap
    B = np.concatenate([[1.0], Bv[:, 0] * dv, Bp[:, 0] * dp])[:, None]
    C = np.zeros((2, 1 + nv + np_))
    C[0, 0], C[0, 1 : 1 + nv] = Dv[0, 0] * cv, Cv[0]
    C[1, 0], C[1, 1 + nv :] = Dp[0, 0] * cp, Cp[0]
    D = np.array([[Dv[0, 0] * dv], [Dp[0, 0] * dp]])
    # that is the negative-feedback controller (u = −K y); the package's K is its negative
    return control.ss(A, B, -C, -D, dt, inputs=["pes"], outputs=["u_vcm", "u_pzt"])


def _candidate(batch, modes, fc, fh, lp_ratio, targets, disturbances, T, nyq):
    G = batch.frf[:, 0, :, :]
    w = batch.omega
    notches = _place_notches(G, w, fc, fh, modes, targets, T, nyq, lp_ratio)
    kv_f, kp_f = _paths(fc, fh, notches, T, nyq, lp_ratio)
    x = np.exp(1j * w * T) if T is not None else 1j * w
    kv, kp = _gains(G, w, _response(kv_f, x, T), _response(kp_f, x, T), fc, fh)
    K = _controller(kv_f, kp_f, kv, kp, T)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chk = frf_loop_checks(batch, K, 1, disturbances=disturbances, warn=False)
    return K, tuple(notches), chk


def _meets(chk: FRFLoopCheck, t: MarginThresholds) -> bool:
    w = chk.worst
    reliable = bool(np.all(chk.reliable))
    return bool(
        w["all_stable"]
        and reliable
        and w["gain_margin_db"] >= t.gain_db
        and w["phase_margin_deg"] >= t.phase_deg
        and w["max_sensitivity_db"] <= t.sensitivity_db
    )


def classical_design(
    batch: FRFBatch,
    fit=None,
    *,
    disturbances=None,
    targets: MarginThresholds | None = None,
    crossover_hz=None,
    handoff_ratios=(3.0, 4.0, 6.0),
    lowpass_ratios=(4.0, 6.0, 8.0),
) -> ClassicalDesign:
    """Design the classical parallel dual-stage controller from the measured FRFs.

    Parameters
    ----------
    batch : FRFBatch
        Measured FRFs (1 output; inputs VCM and PZT by label, else in that order);
        sampled (``batch.measurement``) for a discrete design at its sample time.
    fit : ModalFit or sequence of ModalModel, optional
        The batch's identified modes (``cu.fit_modal(batch, modes)``) for the notches
        (rule R4); without it only the measured peaks are notched.
    disturbances : sequence of Disturbance or PeriodicDisturbance, optional
        For the predicted 3σ that ranks the candidates (rule R5).
    targets : MarginThresholds, optional
        Margins to meet on every measured FRF; default GM 6 dB, PM 35°, max ``|S|`` 5.5 dB.
    crossover_hz : array_like, optional
        Crossover frequencies to try; default 20 values, logarithmic from 10 times the
        lowest measured frequency to ``0.3 f_Nyquist`` (sampled) or a quarter of the top.
    handoff_ratios : sequence of float, optional
        Ratios ``f_c / f_h`` to try (each > 1).
    lowpass_ratios : sequence of float, optional
        Ratios ``r_p`` of the PZT path's low-pass to ``f_c`` to try (each > 1; rule R1).

    Returns
    -------
    ClassicalDesign
        The controller (a :class:`~ctrl_uncertain.robust.Controller`, ``u = +K·pes``
        with ``pes = +position``; ``.K.negative`` for ``control.feedback``), its
        parameters and its data check.

    Raises
    ------
    ValueError
        If the batch is not one-output two-input, or a frequency or ratio is invalid.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=3, seed=0, sampled=True)
    >>> des = classical_design(batch, crossover_hz=[1500.0, 2000.0], handoff_ratios=[4.0])
    >>> des.met_targets, des.K.dt == batch.measurement.sample_time
    (True, True)
    """
    if not isinstance(batch, FRFBatch):
        raise ValueError(f"batch: expected an FRFBatch, got {type(batch).__name__}")
    if batch.n_outputs != 1 or batch.n_inputs != 2:
        raise ValueError("batch: expected 1 output and 2 inputs (vcm, pzt)")
    if list(batch.inputs) == ["pzt", "vcm"]:
        batch = batch.select(inputs=["vcm", "pzt"])
    targets = MarginThresholds(6.0, 35.0, 5.5) if targets is None else targets
    if not isinstance(targets, MarginThresholds):
        raise ValueError(f"targets: expected a MarginThresholds, got {type(targets).__name__}")
    meas = batch.measurement
    T = meas.sample_time if meas is not None and meas.sampled else None
    f_top = batch.freq_hz[-1]
    nyq = 0.5 / T if T is not None else f_top
    if crossover_hz is None:
        hi = 0.3 * nyq if T is not None else 0.25 * f_top
        crossover_hz = np.geomspace(10.0 * batch.freq_hz[0], hi, 20)
    fcs = as_finite_array(crossover_hz, "crossover_hz").ravel()
    if fcs.size == 0 or np.any(fcs <= 0) or np.any(fcs >= nyq):
        raise ValueError("crossover_hz: frequencies must be positive and below the Nyquist/top")
    ratios = as_finite_array(handoff_ratios, "handoff_ratios").ravel()
    if ratios.size == 0 or np.any(ratios <= 1):
        raise ValueError("handoff_ratios: each ratio f_c / f_h must be > 1")
    lps = as_finite_array(lowpass_ratios, "lowpass_ratios").ravel()
    if lps.size == 0 or np.any(lps <= 1):
        raise ValueError("lowpass_ratios: each ratio must be > 1")
    modes = _mode_table(fit)
    best, table = None, []
    for fc, r, lp in itertools.product(fcs, ratios, lps):
        fh = fc / r
        if fh <= batch.freq_hz[0]:
            continue
        K, notches, chk = _candidate(batch, modes, fc, fh, lp, targets, disturbances, T, nyq)
        ok = _meets(chk, targets)
        w = chk.worst
        score = w["three_sigma"] if disturbances else -fc
        table.append(
            {
                "crossover_hz": float(fc),
                "handoff_hz": float(fh),
                "lowpass_ratio": float(lp),
                "met": ok,
                "n_notches": len(notches),
                **w,
            }
        )
        # met first, then the score; an unmet one by its worst shortfall from the targets
        short = min(
            w["gain_margin_db"] - targets.gain_db,
            w["phase_margin_deg"] - targets.phase_deg,
            targets.sensitivity_db - w["max_sensitivity_db"],
        )
        key = (not ok, score if ok else -short)
        if best is None or key < best[0]:
            best = (key, K, fc, fh, notches, chk, ok)
    if best is None:
        raise ValueError("crossover_hz: no candidate hand-off frequency lies inside the band")
    _, K, fc, fh, notches, chk, ok = best
    if not ok:
        warnings.warn(
            "classical_design: no candidate meets the targets on every measured FRF; the "
            "returned one comes closest (see .candidates)",
            stacklevel=2,
        )
    K = Controller.from_statespace(K, 1, name="K_classical (u = +K y)")
    return ClassicalDesign(K, float(fc), float(fh), notches, chk, table, ok)
