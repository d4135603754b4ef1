"""The sampled-data track-following loop: a continuous plant, a hold, a discrete controller.

Shared by the exact covariance evaluator (:mod:`ctrl_uncertain.robust.intersample`) and
the time-domain simulation (:mod:`ctrl_uncertain.robust.simulate`).

Signals (units of :mod:`ctrl_uncertain.robust.disturbances`)::

    ξ' = A ξ + B_u u(t) + B_w w(t)        continuous part: plant G, disturbance filters
    e(t) = C_e ξ + D_e u(t)               true position error (plant output + runout)
    s(t) = C_s ξ + D_s u(t)               PZT stroke (the PZT's own share of the position)
    y_k = C_y ξ(kT) + D_e u(kT⁻) + r_k    PES sampled at t = kT, just before an update
    c_k = sign (C_K x_K,k + D_K y_k),  x_K,k+1 = A_K x_K,k + B_K y_k

``w`` is unit-intensity continuous white noise driving the position and VCM-input
disturbance filters (and the coloured part of the sensor noise), ``r_k`` the white part of
the sensor noise, independent per sample with variance ``D_n²/T`` (the convention of
:func:`~ctrl_uncertain.robust.track_following_problem`).  ``ξ = [x_G, x_filters, x_s]``
with ``x_s`` a copy of the plant states reachable from the PZT input, driven by ``u_pzt``
only (for the stroke).

Timing: the command ``c_k`` (``2N`` values with a multirate hold of ``N`` divisions,
``[vcm₀, pzt₀, vcm₁, pzt₁, …]``; a 2-output controller's command is repeated) is applied
from ``kT + τ`` on, value ``i`` held on ``[kT + τ + ih, kT + τ + (i+1)h)``, ``h = T/N``.
With ``τ = mT + ε`` (``0 ≤ ε < T``), the input on the period ``[kT, (k+1)T)`` comes from
the commands of samples ``k − m − 1`` (before ``kT + ε``) and ``k − m``: a delay line
``ℓ_k = [c_{k−1}, …, c_{k−m−1}]`` holds them.  ``sign = +1`` is ``u = +K y`` (the
package's convention), ``−1`` is ``u = −K y``.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla

from .._validation import check_positive_int
from .disturbances import Disturbance, PeriodicDisturbance

__all__: list[str] = []


def _reachable(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """States reachable from an input column through the sparsity pattern of ``A``."""
    pattern = A != 0
    reach = b != 0
    while True:
        new = reach | np.any(pattern[:, reach], axis=1)
        if np.array_equal(new, reach):
            return np.flatnonzero(reach)
        reach = new


def _channel(labels, name: str, default: int) -> int:
    labels = list(labels)
    return labels.index(name) if name in labels else default


@dataclass(frozen=True)
class Source:
    """One independent noise source: continuous white inputs and/or a per-sample white part."""

    name: str
    columns: np.ndarray  # columns of B_w
    sample_variance: float  # variance of r_k added to y_k


@dataclass(frozen=True)
class Interval:
    """A piece ``[start, stop)`` of the period on which one command value is held."""

    start: float
    stop: float
    lag: int  # the command of sample k − lag
    step: int  # its sub-step


@dataclass(frozen=True, eq=False)
class SampledLoop:
    """The interconnection (module docstring), states balanced, the schedule of the hold."""

    T: float
    A: np.ndarray
    Bu: np.ndarray
    Bw: np.ndarray
    Ce: np.ndarray
    De: np.ndarray
    Cs: np.ndarray
    Ds: np.ndarray
    Cy: np.ndarray
    AK: np.ndarray
    BK: np.ndarray
    CK: np.ndarray  # sign folded in, rows = 2N commands
    DK: np.ndarray
    N: int
    lags: int  # L = m + 1 commands in the delay line
    intervals: tuple
    sources: tuple
    periodic: tuple
    exo: np.ndarray  # column of the VCM input into ξ (for VCM-entry periodic disturbances)
    exo_vcm_e: float  # the VCM input's feedthrough into e
    has_stroke: bool
    n_plant: int  # ξ[:n_plant] are the plant's states (then filters, then the stroke copy)

    @property
    def n(self) -> int:
        return self.A.shape[0]

    @property
    def nK(self) -> int:
        return self.AK.shape[0]

    @property
    def nc(self) -> int:
        return 2 * self.N

    def select(self, lag: int, step: int) -> np.ndarray:
        """``u = S d`` for ``d = [c_k; ℓ_k]`` (2 × (1 + L) 2N)."""
        S = np.zeros((2, self.nc * (1 + self.lags)))
        S[:, lag * self.nc + 2 * step : lag * self.nc + 2 * step + 2] = np.eye(2)
        return S

    @property
    def last(self) -> Interval:
        return self.intervals[-1]


def _schedule(T: float, delay: float, N: int) -> tuple[int, tuple]:
    """Sub-intervals of ``[0, T)`` and the command (lag, sub-step) held on each."""
    m = int(np.floor(delay / T + 1e-12))
    eps = delay - m * T
    if eps < 1e-12 * T:
        eps = 0.0
    h = T / N
    cuts = sorted({0.0, T, *[(eps + i * h) % T for i in range(N)]})
    cuts = [c for i, c in enumerate(cuts) if i == 0 or c - cuts[i - 1] > 1e-12 * T]
    out = []
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        mid = 0.5 * (a + b)
        if mid >= eps:
            lag, step = m, int(np.floor((mid - eps) / h))
        else:
            lag, step = m + 1, int(np.floor((mid - eps + T) / h))
        out.append(Interval(float(a), float(b), lag, min(step, N - 1)))
    return m + 1, tuple(out)


def build_loop(plant, K, Ts, delay, disturbances, sign, hold_divisions, stroke) -> SampledLoop:
    """Validate the arguments of the evaluators and assemble the :class:`SampledLoop`."""
    if not isinstance(plant, control.StateSpace):
        raise ValueError(f"plant: expected a control.StateSpace, got {type(plant).__name__}")
    if plant.isdtime(strict=True) or plant.noutputs != 1 or plant.ninputs != 2:
        raise ValueError(
            "plant: expected a continuous plant with 1 output and 2 inputs (vcm, pzt)"
        )
    if not (np.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts: must be positive, got {Ts}")
    if not (np.isfinite(delay) and delay >= 0):
        raise ValueError(f"delay: must be finite and non-negative, got {delay}")
    if sign not in (1, -1):
        raise ValueError(f"sign: expected +1 (u = +K y) or -1 (u = -K y), got {sign!r}")
    N = check_positive_int(hold_divisions, "hold_divisions")
    if isinstance(K, control.TransferFunction):
        K = control.ss(K)
    if not isinstance(K, control.StateSpace) or not K.isdtime(strict=True):
        raise ValueError("K: expected a discrete control.StateSpace (dt = Ts)")
    if not np.isclose(float(K.dt), Ts, rtol=1e-9, atol=0):
        raise ValueError(f"K: dt = {K.dt} differs from Ts = {Ts}")
    if K.ninputs != 1 or K.noutputs not in (2, 2 * N):
        raise ValueError(
            f"K: expected 1 input and 2 (or 2 x hold_divisions) outputs, got "
            f"{K.ninputs} and {K.noutputs}"
        )
    T = float(Ts)
    iv = _channel(plant.input_labels, "vcm", 0)
    ip = _channel(plant.input_labels, "pzt", 1)
    AG, BG, CG, DG = (np.asarray(x, float) for x in (plant.A, plant.B, plant.C, plant.D))
    BG, DG = BG[:, [iv, ip]], DG[:, [iv, ip]]
    n = AG.shape[0]
    if disturbances is None:
        from .problem import default_disturbances

        disturbances = default_disturbances()
    stoch, periodic = [], []
    for i, d in enumerate(disturbances):
        if isinstance(d, PeriodicDisturbance):
            periodic.append(d)
        elif isinstance(d, Disturbance):
            stoch.append(d)
        else:
            raise ValueError(f"disturbances[{i}]: expected a Disturbance, got {type(d).__name__}")
    # continuous part: [x_G, filters..., x_s]
    blocks_A, top, e_cols, y_cols, bw_rows, sources, col = [AG], [], [CG], [CG], [], [], 0
    nw = sum(d.filter.ninputs for d in stoch if d.filter.nstates)
    for d in stoch:
        h = d.filter
        Af, Bf, Cf, Df = (np.asarray(x, float) for x in (h.A, h.B, h.C, h.D))
        m, q = Af.shape[0], Bf.shape[1]
        cols = np.arange(col, col + q) if m else np.zeros(0, int)
        if m:
            blocks_A.append(Af)
            top.append(BG[:, [0]] @ Cf if d.entry == "vcm" else np.zeros((n, m)))
            ce = Cf if d.entry == "position" else (DG[:, [0]] @ Cf if d.entry == "vcm" else 0 * Cf)
            e_cols.append(ce)
            y_cols.append(ce + (Cf if d.entry == "noise" else 0.0))
            Bw_f = np.zeros((m, nw))
            Bw_f[:, cols] = Bf
            bw_rows.append(Bw_f)
            col += q
        r_var = float(np.sum(Df**2)) / T if d.entry == "noise" else 0.0
        sources.append(Source(d.name, cols, r_var))
    nf = sum(b.shape[0] for b in bw_rows)
    sel = _reachable(AG, BG[:, 1]) if stroke else np.zeros(0, int)
    ns = sel.size
    if ns:
        ev = np.linalg.eigvals(AG[np.ix_(sel, sel)])
        if np.max(ev.real) >= 0:
            raise ValueError(
                "plant: the states reachable from the PZT input include marginal modes "
                "(the stroke copy would be unstable); pass stroke=False"
            )
    ntot = n + nf + ns
    A = np.zeros((ntot, ntot))
    A[:n, :n] = AG
    if nf:
        A[:n, n : n + nf] = np.hstack(top)
        A[n : n + nf, n : n + nf] = sla.block_diag(*blocks_A[1:])
    if ns:
        A[n + nf :, n + nf :] = AG[np.ix_(sel, sel)]
    Bu = np.zeros((ntot, 2))
    Bu[:n] = BG
    Bu[n + nf :, 1] = BG[sel, 1]
    Bw = np.zeros((ntot, nw))
    if nf:
        Bw[n : n + nf] = np.vstack(bw_rows)
    Ce = np.hstack([*e_cols, np.zeros((1, ns))])
    Cy = np.hstack([*y_cols, np.zeros((1, ns))])
    Cs = np.zeros((1, ntot))
    Cs[:, n + nf :] = CG[:, sel]
    Ds = np.array([[0.0, DG[0, 1]]])
    exo = np.zeros(ntot)
    exo[:n] = BG[:, 0]
    # balance the continuous states (HDD scale: ω² ~ 1e11 next to 1)
    _, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    A = A / scale[:, None] * scale[None, :]
    Bu, Bw, exo = Bu / scale[:, None], Bw / scale[:, None], exo / scale
    Ce, Cy, Cs = Ce * scale, Cy * scale, Cs * scale
    AK, BK, CK, DK = (np.asarray(x, float) for x in (K.A, K.B, K.C, K.D))
    kv = _channel(K.output_labels, "u_vcm", _channel(K.output_labels, "vcm", 0))
    kp = _channel(K.output_labels, "u_pzt", _channel(K.output_labels, "pzt", 1))
    if K.noutputs == 2:
        order = [kv, kp] * N
    else:
        order = list(range(2 * N))
    CK, DK = sign * CK[order], sign * DK[order]
    lags, intervals = _schedule(T, float(delay), N)
    return SampledLoop(
        T,
        A,
        Bu,
        Bw,
        Ce,
        DG,
        Cs,
        Ds,
        Cy,
        AK,
        BK,
        CK,
        DK,
        N,
        lags,
        intervals,
        tuple(sources),
        tuple(periodic),
        exo,
        float(DG[0, 0]),
        bool(ns),
        n,
    )


def zoh_blocks(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """``(e^{At}, ∫₀ᵗ e^{Ar} dr B)`` from one block exponential."""
    n, q = A.shape[0], B.shape[1]
    M = np.zeros((n + q, n + q))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * t)
    return E[:n, :n], E[:n, n:]


def noise_gramian(A: np.ndarray, B: np.ndarray, t: float) -> np.ndarray:
    """``∫₀ᵗ e^{Ar} B Bᵀ e^{Aᵀr} dr`` by Van Loan's block exponential (Van Loan 1978)."""
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n], M[:n, n:], M[n:, n:] = -A, B @ B.T, A.T
    E = sla.expm(M * t)
    W = E[n:, n:].T @ E[:n, n:]
    return 0.5 * (W + W.T)
