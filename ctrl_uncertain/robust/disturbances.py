"""Disturbances of a track-following loop, as a drive engineer knows them (issue 15, item 4).

Where they enter (the signals of :mod:`ctrl_uncertain.robust.problem`)::

    e = G [u_vcm + f; u_pzt] + d          true position error (head − track), position unit
    y = e + n                             measured PES

* ``entry="position"`` — ``d``, at the position output: runout (NRRO), fan/windage
  excitation of the arm seen as position, in the data's position unit (the FRF's
  output unit, e.g. nm or m);
* ``entry="vcm"`` — ``f``, at the VCM input in the actuator's input unit (V): rotational
  vibration, windage torque.  An acceleration disturbance ``a`` (position unit/s², e.g.
  nm/s² for rotational vibration at the head) acts through the rigid body ``b/s²`` of the
  VCM, so it is the VCM-input equivalent ``f = a / b`` (:meth:`Disturbance.from_acceleration`,
  ``b`` from :func:`rigid_body_gain`);
* ``entry="noise"`` — ``n``, PES sensor noise, position unit.

Every stochastic disturbance is a continuous shaping filter ``H`` (one output, ``q``
inputs) driven by ``q`` independent unit-intensity white noises.  Its one-sided PSD per
Hz is ``Φ(f) = 2 Σ_j |H_j(j2πf)|²`` and its variance ``‖H‖₂²`` (eq. SF1 of
:mod:`ctrl_uncertain.robust.spectral`).  Build one from any python-control LTI system
(:meth:`Disturbance.from_lti`), from a measured PSD (:meth:`Disturbance.from_psd`, a
stable minimum-phase spectral factor), or as white sensor noise of a given PSD level
(:meth:`Disturbance.white_noise`).  Sensor noise may be white (a feedthrough); the others
must be strictly proper (finite variance).

Repeatable runout (RRO) is periodic, locked to the spindle: a
:class:`PeriodicDisturbance` holds its harmonic spectrum (peak amplitudes at multiples
of the spindle frequency).  Evaluators sum its harmonics exactly; for an H2 design it is
replaced by narrowband filters of the same power (:meth:`PeriodicDisturbance.narrowband`).

In discrete time (a design at the sample rate) a filter becomes its ZOH equivalent with
the inputs scaled by ``1/√T`` (:meth:`Disturbance.discrete_filter`): the convention of
:func:`~ctrl_uncertain.robust.track_following_problem`.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from .._validation import as_finite_array
from ..data.frf import FRFBatch
from ..reduction.h2 import h2_norm
from ..uncertainty.uss import UncertainStateSpace
from .spectral import fit_spectral_factor, psd_of

__all__ = [
    "Disturbance",
    "PeriodicDisturbance",
    "rigid_body_gain",
]

ENTRIES = ("position", "vcm", "noise")
_TWO_PI = 2.0 * np.pi


def _as_statespace(sys, name: str) -> control.StateSpace:
    if isinstance(sys, control.TransferFunction):
        sys = control.ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise ValueError(
            f"{name}: expected a python-control StateSpace, TransferFunction or "
            f"FrequencyResponseData, got {type(sys).__name__}"
        )
    if sys.isdtime(strict=True):
        raise ValueError(f"{name}: expected a continuous-time system (dt = 0), got dt = {sys.dt}")
    if sys.noutputs != 1 or sys.ninputs < 1:
        raise ValueError(f"{name}: expected one output and at least one input")
    for m in (sys.A, sys.B, sys.C, sys.D):
        if not np.all(np.isfinite(m)):
            raise ValueError(f"{name}: non-finite matrix entries")
    return control.ss(sys.A, sys.B, sys.C, sys.D)


@dataclass(frozen=True, eq=False)
class Disturbance:
    """A stochastic disturbance: a shaping filter driven by unit-intensity white noise.

    See the module docstring for the entries and units.

    Parameters
    ----------
    name : str
        Label (exogenous inputs of the H2 problem are named ``w_<name>``).
    entry : {"position", "vcm", "noise"}
        Where it enters: the position output, the VCM input, or the PES sensor.
    filter : control.StateSpace
        Continuous shaping filter, one output, stable; strictly proper unless
        ``entry="noise"``.  Several inputs are independent unit white noises.
    unit : str, optional
        Unit of the signal (documentation and printing): the data's position unit for
        ``position`` and ``noise``, the VCM input unit (V) for ``vcm``.

    Raises
    ------
    ValueError
        If the entry is unknown, the filter is not a stable continuous single-output
        system, or it has a feedthrough outside the sensor noise.

    Examples
    --------
    >>> import control
    >>> d = Disturbance("runout", "position", control.ss(control.tf([2e3], [1.0, 2e3])),
    ...                 unit="nm")
    >>> round(d.variance, 6)        # ‖k a/(s + a)‖₂² = a / 2 for k = 1
    1000.0
    """

    name: str
    entry: str
    filter: control.StateSpace
    unit: str = "pu"

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: expected a non-empty string, got {self.name!r}")
        if self.entry not in ENTRIES:
            raise ValueError(f"entry: expected one of {ENTRIES}, got {self.entry!r}")
        sys = _as_statespace(self.filter, "filter")
        poles = sys.poles()
        if poles.size and np.max(poles.real) >= 0:
            raise ValueError(
                f"filter: must be stable, has a pole at {poles[np.argmax(poles.real)]}"
            )
        if self.entry != "noise" and np.any(np.asarray(sys.D) != 0):
            raise ValueError(
                f"filter: a {self.entry!r} disturbance must be strictly proper (finite "
                "variance); only sensor noise may be white"
            )
        object.__setattr__(self, "filter", sys)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_lti(cls, sys, entry: str, name: str | None = None, unit: str = "pu", **fit):
        """A disturbance from any python-control LTI model.

        Parameters
        ----------
        sys : control.StateSpace, control.TransferFunction or control.FrequencyResponseData
            The shaping filter (driven by unit-intensity white noise).  An FRD is taken
            as an amplitude spectrum ``|H(jω)|`` and fitted (:func:`fit_spectral_factor`
            on ``2|H|²``).
        entry : {"position", "vcm", "noise"}
            Where it enters.
        name : str, optional
            Label; default ``entry``.
        unit : str, optional
            Signal unit.
        **fit
            Passed to :func:`~ctrl_uncertain.robust.fit_spectral_factor` for an FRD.

        Returns
        -------
        Disturbance
            The disturbance.

        Raises
        ------
        ValueError
            See the class.
        """
        if isinstance(sys, control.FrequencyResponseData):
            mag = np.abs(np.asarray(sys.frdata))
            if mag.shape[0] != 1:
                raise ValueError("sys: the FRD must have one output")
            f = np.asarray(sys.omega, float) / _TWO_PI
            fit.setdefault("relative_degree", 0 if entry == "noise" else 1)
            sys = fit_spectral_factor(f, 2.0 * np.sum(mag[0] ** 2, axis=0), **fit).sys
        return cls(name or entry, entry, sys, unit)

    @classmethod
    def from_psd(
        cls,
        f_hz,
        psd,
        entry: str,
        name: str | None = None,
        unit: str = "pu",
        order: int | None = None,
        relative_degree: int | None = None,
    ):
        """A disturbance from a measured one-sided PSD (a fitted spectral factor).

        Parameters
        ----------
        f_hz : array_like
            Frequencies in Hz (positive, increasing).
        psd : array_like
            One-sided PSD per Hz, in unit²/Hz.
        entry : {"position", "vcm", "noise"}
            Where it enters.
        name : str, optional
            Label; default ``entry``.
        unit : str, optional
            Signal unit.
        order : int, optional
            Number of poles of the factor (default: information criterion).
        relative_degree : int, optional
            Poles minus zeros; default 0 for sensor noise, 1 otherwise.

        Returns
        -------
        Disturbance
            The disturbance; its ``filter`` is the fitted factor.

        Raises
        ------
        ValueError
            See :func:`~ctrl_uncertain.robust.fit_spectral_factor` and the class.
        """
        if relative_degree is None:
            relative_degree = 0 if entry == "noise" else 1
        fit = fit_spectral_factor(f_hz, psd, order, relative_degree=relative_degree)
        return cls(name or entry, entry, fit.sys, unit)

    @classmethod
    def white_noise(cls, psd_level: float, name: str = "noise", unit: str = "pu"):
        """White PES sensor noise of a one-sided PSD level.

        Parameters
        ----------
        psd_level : float
            One-sided PSD in unit²/Hz (> 0); at sample time ``T`` the noise variance
            per sample is ``psd_level / (2T)`` (white up to the Nyquist frequency).
        name : str, optional
            Label.
        unit : str, optional
            Position unit.

        Returns
        -------
        Disturbance
            ``entry="noise"``, filter ``D = √(psd_level / 2)``.

        Raises
        ------
        ValueError
            If the level is not positive.
        """
        if not (np.isfinite(psd_level) and psd_level > 0):
            raise ValueError(f"psd_level: must be positive, got {psd_level}")
        gain = np.sqrt(psd_level / 2.0)
        sys = control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[gain]])
        return cls(name, "noise", sys, unit)

    @classmethod
    def from_acceleration(cls, acceleration, rigid_gain: float, name: str = "rv"):
        """A VCM-input disturbance from an acceleration disturbance (rotational vibration).

        Parameters
        ----------
        acceleration : Disturbance or control LTI
            The acceleration at the head, in position unit/s² (e.g. nm/s²), as a
            shaping filter (any entry; its filter is used).
        rigid_gain : float
            Rigid-body gain ``b`` of the VCM path, ``G_vcm ≈ b/s²`` (position unit per
            V·s²; :func:`rigid_body_gain`).
        name : str, optional
            Label.

        Returns
        -------
        Disturbance
            ``entry="vcm"`` with filter ``H_a / b``, unit V: ``G_vcm f ≈ a/s²``.

        Raises
        ------
        ValueError
            If ``rigid_gain`` is zero or not finite.
        """
        if not (np.isfinite(rigid_gain) and rigid_gain != 0):
            raise ValueError(f"rigid_gain: must be finite and non-zero, got {rigid_gain}")
        h = acceleration.filter if isinstance(acceleration, Disturbance) else acceleration
        h = _as_statespace(h, "acceleration")
        sys = control.ss(h.A, h.B, np.asarray(h.C) / rigid_gain, np.asarray(h.D) / rigid_gain)
        return cls(name, "vcm", sys, "V")

    # ---------------------------------------------------------------------- properties
    @property
    def n_inputs(self) -> int:
        """Number of unit white-noise inputs of the filter."""
        return self.filter.ninputs

    @property
    def variance(self) -> float:
        """``‖H‖₂²`` in unit² (``inf`` for white sensor noise in continuous time)."""
        sys = self.filter
        if np.any(np.asarray(sys.D) != 0):
            return float("inf")
        if sys.nstates == 0:
            return 0.0
        return float(h2_norm(sys) ** 2)

    def psd(self, f_hz) -> np.ndarray:
        """One-sided PSD per Hz at ``f_hz`` (eq. SF1), unit²/Hz.

        Parameters
        ----------
        f_hz : array_like
            Frequencies in Hz.

        Returns
        -------
        numpy.ndarray
            ``2 Σ_j |H_j(j2πf)|²``.
        """
        return psd_of(self.filter, f_hz)

    def discrete_filter(self, Ts: float) -> control.StateSpace:
        """ZOH equivalent at ``Ts`` with inputs scaled by ``1/√Ts`` (module docstring).

        Parameters
        ----------
        Ts : float
            Sample time in s.

        Returns
        -------
        control.StateSpace
            Discrete filter driven by unit-variance white sequences.  Entries of
            ``e^{A Ts}`` below rounding (``eps`` times its largest) are zero: a filter
            pole far above the Nyquist frequency (a PSD fit's, say) gives ``e^{−λ Ts}``
            of 1e-137, which no computation resolves and which misleads the balancing
            of the H2 problem (its nominal controller then diverges).
        """
        if not (np.isfinite(Ts) and Ts > 0):
            raise ValueError(f"Ts: must be positive, got {Ts}")
        h = control.c2d(self.filter, float(Ts), method="zoh")
        A = np.array(h.A, dtype=float)
        if A.size:
            A[np.abs(A) < np.finfo(float).eps * np.abs(A).max()] = 0.0
        return control.ss(A, h.B, h.C, h.D, h.dt) * (1.0 / np.sqrt(float(Ts)))


@dataclass(frozen=True, eq=False)
class PeriodicDisturbance:
    """Repeatable runout: a periodic disturbance locked to the spindle.

    ``d(t) = Σ_h a_h cos(2π h f_spin t + φ_h)``; the phases do not change a
    time-averaged variance (as long as no two harmonics alias onto each other at the
    sample rate; the evaluators check), so they are not stored.

    Parameters
    ----------
    spindle_hz : float
        Spindle (rotation) frequency in Hz.
    amplitudes : array_like
        Peak amplitude of each harmonic, in the signal unit (position unit for
        ``entry="position"``, V for ``"vcm"``).
    harmonics : array_like of int, optional
        Harmonic numbers of ``amplitudes``; default ``1 … len(amplitudes)``.
    entry : {"position", "vcm"}, optional
        Where it enters (default the position output).
    name : str, optional
        Label.
    unit : str, optional
        Signal unit.
    bandwidth : float, optional
        Damping ratio ζ of the narrowband filters standing for each line in an H2
        design (:meth:`narrowband`); does not affect evaluations.

    Raises
    ------
    ValueError
        If a value is invalid (non-positive spindle frequency, negative amplitudes,
        harmonics not positive integers of the same length, unknown entry).

    Examples
    --------
    >>> rro = PeriodicDisturbance(120.0, [3.0, 1.0], unit="nm")
    >>> rro.frequencies_hz.tolist(), rro.variance
    ([120.0, 240.0], 5.0)
    """

    spindle_hz: float
    amplitudes: np.ndarray
    harmonics: np.ndarray | None = None
    entry: str = "position"
    name: str = "rro"
    unit: str = "pu"
    bandwidth: float = 0.01

    def __post_init__(self):
        if not (np.isfinite(self.spindle_hz) and self.spindle_hz > 0):
            raise ValueError(f"spindle_hz: must be positive, got {self.spindle_hz}")
        amp = as_finite_array(self.amplitudes, "amplitudes").ravel()
        if amp.size == 0 or np.any(amp < 0):
            raise ValueError("amplitudes: expected non-negative peak amplitudes")
        h = np.arange(1, amp.size + 1) if self.harmonics is None else np.asarray(self.harmonics)
        if h.shape != amp.shape or not np.all(h == np.round(h)) or np.any(h < 1):
            raise ValueError("harmonics: expected positive integers, one per amplitude")
        if len(set(h.tolist())) != h.size:
            raise ValueError("harmonics: repeated harmonic numbers")
        if self.entry not in ("position", "vcm"):
            raise ValueError(f"entry: expected 'position' or 'vcm', got {self.entry!r}")
        if not (np.isfinite(self.bandwidth) and 0 < self.bandwidth < 1):
            raise ValueError(
                f"bandwidth: expected a damping ratio in (0, 1), got {self.bandwidth}"
            )
        object.__setattr__(self, "amplitudes", amp)
        object.__setattr__(self, "harmonics", h.astype(int))

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Frequencies of the harmonics in Hz."""
        return self.spindle_hz * self.harmonics.astype(float)

    @property
    def variance(self) -> float:
        """Time-averaged mean square ``Σ a_h² / 2`` (unit²)."""
        return float(np.sum(self.amplitudes**2) / 2.0)

    def narrowband(self) -> Disturbance:
        """Narrowband stand-in for an H2 design: one resonator per harmonic, same power.

        Each line ``a cos(ω_h t)`` becomes ``c s / (s² + 2ζω_h s + ω_h²)`` driven by its
        own unit white noise, with ``c = a √(2ζω_h)`` so that its variance
        ``c² / (4ζω_h)`` equals ``a²/2`` (ζ = :attr:`bandwidth`).

        Returns
        -------
        Disturbance
            Filter with one input per harmonic, the same entry and unit.
        """
        zeta = self.bandwidth
        a_blocks, b_cols, c_rows = [], [], []
        for k, (a, f) in enumerate(zip(self.amplitudes, self.frequencies_hz, strict=True)):
            w = _TWO_PI * f
            c = a * np.sqrt(2.0 * zeta * w)
            a_blocks.append(np.array([[0.0, 1.0], [-(w**2), -2.0 * zeta * w]]))
            col = np.zeros((2 * self.amplitudes.size, 1))
            col[2 * k + 1, 0] = 1.0
            b_cols.append(col)
            c_rows.append([0.0, c])  # x = (q, q̇), output c q̇: c s / den
        A = sla.block_diag(*a_blocks)
        B = np.hstack(b_cols)
        C = np.array(c_rows).reshape(1, -1)
        D = np.zeros((1, self.amplitudes.size))
        return Disturbance(self.name, self.entry, control.ss(A, B, C, D), self.unit)


def _vcm_index(labels, n_inputs: int) -> int:
    labels = list(labels)
    if "vcm" in labels:
        return labels.index("vcm")
    if n_inputs < 1:
        raise ValueError("plant: no input")
    return 0


def rigid_body_gain(plant) -> float | np.ndarray:
    """Rigid-body gain ``b`` of the VCM path, ``G_vcm(s) ≈ b / s²`` at low frequency.

    Parameters
    ----------
    plant : control.StateSpace, UncertainStateSpace or FRFBatch
        A model (its VCM input: labelled ``"vcm"``, else the first) or measured data.
        For a model, ``b = lim s² G_vcm(s)`` (evaluated a decade and a half below the
        lowest non-zero pole, where the flexible modes' static compliance is a relative
        ``(ω/ω₁)²`` below 1e-3).  For data, per plant the least-squares fit of
        ``−ω² F = b − c ω²`` (rigid body plus the flexible modes' static compliance,
        findings.md) over the lowest octave of the grid, after removing the known
        delay and the hold's half-sample lag.

    Returns
    -------
    float or numpy.ndarray
        ``b`` (position unit per V·s²); one per plant for an :class:`FRFBatch`.

    Raises
    ------
    ValueError
        If the model has no double pole at the origin on the VCM path (``s² G`` does not
        converge), or the input is of another type.

    Examples
    --------
    >>> import control
    >>> g = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [2e9]], [[1.0, 0.0]], [[0.0]])
    >>> print(f"{rigid_body_gain(g):.6g}")
    2e+09
    """
    if isinstance(plant, FRFBatch):
        j = _vcm_index(plant.inputs, plant.n_inputs)
        w = plant.omega
        sel = w <= 2.0 * w[0]
        if np.count_nonzero(sel) < 3:
            sel = np.arange(w.size) < 3
        m = plant.measurement
        lag = 0.0 if m is None else m.delay + (0.0 if m.hold_time is None else m.hold_time / 2)
        F = plant.frf[:, 0, j, :][:, sel] * np.exp(1j * w[sel] * lag)
        y = (-(w[sel] ** 2) * F).real
        M = np.stack([np.ones(w[sel].size), -(w[sel] ** 2)], axis=1)
        coef, *_ = np.linalg.lstsq(M, y.T, rcond=None)
        return coef[0]
    if isinstance(plant, UncertainStateSpace):
        plant = plant.nominal
    if isinstance(plant, control.TransferFunction):
        plant = control.ss(plant)
    if not isinstance(plant, control.StateSpace):
        raise ValueError(
            f"plant: expected a StateSpace, UncertainStateSpace or FRFBatch, got "
            f"{type(plant).__name__}"
        )
    if not plant.isctime(strict=True):
        raise ValueError("plant: expected a continuous-time model")
    j = _vcm_index(plant.input_labels, plant.ninputs)
    ev = np.abs(np.linalg.eigvals(np.asarray(plant.A, float)))
    nz = ev[ev > 1e-8 * max(ev.max(initial=0.0), 1.0)]
    w = (nz.min() if nz.size else 1.0) * 10**-1.5
    shape = (plant.noutputs, plant.ninputs)
    vals = [-(x**2) * np.asarray(plant(1j * x)).reshape(shape)[0, j] for x in (w, w / 10)]
    if not np.isfinite(vals[0]) or abs(vals[0] - vals[1]) > 1e-2 * abs(vals[1]):
        raise ValueError("plant: the VCM path has no rigid-body double integrator (s² G diverges)")
    return float(np.real(vals[1]))
