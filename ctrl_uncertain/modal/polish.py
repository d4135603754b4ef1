"""Joint least-squares polish of all modes of one plant (beyond the paper).

The circle fit is a local, one-mode-at-a-time estimator: its errors are biases
from the modes next to each band and from modes outside the data
(notes/findings.md). The polish fits every listed mode at once,

    F_ij(jω) ≈ Σ_k b_ij,k / (s² + 2ζ_k ωn_k s + ωn_k²) + Σ_n (a_n s + c_n) / d_n(s) + D_ij,

weighted by 1/|F| (the noise is relative, so this is close to maximum
likelihood), started from the circle-fit values. The nonlinear unknowns are the
ωn and ζ of the listed modes (shared across channels when fused) and of a few
nuisance pole pairs per channel standing in for unlisted modes (the nominal
fit's extra poles, and pairs above the band); the modal constants, the nuisance
numerators and D enter linearly and are eliminated by variable projection
(Golub & Pereyra): for given poles they are the weighted linear least-squares
solution, so the optimiser only sees the pole parameters.

Sampled data (``sample_time=T``): the data are the zero-order-hold (ZOH)
discretisation of the continuous plant, ``F(e^{jωT})``, and every basis term is
replaced by its exact ZOH image, so the fitted parameters are still those of the
CONTINUOUS modes. With ``σ = ζωn``, ``ωd = ωn √(1 − ζ²)`` (imaginary for ζ > 1,
where cos/sin become cosh/sinh), ``a = e^{−σT}``, the poles ``z = e^{λT}`` give

    den_T(z) = z² − 2a cos(ωd T) z + a²,                                   (Z1)
    ZOH[1/den(s)]  = (n1 z + n0) / den_T(z),                               (Z2)
        n1 = [1 − a (cos ωdT + (σ/ωd) sin ωdT)] / ωn²,
        n0 = [a² − a (cos ωdT − (σ/ωd) sin ωdT)] / ωn²,
    ZOH[s/den(s)]  = a (sin ωdT / ωd) (z − 1) / den_T(z),                  (Z3)
    ZOH[1/s²]      = T² (z + 1) / (2 (z − 1)²),                            (Z4)

from ``G_d(z) = (1 − z⁻¹) Z{L⁻¹[G(s)/s](kT)}`` by partial fractions (a constant
D is unchanged). All are linear in the modal constant, so the variable
projection keeps its structure; a nuisance pair ``(a s + b)/den(s)`` becomes the
general strictly proper ``(α z + β)/den_T(z)`` (Z2, Z3 span it), which also
stands in for modes above the Nyquist frequency (aliased).

A computation delay τ = d h + ε of the held input (``known_delay``, removed from the
data as ``F e^{jωτ}``): with ε = 0 the images above are exact; with 0 < ε < h every
term is replaced by its exactly sampled image with the delay inside the hold, and D by
``D z^{ε/h − 1}`` (eq. ZD of :mod:`ctrl_uncertain.modal_sum`, from eq. M1 of
:mod:`ctrl_uncertain.data.measurement`), still linear in the modal constants.

A multirate hold (``hold_divisions=N``, eq. M2 of :mod:`ctrl_uncertain.data.measurement`):
the data are the ZOH discretisation at the hold time ``h = T/N`` evaluated at
``z = e^{jωh}``, so eqs. Z1–Z4 hold with T replaced by h; the data must still lie
below the output Nyquist frequency π/T.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._validation import check_positive_int
from ..modal_sum import zoh_basis, zoh_mode_coefficients
from ..zoh_delay import delay_fraction
from ._varpro import VarPro, levenberg_marquardt

__all__ = ["ModeGroup", "PolishResult", "polish_plant", "zoh_mode_coefficients", "zoh_basis"]


@dataclass(frozen=True)
class ModeGroup:
    """One set of poles shared by some channels.

    Parameters
    ----------
    channels : tuple of (int, int)
        (output, input) indices where the term appears.
    wn : float
        Starting natural frequency, rad/s (0 for rigid).
    zeta : float
        Starting damping ratio (0 for rigid).
    kind : {"resonant", "rigid", "nuisance"}
        A listed mode (``b/den``), a rigid body (``b/s²``) or a nuisance pair
        (``(a s + b)/den``).
    complex_channels : tuple of (int, int), optional
        Channels on which a listed mode's numerator is ``a s + b`` (a complex residue:
        non-proportional damping), with b its modal constant.
    """

    channels: tuple[tuple[int, int], ...]
    wn: float
    zeta: float
    kind: str = "resonant"
    complex_channels: tuple[tuple[int, int], ...] = ()


@dataclass(frozen=True)
class PolishResult:
    """Outcome of :func:`polish_plant`.

    Parameters
    ----------
    wn, zeta : ndarray, shape (n_groups,)
        Final poles of every group (0 for rigid groups).
    coefficients : list of dict
        Per group, channel → coefficients (``b`` for modes, ``(a, b)`` for nuisance).
    feedthrough : ndarray, shape (ny, nu)
        Fitted constant per channel (0 where no channel is fitted).
    cost : float
        Final weighted sum of squares.
    initial_cost : float
        Weighted sum of squares at the start.
    n_evaluations : int
        Residual evaluations used.
    delay : float, optional
        Estimated pure delay τ in s (the model is ``G(s) e^{-sτ}``), 0 when not fitted.
    """

    wn: np.ndarray
    zeta: np.ndarray
    coefficients: list
    feedthrough: np.ndarray
    cost: float
    initial_cost: float
    n_evaluations: int
    delay: float = 0.0


def _result(problem: VarPro, x, cost, initial_cost, nfev) -> PolishResult:
    """Physical poles and coefficients from the scaled parameters (undo s̃ = s/ω_s)."""
    _, _, _, solutions = problem.evaluate(x, jacobian=False)
    wn, zeta = problem.unpack(x)
    ny = 1 + max(c[0] for c in problem.channels)
    nu = 1 + max(c[1] for c in problem.channels)
    coefficients = [dict() for _ in problem.groups]
    feedthrough = np.zeros((ny, nu))
    sc = problem.scale
    for c, (parts, coef) in solutions.items():
        for (k, part), value in zip(parts, coef, strict=True):
            if k is None:
                feedthrough[c] = value
                continue
            # b/(s̃² + …) = ω_s² b/(s² + …); a s̃/(…) = ω_s a s/(…)
            factor = sc**2 if part == "b" else sc
            if problem.groups[k].kind == "nuisance" or c in problem.groups[k].complex_channels:
                a, b = coefficients[k].get(c, (0.0, 0.0))
                coefficients[k][c] = (value * factor, b) if part == "a" else (a, value * factor)
            else:
                coefficients[k][c] = value * factor
    delay = float(x[-1] / sc) if problem.delay else 0.0
    return PolishResult(wn * sc, zeta, coefficients, feedthrough, cost, initial_cost, nfev, delay)


def polish_plant(
    omega,
    frf,
    groups: Sequence[ModeGroup],
    *,
    channels=None,
    delay: bool = False,
    sample_time: float | None = None,
    hold_divisions: int = 1,
    known_delay: float = 0.0,
    noise=None,
    max_nfev: int | None = 200,
    xtol: float = 1e-10,
) -> PolishResult:
    """Joint weighted least-squares fit of every mode of one plant (variable projection).

    Parameters
    ----------
    omega : ndarray, shape (L,)
        Frequencies, rad/s.
    frf : ndarray, shape (ny, nu, L)
        Measured response of one plant.
    groups : sequence of ModeGroup
        Listed modes, rigid-body terms and nuisance pairs with starting values.
    channels : sequence of (int, int), optional
        Channels to fit (default: every channel used by a group).
    delay : bool, optional
        Also fit a pure delay τ common to every channel (model ``G(s) e^{-sτ}``):
        a measurement delay then does not bias the modes, and τ is reported.
    sample_time : float, optional
        Sample time T (s) of sampled data: the data are modelled as the exact ZOH
        discretisation of the continuous modal sum (eqs. Z1–Z4 of this module),
        and the returned poles and coefficients are still the CONTINUOUS ones
        (ωn, ζ, modal constants, nuisance ``(a s + b)/den``). Frequencies must
        lie below the Nyquist frequency π/T. Default None: continuous data.
    hold_divisions : int, optional
        DAC updates per sample N ≥ 1 (a multirate hold, eq. M2 of
        :mod:`ctrl_uncertain.data.measurement`): the basis is the ZOH at ``h = T/N``
        evaluated at ``z = e^{jωh}``; the Nyquist limit stays π/T. Default 1
        (plain ZOH); ignored without ``sample_time``.
    known_delay : float, optional
        Sampled data: the computation delay τ ≥ 0 (s) of the held input that was removed
        from ``frf`` (``F e^{jωτ}``, as :func:`~ctrl_uncertain.fit_modal` does with
        ``batch.measurement.delay``). Its fraction of a hold period enters the basis
        (eq. ZD); a whole number of hold periods changes nothing. Default 0; ignored
        without ``sample_time``.
    noise : dict, optional
        Channel → relative noise level σ_c: the weights become ``1/(σ_c |F|)`` and the
        costs are χ² (maximum likelihood for relative Gaussian noise). Default: ``1/|F|``.
    max_nfev : int, optional
        Limit on residual evaluations. A fit that converges needs 10–40 on HDD-like
        data; one whose model form misses the data (see the misfit warning of
        :func:`~ctrl_uncertain.fit_modal`) can crawl, hence the cap. None: no cap.
    xtol : float, optional
        Relative cost decrease (and step, in log units) below which the optimiser stops.

    Returns
    -------
    PolishResult
        Final poles, linear coefficients, feedthrough and costs.

    Raises
    ------
    ValueError
        If a group has no channel or a starting pole is not positive, or
        ``sample_time`` is not positive or the data reach the Nyquist frequency,
        ``hold_divisions`` is not an integer ≥ 1 or ``known_delay`` is negative.
    """
    groups = list(groups)
    omega = np.asarray(omega, float)
    hold_divisions = check_positive_int(hold_divisions, "hold_divisions")
    hold_time = None
    if sample_time is not None:
        sample_time = float(sample_time)
        if not (np.isfinite(sample_time) and sample_time > 0):
            raise ValueError(f"sample_time: must be positive and finite, got {sample_time}")
        if omega[-1] >= np.pi / sample_time:
            raise ValueError(
                f"sample_time: data reach {omega[-1]:g} rad/s, not below the Nyquist "
                f"frequency {np.pi / sample_time:g} rad/s"
            )
        hold_time = sample_time / hold_divisions
    known_delay = float(known_delay)
    if not (np.isfinite(known_delay) and known_delay >= 0):
        raise ValueError(f"known_delay: must be finite and non-negative, got {known_delay!r}")
    fraction = delay_fraction(hold_time, known_delay)
    for k, g in enumerate(groups):
        if not g.channels:
            raise ValueError(f"groups[{k}]: a group needs at least one channel")
        if g.kind != "rigid" and not (g.wn > 0 and g.zeta > 0):
            raise ValueError(f"groups[{k}]: starting wn and zeta must be positive")
    if channels is None:
        channels = sorted({c for g in groups for c in g.channels})
    problem = VarPro(omega, np.asarray(frf), groups, channels, noise, delay, hold_time, fraction)
    x0 = problem.pack()
    if x0.size == 0:
        cost = problem.evaluate(x0, jacobian=False)[0]
        return _result(problem, x0, cost, cost, 1)
    n = len(problem.free)
    # listed modes may move ±30 % in ωn; damping up to 2 (nuisance pairs may be overdamped:
    # up to twice their start) and down to a half-power width of one line spacing, the
    # narrowest resonance the grid resolves (a narrower pole only fits one line's noise);
    # a delay of at most a few periods of the top frequency
    zmax = np.array([max(2.0, 2.0 * groups[k].zeta) for k in problem.free])
    wn0 = np.exp(x0[:n]) * problem.scale
    spacing = np.interp(wn0, omega[1:], np.diff(omega))
    zmin = np.minimum(np.maximum(0.5 * spacing / wn0, 1e-5), 0.5 * np.exp(x0[n : 2 * n]))
    extra = [np.pi * 8] if delay else []
    lower = np.concatenate([x0[:n] - 0.3, np.log(zmin), -np.array(extra)])
    upper = np.concatenate([x0[:n] + 0.3, np.log(zmax), extra])
    x, cost, initial_cost, nfev = levenberg_marquardt(
        problem,
        x0,
        lower,
        upper,
        max_iter=max_nfev or 10**6,
        tol=xtol,
        unit=1.0 if noise else None,
    )
    return _result(problem, x, cost, initial_cost, nfev)
