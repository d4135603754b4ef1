"""How an FRF was measured: sample time, hold and delay (paper §III.B, Fig. 5).

The paper fits continuous-time models to data measured through a sampled-data
loop and observes that the pointwise refinement then adds spurious zeros near
the Nyquist frequency (Fig. 5 discussion, conclusion). A :class:`Measurement`
records the loop so that the identification can model it exactly: with sample
time T, a zero-order hold and a computation delay τ = dT + ε (d whole samples,
0 ≤ ε < T) on the held input, the measured response of a continuous plant
``G(s) = C (sI − A)⁻¹ B + D`` at the sample instants is (modified z-transform;
eq. DZ of :mod:`ctrl_uncertain.zoh_delay`)

    F(jω) = G_τ(e^{jωT}),                                                    (M1)
    G_τ(z) = z^{−d} [ C (zI − Φ)⁻¹ (Γ₀ + Γ₁ z⁻¹) + D z⁻¹ ]   (ε > 0),
    G_τ(z) = z^{−d} [ C (zI − Φ)⁻¹ Γ + D ]                   (ε = 0),

with ``Φ = e^{AT}``, ``Γ(t) = ∫₀ᵗ e^{As} ds B``, ``Γ = Γ(T)``, ``Γ₀ = Γ(T − ε)`` and
``Γ₁ = Γ(T) − Γ(T − ε)``. Over one sample the delayed held input holds the previous
value until ``kT + ε`` and the current one after it, which is why the fraction ε
enters the input matrices and not as a factor ``e^{−jωε}`` outside the hold: the
product ``G_zoh(e^{jωT}) e^{−jωτ}`` (the model before issue 15) is exact only when ε = 0,
and with ε > 0 it is wrong in every alias of the plant (for ε = T/2 the odd aliases
change sign). A continuous measurement (no sampling) is ``Measurement()``, for which
``F(jω) = G(jω) e^{−jωτ}``.

A multirate hold (``hold_divisions=N``): the DAC updates N times per sample, so
the plant input is held for ``h = T/N`` (a zero-order hold at the fast rate)
while the output is sampled at T. In the steady state of a tone generated at the
fast rate the fast-rate loop is LTI at rate h, and keeping every N-th output
sample does not change the tone's complex amplitude (``e^{jωmh}`` decimated is
``e^{jωkT}``), so

    F(jω) = G_{h,τ}(e^{jωh}),                                                (M2)

eq. M1 at the hold time h (the delay split as ``τ = d h + ε``, ``0 ≤ ε < h``). It is
valid below the output Nyquist frequency π/T (:attr:`Measurement.nyquist`; data
above it are aliased); N = 1 is eq. M1. Everything that models the hold (the ZOH
discretisation, the z-domain basis of the polish) uses h = :attr:`Measurement.hold_time`;
the valid band uses T.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass

import numpy as np

from ..zoh_delay import _augmented, _expm_scaled, _scaling, _zoh_parts, split_delay

__all__ = ["Measurement", "zoh_response"]

_HOLDS = ("zoh",)


@dataclass(frozen=True)
class Measurement:
    """Sampled-data measurement settings of an FRF (eqs. M1, M2 of this module).

    Parameters
    ----------
    sample_time : float or None, optional
        Sample time T in s of the loop that measured the FRF; None (default) for
        a continuous-time measurement.
    hold : {"zoh"}, optional
        Digital-to-analogue hold: ``"zoh"`` (zero-order hold), the only one; a
        multirate hold is a ZOH of ``sample_time / hold_divisions``.
    hold_divisions : int, optional
        Number N ≥ 1 of DAC updates per sample (default 1, a plain ZOH, eq. M1):
        the input is held for ``h = sample_time / N`` and the data are
        ``F = G_{h,τ}(e^{jωh})`` (eq. M2). A single-rate controller at T
        that holds each value for N fast steps is a ZOH at T, so a design at the
        sample rate (:mod:`ctrl_uncertain.uncertainty.discretize`) is unchanged.
    delay : float, optional
        Computation / transport delay τ in s of the held input, any multiple or
        fraction of the hold time: the data are the exactly sampled response
        ``G_{h,τ}(e^{jωh})`` of eqs. M1, M2 (for a continuous measurement
        ``G(jω) e^{−jωτ}``). Default 0.

    Raises
    ------
    ValueError
        If ``sample_time`` is not positive and finite, ``hold`` is not ``"zoh"``,
        ``hold_divisions`` is not an integer ≥ 1, or ``delay`` is not finite and
        non-negative (the message names the argument).

    Examples
    --------
    >>> import numpy as np
    >>> m = Measurement(sample_time=np.pi / 1.26e5, delay=np.pi / 2.52e5)
    >>> m.sampled, round(m.nyquist, 3)
    (True, 126000.0)
    >>> fast = Measurement(sample_time=4e-5, hold_divisions=4)
    >>> fast.hold_time
    1e-05
    >>> Measurement.from_json(m.to_json()) == m
    True
    """

    sample_time: float | None = None
    hold: str = "zoh"
    hold_divisions: int = 1
    delay: float = 0.0

    def __post_init__(self) -> None:
        ts = self.sample_time
        if ts is not None:
            if isinstance(ts, bool) or not isinstance(ts, (int, float, np.integer, np.floating)):
                raise ValueError(f"sample_time: expected a number in s or None, got {ts!r}")
            if not (math.isfinite(float(ts)) and float(ts) > 0):
                raise ValueError(f"sample_time: must be positive and finite, got {ts!r}")
            object.__setattr__(self, "sample_time", float(ts))
        if self.hold not in _HOLDS:
            raise ValueError(
                f"hold: only 'zoh' is supported (a multirate hold is 'zoh' with "
                f"hold_divisions > 1), got {self.hold!r}"
            )
        n = self.hold_divisions
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(
                f"hold_divisions: expected an integer >= 1 (DAC updates per sample), got {n!r}"
            )
        object.__setattr__(self, "hold_divisions", int(n))
        d = self.delay
        if isinstance(d, bool) or not isinstance(d, (int, float, np.integer, np.floating)):
            raise ValueError(f"delay: expected a number in s, got {d!r}")
        if not (math.isfinite(float(d)) and float(d) >= 0):
            raise ValueError(f"delay: must be finite and non-negative, got {d!r}")
        object.__setattr__(self, "delay", float(d))

    @property
    def sampled(self) -> bool:
        """True for a sampled-data measurement (``sample_time`` set)."""
        return self.sample_time is not None

    @property
    def hold_time(self) -> float | None:
        """Hold time h = T/N in s of the DAC (eq. M2); None for a continuous measurement."""
        return None if self.sample_time is None else self.sample_time / self.hold_divisions

    @property
    def delay_split(self) -> tuple[int, float]:
        """The delay split at the hold time, ``τ = d h + ε`` with ``0 ≤ ε < h`` (eq. M1).

        ``(d, ε)`` with d whole hold periods and ε in s (0 when τ is a multiple of h,
        to within ``1e-12 h``); ``(0, τ)`` for a continuous measurement.
        """
        if self.sample_time is None:
            return 0, self.delay
        return split_delay(self.hold_time, self.delay)

    @property
    def nyquist(self) -> float:
        """Nyquist frequency π/T in rad/s of the output sampling (``inf`` if continuous).

        Also with a multirate hold (eq. M2) the data are valid only below π/T.
        """
        return math.inf if self.sample_time is None else math.pi / self.sample_time

    def to_dict(self) -> dict:
        """Plain-dict form (JSON-serialisable).

        Returns
        -------
        dict
            ``{"sample_time", "hold", "hold_divisions", "delay"}``.
        """
        return asdict(self)

    def to_json(self) -> str:
        """Compact JSON form; floats are written with 17 digits (exact round trip).

        Returns
        -------
        str
            One line of JSON.
        """
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    @classmethod
    def from_dict(cls, doc: dict) -> Measurement:
        """Build from :meth:`to_dict` output.

        Parameters
        ----------
        doc : dict
            Fields; unknown keys are an error, missing ones take the defaults.

        Returns
        -------
        Measurement
            The settings.

        Raises
        ------
        ValueError
            If ``doc`` is not a dict, has unknown keys or invalid values.
        """
        if not isinstance(doc, dict):
            raise ValueError(f"doc: expected a dict, got {type(doc).__name__}")
        unknown = set(doc) - {"sample_time", "hold", "hold_divisions", "delay"}
        if unknown:
            raise ValueError(f"doc: unknown measurement field(s) {sorted(unknown)}")
        return cls(**doc)

    @classmethod
    def from_json(cls, text: str) -> Measurement:
        """Parse :meth:`to_json` output.

        Parameters
        ----------
        text : str
            JSON text.

        Returns
        -------
        Measurement
            The settings.

        Raises
        ------
        ValueError
            If the text is not valid JSON or holds invalid settings.
        """
        try:
            doc = json.loads(text)
        except (TypeError, json.JSONDecodeError) as exc:
            raise ValueError(f"text: not valid measurement JSON ({exc})") from exc
        return cls.from_dict(doc)


def zoh_response(sys, omega, measurement: Measurement) -> np.ndarray:
    """Response of a continuous model as measured (eqs. M1, M2 of this module).

    Parameters
    ----------
    sys : control.StateSpace
        Continuous-time model ``G``.
    omega : array_like, shape (L,)
        Frequencies in rad/s.
    measurement : Measurement
        How the data were measured; without ``sample_time`` this is
        ``G(jω) e^{−jωτ}``.

    Returns
    -------
    ndarray, shape (ny, nu, L)
        ``G_{h,τ}(e^{jωh})``, the exactly sampled response with the delay τ of the
        held input (eq. M1 at the hold time ``h = measurement.hold_time``: ``T/N``,
        ``T`` for a plain ZOH); for τ a multiple of h it is ``G_h(e^{jωh}) e^{−jωτ}``.

    Raises
    ------
    ValueError
        If ``sys`` is not a continuous-time state-space model or ``measurement``
        is not a :class:`Measurement`.
    """
    from .._validation import check_statespace

    check_statespace(sys, "sys")
    if not sys.isctime():
        raise ValueError("sys: zoh_response needs a continuous-time model")
    if not isinstance(measurement, Measurement):
        raise ValueError(f"measurement: expected a Measurement, got {type(measurement).__name__}")
    omega = np.asarray(omega, dtype=float)
    a, b, c, d = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    if measurement.sample_time is None:
        return _resolvent_response(1j * omega, a, b, c, d) * np.exp(
            -1j * omega * measurement.delay
        )
    h = measurement.hold_time
    whole, eps = measurement.delay_split
    n = a.shape[0]
    packed = np.block([[a, b], [c, d]])[None]
    aug = _augmented(packed, n)
    s = _scaling(aug[0], np.zeros((0,) + aug.shape[1:]))
    # Φ, Γ₀ = Γ(h − ε), Γ₁ = Γ(h) − Γ(h − ε) from exp([[A, B], [0, 0]] t) (eq. DZ)
    ex_h = _expm_scaled(aug, h, s)
    ex_0 = _expm_scaled(aug, h - eps, s) if eps > 0 else None
    phi, g0, g1 = (None if x is None else x[0] for x in _zoh_parts(ex_h, ex_0, n))
    z = np.exp(1j * omega * h)
    shift = np.exp(-1j * omega * (whole * h))  # z^{−d}
    if g1 is None:  # ε = 0: z^{−d} [C (zI − Φ)⁻¹ Γ + D]
        return _resolvent_response(z, phi, g0, c, d) * shift
    # ε > 0: z^{−d} [C (zI − Φ)⁻¹ (Γ₀ + Γ₁ z⁻¹) + D z⁻¹], one solve for both input matrices
    both = _resolvent_response(
        z, phi, np.hstack([g0, g1]), c, np.zeros((c.shape[0], 2 * b.shape[1]))
    )
    nu = b.shape[1]
    return (both[:, :nu] + (both[:, nu:] + d[..., None]) / z) * shift


def _resolvent_response(x, a, b, c, d) -> np.ndarray:
    """``C (xI − A)⁻¹ B + D`` at every point of ``x`` (stacked solve), shape (ny, nu, L)."""
    n = a.shape[0]
    if not n:
        return np.broadcast_to(d[..., None], d.shape + (x.size,)).astype(complex)
    res = np.linalg.solve(
        x[:, None, None] * np.eye(n) - a, np.broadcast_to(b, (x.size,) + b.shape)
    )
    return np.einsum("ik,lkj->ijl", c, res) + d[..., None]
