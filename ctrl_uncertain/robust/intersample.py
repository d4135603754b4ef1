"""Expected 3σ of the true continuous position of a sampled-data loop (issue 15, item 7).

The loop of :mod:`ctrl_uncertain.robust.sampled_loop`: a continuous full-order plant
behind a zero-order hold (optionally multirate) and a computation delay, a discrete
controller, continuous disturbances and sampled sensor noise.  The closed loop is
periodic with period ``T``; in steady state its covariance is periodic too, and the
expected mean square of the **continuous** position error is its average over a period.

Method (exact up to the quadrature of the period average)
---------------------------------------------------------
With ``a_k = [ξ(kT); x_K,k; ℓ_k; r_k]`` (continuous states at the sample, controller
states, the delay line of past commands, the sample's white sensor noise), everything in
a period is linear in ``a_k`` plus the continuous noise injected since ``kT``::

    y_k = Y a_k,   c_k = sign (C_K x_K + D_K y_k) = C_c a_k,   d_k = [c_k; ℓ_k] = D a_k,
    ξ(kT + s) = Θ(s) a_k + ν(s),    E ν(s) ν(s)ᵀ = W(s) = ∫₀ˢ e^{Ar} B_w B_wᵀ e^{Aᵀr} dr,
    Θ(s⁺) = e^{Aδ} Θ(s) + ∫₀^δ e^{Ar} dr B_u S_q D      (command held on piece q),

(``W`` by Van Loan's block exponential and the recursion ``W(s + δ) = e^{Aδ} W(s) e^{Aᵀδ}
+ W(δ)``).  The state at the next sample is ``χ_{k+1} = F a_k + [ν(T); 0; 0]``, so the
steady covariance solves the Stein equation ``Σ = F_χ Σ F_χᵀ + F_r R F_rᵀ + diag(W(T), 0)``
(balanced, :func:`scipy.linalg.solve_discrete_lyapunov`), and

    E e(kT + s)² = c(s) Σ_a c(s)ᵀ + C_e W(s) C_eᵀ,    c(s) = C_e Θ(s) + D_e S_q D,

averaged over ``[0, T)`` by Simpson's rule on a grid of ``n_grid`` points a period that
includes every switching instant of the hold (the integrand is smooth between them).
Each independent source (each disturbance) is solved on its own, which gives the
breakdown; the variances add.

RRO (periodic, :class:`~ctrl_uncertain.robust.PeriodicDisturbance`): for each harmonic
``x(t) = a e^{jωt}`` the steady response is ``a_k = A_h e^{jωkT}`` with
``A_h = (e^{jωT} I − F_χ)⁻¹ (F_r h_y + [g(T); 0; 0])`` (``g(s) = ∫₀ˢ e^{A(s−r)} b e^{jωr} dr``
by a complex block exponential), the continuous error is ``Re(E(s) e^{jωkT})`` with
``E(s) = c(s) [A_h; h_y] + C_e g(s) + h_e e^{jωs}``, whose time average is
``(1/T) ∫₀ᵀ |E(s)|²/2 ds``; harmonics add, provided no two of them alias onto each other
at the sample rate (``(ω_a ± ω_b) T ∉ 2πℤ``, checked, with a warning otherwise).

Reported: the RMS over time of the continuous position error and at the samples (the
PES as sampled, just before the update), per source, the PZT stroke, the commands, and
``3σ = 3 √(σ²_NRRO + RMS²_RRO)``.  Validated against
:func:`~ctrl_uncertain.robust.simulate_sampled_loop` (tests).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .._validation import check_positive_int
from .controller import _resolve_sign
from .sampled_loop import SampledLoop, build_loop, noise_gramian, zoh_blocks

__all__ = ["SampledPES", "sampled_pes"]


@dataclass(frozen=True)
class SampledPES:
    """Result of :func:`sampled_pes` (position unit of the disturbances).

    Parameters
    ----------
    stable : bool
        Spectral radius of the sampled closed loop below 1.
    spectral_radius : float
        That radius (the poles of plant, controller and delay line; the disturbance
        filters' and the stroke copy's own poles are stable by construction).
    variance : dict
        Per source name: time-averaged variance of the continuous position error.
    variance_samples : dict
        Per source name: variance at the samples.
    rro_mean_square : float
        Time average of the RRO part of the error squared (0 without RRO).
    rro_mean_square_samples : float
        The same at the samples.
    stroke_variance : float
        Time-averaged variance of the PZT stroke (NRRO and RRO), ``nan`` if not computed.
    command_variance : numpy.ndarray
        Variance of the VCM and PZT commands at the samples (NRRO).
    n_grid : int
        Quadrature points per period.
    notes : tuple of str, optional
        Warnings (RRO harmonics aliasing onto each other).

    Examples
    --------
    >>> r = SampledPES(True, 0.5, {"a": 4.0}, {"a": 1.0}, 0.0, 0.0, np.nan, np.zeros(2), 8)
    >>> r.three_sigma, r.three_sigma_samples
    (6.0, 3.0)
    """

    stable: bool
    spectral_radius: float
    variance: dict
    variance_samples: dict
    rro_mean_square: float
    rro_mean_square_samples: float
    stroke_variance: float
    command_variance: np.ndarray
    n_grid: int
    notes: tuple = field(default=())

    @property
    def sigma(self) -> float:
        """RMS of the NRRO position error over time."""
        return float(np.sqrt(sum(self.variance.values()))) if self.stable else np.inf

    @property
    def sigma_samples(self) -> float:
        """RMS of the NRRO position error at the samples."""
        return float(np.sqrt(sum(self.variance_samples.values()))) if self.stable else np.inf

    @property
    def three_sigma(self) -> float:
        """``3 √(σ² + RMS²_RRO)`` of the continuous position error (over time)."""
        if not self.stable:
            return np.inf
        return float(3.0 * np.sqrt(sum(self.variance.values()) + self.rro_mean_square))

    @property
    def three_sigma_samples(self) -> float:
        """The same at the samples only."""
        if not self.stable:
            return np.inf
        total = sum(self.variance_samples.values()) + self.rro_mean_square_samples
        return float(3.0 * np.sqrt(total))

    @property
    def stroke_three_sigma(self) -> float:
        """``3σ`` of the PZT stroke over time."""
        return float(3.0 * np.sqrt(self.stroke_variance)) if self.stable else np.inf


def _simpson(n_steps: int, delta: float) -> np.ndarray:
    w = np.ones(n_steps + 1)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    return w * delta / 3.0


@dataclass
class _Maps:
    """Linear maps of the period in ``a_k`` (module docstring) and the quadrature."""

    Y: np.ndarray
    Cc: np.ndarray
    D: np.ndarray
    F: np.ndarray
    rows_e: np.ndarray  # (G, dim a): c(s) at every grid point
    rows_s: np.ndarray
    weights: np.ndarray  # quadrature weights / T
    steps: list  # per piece: (n steps, e^{Aδ}, δ)
    row_samples: np.ndarray


def _maps(lp: SampledLoop, n_grid: int) -> _Maps:
    n, nK, nc, L = lp.n, lp.nK, lp.nc, lp.lags
    na = n + nK + L * nc + 1
    ik, il, ir = slice(n, n + nK), slice(n + nK, n + nK + L * nc), na - 1
    last = lp.last
    Y = np.zeros(na)
    Y[:n] = lp.Cy[0]
    # u(kT⁻): the last piece of period k − 1, one lag older seen from sample k
    Y[il] += lp.De[0] @ lp.select(last.lag + 1, last.step)[:, nc:]
    Y[ir] = 1.0
    Cc = np.zeros((nc, na))
    Cc[:, ik] = lp.CK
    Cc += np.outer(lp.DK[:, 0], Y)
    D = np.zeros(((1 + L) * nc, na))
    D[:nc] = Cc
    D[nc:, il] = np.eye(L * nc)
    Theta = np.zeros((n, na))
    Theta[:, :n] = np.eye(n)
    rows_e, rows_s, weights, steps = [], [], [], []
    for piece in lp.intervals:
        length = piece.stop - piece.start
        k = max(2, 2 * int(np.ceil(n_grid * length / lp.T / 2)))
        delta = length / k
        E, G = zoh_blocks(lp.A, lp.Bu, delta)
        U = lp.select(piece.lag, piece.step) @ D
        for i in range(k + 1):
            rows_e.append(lp.Ce @ Theta + lp.De @ U)
            rows_s.append(lp.Cs @ Theta + lp.Ds @ U)
            if i < k:
                Theta = E @ Theta + G @ U
        weights.append(_simpson(k, delta) / lp.T)
        steps.append((k, E, delta))
    F = np.zeros((na - 1, na))
    F[:n] = Theta
    F[ik, ik] = lp.AK
    F[ik] += np.outer(lp.BK[:, 0], Y)
    F[n + nK : n + nK + nc] = Cc
    if L > 1:
        F[n + nK + nc : n + nK + L * nc, il.start : il.start + (L - 1) * nc] = np.eye((L - 1) * nc)
    row_samples = Y.copy()  # e(kT⁻) = C_e ξ_k + D_e u(kT⁻): the PES without sensor noise
    row_samples[:n] = lp.Ce[0]
    row_samples[ir] = 0.0
    return _Maps(
        Y,
        Cc,
        D,
        F,
        np.vstack(rows_e),
        np.vstack(rows_s),
        np.concatenate(weights),
        steps,
        row_samples,
    )


def _stein(F: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``Σ = F Σ Fᵀ + Q`` on the balanced matrix, mapped back."""
    _, (d, _) = sla.matrix_balance(F, permute=False, separate=True)
    Fs = F / d[:, None] * d[None, :]
    Qs = Q / d[:, None] / d[None, :]
    X = sla.solve_discrete_lyapunov(Fs, Qs)
    X = 0.5 * (X + X.T) * d[:, None] * d[None, :]
    return X


