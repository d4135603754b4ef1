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

A multirate hold (``hold_divisions=N``, eq. M2 of :mod:`ctrl_uncertain.data.measurement`):
the data are the ZOH discretisation at the hold time ``h = T/N`` evaluated at
``z = e^{jωh}``, so eqs. Z1–Z4 hold with T replaced by h; the data must still lie
below the output Nyquist frequency π/T.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from ..modal_sum import zoh_basis, zoh_mode_coefficients
from .._validation import check_positive_int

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
    """

    channels: tuple[tuple[int, int], ...]
    wn: float
    zeta: float
    kind: str = "resonant"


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


class _Problem:
    """Variable-projection residual of the joint fit (all frequencies at once)."""

    def __init__(self, omega, frf, groups, channels, delay=False, hold_time=None):
        self.scale = float(omega[-1])  # s/ω_max keeps every column O(1)
        self.s = 1j * omega / self.scale
        # sampled data: h̃ = h ω_s in the same scaled time unit, z = e^{jωh} = e^{s̃ h̃}
        # (h = T for a plain ZOH, T/N for a multirate hold, eq. M2)
        self.ts = None if hold_time is None else float(hold_time) * self.scale
        self.z = None if hold_time is None else np.exp(self.s * self.ts)
        self.groups = list(groups)
        self.channels = list(channels)
        self.data = {c: frf[c] for c in self.channels}
        self.weight = {c: 1.0 / np.maximum(np.abs(frf[c]), np.finfo(float).tiny) for c in channels}
        self.free = [k for k, g in enumerate(self.groups) if g.kind != "rigid"]
        self.delay = delay
        self.last = None

    def pack(self):
        wn = np.array([self.groups[k].wn for k in self.free]) / self.scale
        zeta = np.array([self.groups[k].zeta for k in self.free])
        return np.concatenate([np.log(wn), np.log(zeta), [0.0] if self.delay else []])

    def unpack(self, x):
        n = len(self.free)
        wn = np.zeros(len(self.groups))
        zeta = np.zeros(len(self.groups))
        wn[self.free] = np.exp(x[:n])
        zeta[self.free] = np.exp(x[n : 2 * n])
        return wn, zeta

    def _evaluate(self, x):
        """Projected residual and Kaufman's variable-projection Jacobian at ``x``."""
        if self.last is not None and np.array_equal(self.last[0], x):
            return self.last
        wn, zeta = self.unpack(x)
        s = self.s
        basis_b, basis_a, d_basis = self._basis(wn, zeta)
        n_free = len(self.free)
        position = {k: i for i, k in enumerate(self.free)}
        # a delay e^{-sτ} on the model is e^{+sτ} on the data; t = τ ω_s in s̃ units
        shift = np.exp(s * x[-1]) if self.delay else 1.0
        n_cols = 2 * n_free + int(self.delay)
        residuals, jacobians, solutions = [], [], {}
        for c in self.channels:
            cols, parts = [], []
            for k, g in enumerate(self.groups):
                if c not in g.channels:
                    continue
                if g.kind == "rigid":
                    cols.append(self._rigid())
                    parts.append((k, "b"))
                    continue
                cols.append(basis_b[k])
                parts.append((k, "b"))
                if g.kind == "nuisance":
                    cols.append(basis_a[k])
                    parts.append((k, "a"))
            w = self.weight[c]
            basis = np.column_stack(cols + [np.ones_like(s)]) * w[:, None]
            rows = np.concatenate([basis.real, basis.imag])
            shifted = self.data[c] * w * shift
            rhs = np.concatenate([shifted.real, shifted.imag])
            norms = np.linalg.norm(rows, axis=0)
            norms[norms == 0] = 1.0
            q, r = np.linalg.qr(rows / norms)
            coef = np.linalg.solve(r, q.T @ rhs) / norms
            residual = rows @ coef - rhs
            # Kaufman (1975): J_k ≈ P⊥ (∂Φ/∂θ_k) c, with P⊥ = I − Q Qᵀ
            jac = np.zeros((rows.shape[0], n_cols))
            for (k, part), value in zip(parts, coef[:-1], strict=True):
                if k not in position:
                    continue
                for offset, key in ((0, "u"), (n_free, "v")):
                    dcol = value * d_basis[part, key][k] * w
                    jac[:, offset + position[k]] += np.concatenate([dcol.real, dcol.imag])
            if self.delay:
                # r = −P⊥ y(t) with y = F w e^{s̃ t}: ∂r/∂t = −P⊥ s̃ y (exact, not Kaufman)
                d_rhs = s * shifted
                jac[:, -1] = -np.concatenate([d_rhs.real, d_rhs.imag])
            jac -= q @ (q.T @ jac)
            residuals.append(residual)
            jacobians.append(jac)
            solutions[c] = (parts, coef)
        self.last = (
            x.copy(),
            np.concatenate(residuals),
            np.vstack(jacobians),
            wn,
            zeta,
            solutions,
        )
        return self.last

    def _rigid(self):
        """Rigid-body column: 1/s̃², or its ZOH image T̃²(z + 1)/(2(z − 1)²) (eq. Z4)."""
        if self.z is None:
            return 1.0 / self.s**2
        return self.ts**2 * (self.z + 1.0) / (2.0 * (self.z - 1.0) ** 2)

    def _basis(self, wn, zeta):
        """Columns 1/den, s/den (or their ZOH images) and their log-ωn / log-ζ derivatives."""
        s = self.s
        if self.z is None:
            den = s[None] ** 2 + 2 * (zeta * wn)[:, None] * s[None] + (wn**2)[:, None]
            inv_den = 1.0 / den
            # with u = log ωn, v = log ζ: ∂den/∂u = 2ζωn s + 2ωn², ∂den/∂v = 2ζωn s
            dd = {
                "u": 2 * (zeta * wn)[:, None] * s[None] + 2 * (wn**2)[:, None],
                "v": 2 * (zeta * wn)[:, None] * s[None],
            }
            d_basis = {}
            for key, d in dd.items():
                d_basis["b", key] = -d * inv_den**2
                d_basis["a", key] = -s[None] * d * inv_den**2
            return inv_den, s[None] * inv_den, d_basis
        # sampled: exact ZOH images (eqs. Z1-Z3); rigid groups (wn = 0) get a dummy pole
        live = wn > 0
        w_ = np.where(live, wn, 1.0)
        z_ = np.where(live, zeta, 0.5)
        h_b, h_a = zoh_basis(self.z, w_, z_, self.ts)
        # derivatives of the (scalar) coefficients by central differences in log space;
        # they only steer the optimiser (the solution is that of the exact residual)
        step = 1e-6
        d_basis = {}
        for key in ("u", "v"):
            fu = np.exp(step) if key == "u" else 1.0
            fv = np.exp(step) if key == "v" else 1.0
            hp_b, hp_a = zoh_basis(self.z, w_ * fu, z_ * fv, self.ts)
            hm_b, hm_a = zoh_basis(self.z, w_ / fu, z_ / fv, self.ts)
            d_basis["b", key] = (hp_b - hm_b) / (2 * step)
            d_basis["a", key] = (hp_a - hm_a) / (2 * step)
        return h_b, h_a, d_basis

    def residual(self, x):
        return self._evaluate(x)[1]

    def jacobian(self, x):
        return self._evaluate(x)[2]

    def result(self, x, cost, initial_cost, nfev):
        _, _, _, wn, zeta, solutions = self._evaluate(x)
        ny = 1 + max(c[0] for c in self.channels)
        nu = 1 + max(c[1] for c in self.channels)
        coefficients = [dict() for _ in self.groups]
        feedthrough = np.zeros((ny, nu))
        sc = self.scale
        for c, (parts, coef) in solutions.items():
            for (k, part), value in zip(parts, coef[:-1], strict=True):
                # undo s̃ = s/ω_s: b/(s̃² + …) = ω_s² b/(s² + …); a s̃/(…) = ω_s a s/(…)
                factor = sc**2 if part == "b" else sc
                if self.groups[k].kind == "nuisance":
                    a, b = coefficients[k].get(c, (0.0, 0.0))
                    coefficients[k][c] = (
                        (value * factor, b) if part == "a" else (a, value * factor)
                    )
                else:
                    coefficients[k][c] = value * factor
            feedthrough[c] = coef[-1]
        delay = float(x[-1] / sc) if self.delay else 0.0
        return PolishResult(
            wn * sc, zeta, coefficients, feedthrough, cost, initial_cost, nfev, delay
        )


