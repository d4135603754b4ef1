"""Time-domain simulation of the sampled-data loop on a fine time grid (issue 15, item 7).

The loop of :mod:`ctrl_uncertain.robust.sampled_loop`, simulated with random noise:
the continuous part is discretised exactly on a fine step ``δ = T / substeps`` (the held
input is constant on each step, the continuous white noise enters through its exact
step covariance ``∫₀^δ e^{Ar} B_w B_wᵀ e^{Aᵀr} dr``, drawn with a seed), the controller runs
at the samples, and each fine step takes the command whose application time (issue
time + delay + sub-step) is the latest not after it.  Periodic disturbances are
simulated as harmonic oscillators (exact), with random phases.  Mean squares are time
averages over the fine grid after a transient.  It is the independent check of
:func:`~ctrl_uncertain.robust.sampled_pes` (same interconnection, no covariance algebra);
its statistical error for a run of ``n`` samples is about ``√(2 τ_c / (n T))`` relative,
``τ_c`` the correlation time of the error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .._validation import check_positive_int
from .controller import _resolve_sign
from .sampled_loop import build_loop, noise_gramian, zoh_blocks

__all__ = ["SimulatedPES", "simulate_sampled_loop"]


@dataclass(frozen=True, eq=False)
class SimulatedPES:
    """Result of :func:`simulate_sampled_loop`.

    Parameters
    ----------
    mean_square : float
        Time average of the continuous position error squared (all disturbances).
    mean_square_samples : float
        Mean square at the samples (just before each update).
    stroke_mean_square : float
        Time average of the PZT stroke squared (``nan`` without the stroke).
    pes : numpy.ndarray
        The position error at the samples after the transient.
    n_samples : int
        Samples averaged.
    substeps : int
        Fine steps per sample.

    Examples
    --------
    >>> r = SimulatedPES(4.0, 1.0, np.nan, np.zeros(3), 3, 8)
    >>> r.three_sigma
    6.0
    """

    mean_square: float
    mean_square_samples: float
    stroke_mean_square: float
    pes: np.ndarray
    n_samples: int
    substeps: int

    @property
    def three_sigma(self) -> float:
        """``3 √(mean square)`` of the continuous position error."""
        return float(3.0 * np.sqrt(self.mean_square))

    @property
    def three_sigma_samples(self) -> float:
        """``3 √(mean square)`` at the samples."""
        return float(3.0 * np.sqrt(self.mean_square_samples))


def _noise_factor(A, Bw, delta, groups) -> np.ndarray:
    """``L`` with ``L Lᵀ = ∫₀^δ e^{Ar} B_w B_wᵀ e^{Aᵀr} dr``, source by source.

    Each source's covariance is factored on its own and equilibrated first
    (``D⁻¹ Q D⁻¹``, ``D = √diag Q``): the sources differ by many orders of magnitude and a
    joint eigendecomposition would drown the small ones in the rounding of the large.
    """
    cols = []
    for g in groups:
        if not len(g):
            continue
        Q = noise_gramian(A, Bw[:, g], delta)
        d = np.sqrt(np.clip(np.diag(Q), 0.0, None))
        d[d == 0] = 1.0
        ev, V = np.linalg.eigh(Q / d[:, None] / d[None, :])
        keep = ev > ev.max() * 1e-14
        cols.append(d[:, None] * V[:, keep] * np.sqrt(ev[keep]))
    return np.hstack(cols) if cols else np.zeros((A.shape[0], 0))


def _oscillators(lp, rng):
    """Harmonic-oscillator states for the periodic disturbances: (A, x0, e row, vcm row)."""
    blocks, x0, ce, cv = [], [], [], []
    for d in lp.periodic:
        for a, f in zip(d.amplitudes, d.frequencies_hz, strict=True):
            w = 2 * np.pi * f
            phase = rng.uniform(0, 2 * np.pi)
            blocks.append(np.array([[0.0, w], [-w, 0.0]]))
            x0 += [a * np.cos(phase), -a * np.sin(phase)]  # x1 = a cos(ωt + φ)
            pos = d.entry == "position"
            ce += [1.0 if pos else 0.0, 0.0]
            cv += [0.0 if pos else 1.0, 0.0]
    if not blocks:
        return np.zeros((0, 0)), np.zeros(0), np.zeros(0), np.zeros(0)
    return sla.block_diag(*blocks), np.array(x0), np.array(ce), np.array(cv)


def simulate_sampled_loop(
    plant,
    K,
    Ts: float,
    delay: float = 0.0,
    disturbances=None,
    *,
    sign: int | None = None,
    hold_divisions: int = 1,
    n_samples: int = 100_000,
    substeps: int = 16,
    discard: int | None = None,
    seed=0,
    stroke: bool = True,
) -> SimulatedPES:
    """Simulate the sampled loop with random disturbances on a fine grid (module docstring).

    Parameters
    ----------
    plant : control.StateSpace
        Continuous plant, 1 output, inputs ``vcm``/``pzt``.
    K : control.StateSpace
        Discrete controller, ``dt = Ts`` (see :func:`~ctrl_uncertain.robust.sampled_pes`).
    Ts : float
        Sample time in s.
    delay : float, optional
        Computation delay in s; must be a multiple of ``Ts / substeps``.
    disturbances : sequence of Disturbance or PeriodicDisturbance, optional
        Default :func:`~ctrl_uncertain.robust.default_disturbances`.
    sign : {1, -1}, optional
        ``+1``: ``u = +K y``; ``−1``: ``u = −K y``.  Default: a
        :class:`~ctrl_uncertain.robust.Controller`'s own sign, else +1 (a contradicting
        value is refused).  ``y = pes = +position``.
    hold_divisions : int, optional
        DAC updates per sample; must divide ``substeps``.
    n_samples : int, optional
        Samples averaged (after ``discard``).
    substeps : int, optional
        Fine steps per sample.
    discard : int, optional
        Transient samples dropped first (default ``n_samples // 10``).
    seed : int or numpy.random.Generator, optional
        Seed of the noise and of the RRO phases.
    stroke : bool, optional
        Also the PZT stroke.

    Returns
    -------
    SimulatedPES
        Mean squares over time and at the samples, and the sampled PES.

    Raises
    ------
    ValueError
        If the delay or the hold divisions do not fit the fine grid, or an argument is
        invalid.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.robust import Disturbance
    >>> g = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0, 0.0], [1e6, 0.0]], [[1.0, 0.0]],
    ...                [[0.0, 1.0]], inputs=["vcm", "pzt"])
    >>> T = 1e-4
    >>> K = control.c2d(control.ss(control.tf([[[-10.8, -6782.0]], [[0.0]]],   # a lead,
    ...                                        [[[1.0, 5655.0]], [[1.0]]])), T, "tustin")
    >>> d = [Disturbance.white_noise(1e-6)]
    >>> r = simulate_sampled_loop(g, K, T, 0.0, d, n_samples=2000, stroke=False)
    >>> bool(r.mean_square > 0)
    True
    """
    n_samples = check_positive_int(n_samples, "n_samples")
    S = check_positive_int(substeps, "substeps")
    sign = _resolve_sign(K, sign)
    lp = build_loop(plant, K, Ts, delay, disturbances, sign, hold_divisions, stroke)
    N, T = lp.N, lp.T
    if S % N:
        raise ValueError(f"substeps: {S} is not a multiple of hold_divisions {N}")
    q_tau = delay / (T / S)
    if abs(q_tau - round(q_tau)) > 1e-9 * max(1.0, q_tau):
        raise ValueError(f"delay: {delay} s is not a multiple of the fine step Ts/substeps")
    q_tau, q_h = int(round(q_tau)), S // N
    discard = (
        n_samples // 10 if discard is None else check_positive_int(discard, "discard", minimum=0)
    )
    rng = np.random.default_rng(seed)
    Ao, xo, ceo, cvo = _oscillators(lp, rng)
    n, no = lp.n, Ao.shape[0]
    # continuous part with the oscillators: [ξ; x_o]
    A = np.zeros((n + no, n + no))
    A[:n, :n], A[n:, n:] = lp.A, Ao
    A[:n, n:] = np.outer(lp.exo, cvo)
    Bu = np.vstack([lp.Bu, np.zeros((no, 2))])
    Bw = np.vstack([lp.Bw, np.zeros((no, lp.Bw.shape[1]))])
    Ce = np.concatenate([lp.Ce[0], ceo + lp.exo_vcm_e * cvo])
    Cy = np.concatenate([lp.Cy[0], ceo + lp.exo_vcm_e * cvo])
    Cs = np.concatenate([lp.Cs[0], np.zeros(no)])
    delta = T / S
    Ad, Bd = zoh_blocks(A, Bu, delta)
    Lq = _noise_factor(A, Bw, delta, [s.columns for s in lp.sources])
    r_std = np.sqrt(sum(s.sample_variance for s in lp.sources))
    # command applied on fine step s of a period: issued `lag` samples ago, sub-step `step`
    offs = np.arange(S) - q_tau
    lag = -np.floor_divide(offs, S)
    step = np.mod(offs, S) // q_h
    depth = int(lag.max())
    powers = [np.eye(n + no)]
    for _ in range(S):
        powers.append(Ad @ powers[-1])
    AT = powers[S]
    # ξ_{k+1} = A_T ξ_k + Σ_s A_δ^{S−1−s} (B_δ u_s + L_q z_s); the u_s are constant on pieces
    Gs = np.array([powers[S - 1 - s] @ Bd for s in range(S)])
    Ns = np.array([powers[S - 1 - s] @ Lq for s in range(S)])
    keys = sorted(set(zip(lag.tolist(), step.tolist(), strict=True)))
    pieces = [(lg, 2 * st, Gs[(lag == lg) & (step == st)].sum(axis=0)) for lg, st in keys]
    AK, BK, CK, DK = lp.AK, lp.BK[:, 0], lp.CK, lp.DK[:, 0]
    De, Ds = lp.De[0], lp.Ds[0]
    total = discard + n_samples
    xi = np.zeros(n + no)
    xi[n:] = xo
    xk = np.zeros(AK.shape[0])
    cmd = np.zeros((depth + total, 2 * N))  # cmd[depth + k] = command of sample k
    cols = 2 * step[:, None] + np.arange(2)[None, :]
    last = (int(lag[-1]), 2 * int(step[-1]))
    sums = np.zeros(3)
    pes = np.empty(n_samples)
    chunk = 2048
    for k0 in range(0, total, chunk):
        kc = min(chunk, total - k0)
        z = rng.standard_normal((kc, S, Lq.shape[1]))
        eta = np.einsum("sij,ksj->ki", Ns, z)
        r = r_std * rng.standard_normal(kc)
        xis = np.empty((kc, n + no))
        e_samp = np.empty(kc)
        for i in range(kc):
            k = depth + k0 + i
            u_prev = cmd[k - 1 - last[0], last[1] : last[1] + 2]  # input at kT⁻
            du = De @ u_prev
            e_samp[i] = Ce @ xi + du
            y = Cy @ xi + du + r[i]
            cmd[k] = CK @ xk + DK * y
            xk = AK @ xk + BK * y
            xis[i] = xi
            acc = AT @ xi + eta[i]
            for lg, c0, G in pieces:
                acc += G @ cmd[k - lg, c0 : c0 + 2]
            xi = acc
        keep = slice(max(discard - k0, 0), kc)
        if keep.start >= kc:
            continue
        x = xis[keep]
        ks = depth + k0 + np.arange(keep.start, kc)
        zk = z[keep]
        for s in range(S):
            u = cmd[ks - lag[s]][:, cols[s]]
            ek = x @ Ce + u @ De
            sk = x @ Cs + u @ Ds
            sums[:2] += [np.sum(ek**2), np.sum(sk**2)]
            x = x @ Ad.T + u @ Bd.T + zk[:, s] @ Lq.T
        sums[2] += np.sum(e_samp[keep] ** 2)
        start = k0 + keep.start - discard
        pes[start : start + e_samp[keep].size] = e_samp[keep]
    stroke_ms = sums[1] / (n_samples * S) if lp.has_stroke else np.nan
    return SimulatedPES(
        float(sums[0] / (n_samples * S)),
        float(sums[2] / n_samples),
        float(stroke_ms),
        pes,
        n_samples,
        S,
    )