def _noise_along(lp: SampledLoop, mp: _Maps, Bw: np.ndarray):
    """``C_e W(s) C_eᵀ``, ``C_s W(s) C_sᵀ`` on the grid and ``W(T)`` for one source."""
    n = lp.n
    W = np.zeros((n, n))
    we, ws = [], []
    for k, E, delta in mp.steps:
        Wd = noise_gramian(lp.A, Bw, delta) if Bw.shape[1] else np.zeros((n, n))
        for i in range(k + 1):
            we.append(float(lp.Ce[0] @ W @ lp.Ce[0]))
            ws.append(float(lp.Cs[0] @ W @ lp.Cs[0]))
            if i < k:
                W = E @ W @ E.T + Wd
    return np.array(we), np.array(ws), W


def _harmonic(lp: SampledLoop, mp: _Maps, omega: float, entry: str):
    """Complex steady response to a unit line ``e^{jωt}``: mean squares of e, samples, stroke."""
    n, na = lp.n, mp.F.shape[1]
    b = lp.exo if entry == "vcm" else np.zeros(n)
    h_y = lp.exo_vcm_e if entry == "vcm" else 1.0
    h_e = h_y
    g = np.zeros(n, complex)
    ge, gs, t0, s_all = [], [], 0.0, []
    for k, E, delta in mp.steps:
        M = np.zeros((n + 1, n + 1), complex)
        M[:n, :n], M[:n, n], M[n, n] = lp.A, b, 1j * omega
        psi = sla.expm(M * delta)[:n, n] if np.any(b) else np.zeros(n, complex)
        for i in range(k + 1):
            s = t0 + i * delta
            ge.append(lp.Ce[0] @ g)
            gs.append(lp.Cs[0] @ g)
            s_all.append(s)
            if i < k:
                g = E @ g + psi * np.exp(1j * omega * s)
        t0 += k * delta
    z = np.exp(1j * omega * lp.T)
    rhs = (mp.F[:, -1] * h_y).astype(complex)
    rhs[:n] += g
    X = np.linalg.solve(z * np.eye(na - 1) - mp.F[:, :-1], rhs)
    a = np.append(X, h_y)
    s_all = np.array(s_all)
    Ee = mp.rows_e @ a + np.array(ge) + h_e * np.exp(1j * omega * s_all)
    Es = mp.rows_s @ a + np.array(gs)
    e_samp = mp.row_samples @ a + h_e
    w = mp.weights
    return (
        float(np.sum(w * np.abs(Ee) ** 2) / 2),
        float(abs(e_samp) ** 2 / 2),
        float(np.sum(w * np.abs(Es) ** 2) / 2),
    )