def polish_plant(
    omega,
    frf,
    groups: Sequence[ModeGroup],
    *,
    channels=None,
    delay: bool = False,
    sample_time: float | None = None,
    hold_divisions: int = 1,
    max_nfev: int | None = 200,
    xtol: float = 1e-12,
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
    max_nfev : int, optional
        Limit on residual evaluations. A fit that converges needs 10–40 on HDD-like
        data; one whose model form misses the data (see the misfit warning of
        :func:`~ctrl_uncertain.fit_modal`) can crawl, hence the cap. None: no cap.
    xtol : float, optional
        Relative step tolerance of the optimiser.

    Returns
    -------
    PolishResult
        Final poles, linear coefficients, feedthrough and costs.

    Raises
    ------
    ValueError
        If a group has no channel or a starting pole is not positive, or
        ``sample_time`` is not positive or the data reach the Nyquist frequency,
        or ``hold_divisions`` is not an integer ≥ 1.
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
    for k, g in enumerate(groups):
        if not g.channels:
            raise ValueError(f"groups[{k}]: a group needs at least one channel")
        if g.kind != "rigid" and not (g.wn > 0 and g.zeta > 0):
            raise ValueError(f"groups[{k}]: starting wn and zeta must be positive")
    if channels is None:
        channels = sorted({c for g in groups for c in g.channels})
    problem = _Problem(omega, np.asarray(frf), groups, channels, delay, hold_time)
    x0 = problem.pack()
    r0 = problem.residual(x0)
    initial_cost = float(r0 @ r0)
    if x0.size == 0:
        return problem.result(x0, initial_cost, initial_cost, 1)
    n = len(problem.free)
    # listed modes may move ±30 % in ωn; damping between 1e-5 and 2 (nuisance may be overdamped);
    # a delay of at most a few periods of the top frequency
    extra = [np.pi * 8] if delay else []
    lower = np.concatenate([x0[:n] - 0.3, np.full(n, np.log(1e-5)), -np.array(extra)])
    upper = np.concatenate([x0[:n] + 0.3, np.full(n, np.log(2.0)), extra])
    x0 = np.clip(x0, lower + 1e-9, upper - 1e-9)
    sol = scipy.optimize.least_squares(
        problem.residual,
        x0,
        jac=problem.jacobian,
        bounds=(lower, upper),
        method="trf",
        x_scale="jac",
        xtol=xtol,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=max_nfev,
    )
    return problem.result(sol.x, float(2 * sol.cost), initial_cost, int(sol.nfev))