def _aliasing(lp: SampledLoop) -> list[str]:
    notes = []
    for d in lp.periodic:
        f = d.frequencies_hz * lp.T  # cycles per sample
        pairs = [(i, j) for i in range(f.size) for j in range(i, f.size)]
        for i, j in pairs:
            for s in ((f[i] + f[j]), (f[i] - f[j]) if i != j else np.nan):
                if np.isfinite(s) and abs(s - np.round(s)) < 1e-9:
                    notes.append(
                        f"{d.name}: harmonics {d.harmonics[i]} and {d.harmonics[j]} alias onto "
                        "each other at the sample rate; the harmonic sum is not the time "
                        "average (it depends on their phases)"
                    )
    return notes


def sampled_pes(
    plant,
    K,
    Ts: float,
    delay: float = 0.0,
    disturbances=None,
    *,
    sign: int | None = None,
    hold_divisions: int = 1,
    n_grid: int = 64,
    stroke: bool = True,
) -> SampledPES:
    """Expected PES of the sampled loop over continuous time, exact covariance (module docstring).

    Parameters
    ----------
    plant : control.StateSpace
        Continuous full-order plant, 1 output (position), inputs ``vcm``/``pzt`` (by
        label, else in that order), e.g. ``truth.plants[p].statespace()``.
    K : control.StateSpace
        Discrete controller, ``dt = Ts``, input PES, outputs VCM and PZT (2, or
        ``2 hold_divisions`` commands ``[vcm₀, pzt₀, vcm₁, …]`` per sample).
    Ts : float
        Sample time in s.
    delay : float, optional
        Computation delay τ ≥ 0 in s (any multiple or fraction of ``Ts``).
    disturbances : sequence of Disturbance or PeriodicDisturbance, optional
        Default :func:`~ctrl_uncertain.robust.default_disturbances`.
    sign : {1, -1}, optional
        ``+1``: ``u = +K y`` (the package's convention); ``−1``: ``u = −K y``.  Default: a
        :class:`~ctrl_uncertain.robust.Controller`'s own sign, else +1 (a contradicting
        value is refused).  ``y = pes = +position``.
    hold_divisions : int, optional
        DAC updates per sample ``N`` (multirate hold: each command held ``Ts/N``).
    n_grid : int, optional
        Quadrature points per period (≥ 4).
    stroke : bool, optional
        Also the PZT stroke (needs the PZT path without marginal modes).

    Returns
    -------
    SampledPES
        Variances over time and at the samples, per source, RRO, stroke and commands;
        ``stable=False`` (infinite 3σ) if the sampled loop is unstable.

    Raises
    ------
    ValueError
        If an argument is invalid (see :mod:`~ctrl_uncertain.robust.sampled_loop`).

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.robust import Disturbance
    >>> g = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [1e6, 0.0]], [[1.0, 0.0]],
    ...                [[0.0, 1.0]], inputs=["vcm", "pzt"])
    >>> T = 1e-4
    >>> K = control.c2d(control.ss(control.tf([[[-10.8, -6782.0]], [[0.0]]],   # a lead,
    ...                                        [[[1.0, 5655.0]], [[1.0]]])), T, "tustin")
    >>> d = [Disturbance("f", "vcm", control.ss(control.tf([10.0], [1.0, 100.0]))),
    ...      Disturbance.white_noise(1e-6)]
    >>> r = sampled_pes(g, K, T, T / 2, d, stroke=False)    # u = +K y
    >>> r.stable, f"{r.three_sigma:.3f}", f"{r.spectral_radius:.3f}"
    (True, '1.694', '0.900')
    """
    n_grid = check_positive_int(n_grid, "n_grid", minimum=4)
    sign = _resolve_sign(K, sign)
    lp = build_loop(plant, K, Ts, delay, disturbances, sign, hold_divisions, stroke)
    mp = _maps(lp, n_grid)
    Fchi = mp.F[:, :-1]
    # the loop's poles: plant, controller and delay line (the disturbance filters feed the
    # loop and the stroke copy hangs off it, so their own stable poles are left out)
    loop = np.r_[0 : lp.n_plant, lp.n : Fchi.shape[0]]
    rho = float(np.max(np.abs(np.linalg.eigvals(Fchi[np.ix_(loop, loop)]))))
    if not rho < 1.0:
        nan = {s.name: np.inf for s in lp.sources}
        return SampledPES(
            False, rho, nan, dict(nan), np.inf, np.inf, np.inf, np.full(2, np.inf), n_grid
        )
    n = lp.n
    var, var_s, stroke_var = {}, {}, 0.0
    cmd = np.zeros(2)
    Fr = mp.F[:, -1]
    for src in lp.sources:
        we, ws, WT = _noise_along(lp, mp, lp.Bw[:, src.columns])
        Q = np.zeros_like(Fchi)
        Q[:n, :n] = WT
        Q += src.sample_variance * np.outer(Fr, Fr)
        Sig = _stein(Fchi, Q)
        Sa = np.zeros((Fchi.shape[0] + 1,) * 2)
        Sa[:-1, :-1] = Sig
        Sa[-1, -1] = src.sample_variance
        ve = np.einsum("gi,ij,gj->g", mp.rows_e, Sa, mp.rows_e) + we
        var[src.name] = float(mp.weights @ ve)
        var_s[src.name] = float(mp.row_samples @ Sa @ mp.row_samples)
        if lp.has_stroke:
            vs = np.einsum("gi,ij,gj->g", mp.rows_s, Sa, mp.rows_s) + ws
            stroke_var += float(mp.weights @ vs)
        c = np.einsum("ci,ij,cj->c", mp.Cc, Sa, mp.Cc)
        cmd += c.reshape(lp.N, 2).mean(axis=0)
    rro, rro_s = 0.0, 0.0
    for d in lp.periodic:
        for a, f in zip(d.amplitudes, d.frequencies_hz, strict=True):
            me, ms, mst = _harmonic(lp, mp, 2 * np.pi * f, d.entry)
            rro += a**2 * me
            rro_s += a**2 * ms
            stroke_var += a**2 * mst
    notes = tuple(_aliasing(lp))
    for note in notes:
        warnings.warn(f"sampled_pes: {note}", stacklevel=2)
    return SampledPES(
        True,
        rho,
        var,
        var_s,
        float(rro),
        float(rro_s),
        float(stroke_var) if lp.has_stroke else np.nan,
        cmd,
        n_grid,
        notes,
    )
