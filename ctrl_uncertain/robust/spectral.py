"""A stable, minimum-phase spectral factor of a measured power spectral density.

A disturbance known only by its measured PSD (runout, windage, rotational
vibration, sensor noise: what a drive engineer measures) becomes a shaping filter
driven by unit-intensity white noise, so that it can enter an H2 problem or a
covariance evaluation.  Convention (used throughout :mod:`ctrl_uncertain.robust`):
a **one-sided PSD per Hz**, ``σ² = ∫₀^∞ Φ(f) df``, in (signal unit)²/Hz.  A filter
``H`` driven by unit-intensity white noise (two-sided PSD 1) gives

    Φ(f) = 2 |H(j 2π f)|²,        σ² = ‖H‖₂² = (1/π) ∫₀^∞ |H(jω)|² dω.          (SF1)

:func:`fit_spectral_factor` finds ``H`` with ``n`` poles and ``n − r`` zeros (``r``
the relative degree), all in the open left half-plane, in two steps:

1. **Initial rational fit in x = ω²** (vector fitting with relative weights,
   Gustavsen & Semlyen 1999, on the real, even function Φ): ``Φ(ω)/2 ≈ N(x)/D(x)``.
   Since ``|H(jω)|² = H(s) H(−s)`` at ``s² = −ω² = −x``, each pole ``q`` of the
   fit in ``x`` gives the pair ``s = ±√(−q)``; ``H`` takes the left one (and likewise
   for the zeros, the minimum-phase choice).  The partial-fraction basis keeps the
   fit well conditioned over many decades where monomials in ``x`` would not be.
2. **Refinement of the log-magnitude** by nonlinear least squares,
   ``min Σ_i w_i (ln 2|H(jω_i)|² − ln Φ_i)²``, with ``H = g Π(s² + a s + b) / Π(...)``
   (and at most one first-order factor ``s + c`` above and below) and the
   coefficients parameterised as ``a = e^α, b = e^β, c = e^γ``: every factor is
   Hurwitz by construction, so the result is stable and minimum phase whatever
   the optimiser does; the Jacobian is analytic.

With ``order=None`` the number of poles is chosen by the Bayesian information
criterion on the log residuals, ``L ln(RSS/L) + p ln L`` (``p = 2n − r + 1``
parameters), over ``n = r … max_order``, stopping once the fit is exact to rounding
(RSS/L below 1e-20: the data hold a rational spectrum of that order) or two orders in a
row have not lowered the criterion.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg as sla
import scipy.optimize as sopt
from scipy.signal import find_peaks, peak_widths
from scipy.special import digamma

from .._validation import as_finite_array, check_positive_int

__all__ = ["SpectralFit", "fit_spectral_factor", "psd_of"]

_TWO_PI = 2.0 * np.pi
_EXACT = 1e-20  # RSS per point of ln-residuals below which a fit is exact to rounding
_LN_BOUND = 60.0  # |ln g| at most this (e^60 ~ 1e26)


@dataclass(frozen=True)
class SpectralFit:
    """Result of :func:`fit_spectral_factor`.

    Parameters
    ----------
    sys : control.StateSpace
        The spectral factor ``H`` (continuous, 1 input, 1 output), stable and
        minimum phase; ``2|H(j2πf)|²`` approximates the PSD (eq. SF1).
    order : int
        Number of poles.
    relative_degree : int
        Poles minus zeros.
    rms_db : float
        RMS error of ``10 log10`` of the PSD over the grid, in dB.
    bic : dict
        Bayesian information criterion per order tried.

    Examples
    --------
    >>> import numpy as np
    >>> f = np.logspace(1, 4, 200)
    >>> fit = fit_spectral_factor(f, 2.0 / (1.0 + (f / 300.0) ** 2), order=1)
    >>> round(float(fit.sys.poles()[0].real / (2 * np.pi)), 3)
    -300.0
    """

    sys: control.StateSpace
    order: int
    relative_degree: int
    rms_db: float
    bic: dict


def psd_of(sys, f_hz) -> np.ndarray:
    """One-sided PSD per Hz of a shaping filter driven by unit white noise (eq. SF1).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Continuous filter, one output; several inputs are independent unit-intensity
        white noises (their PSDs add).
    f_hz : array_like
        Frequencies in Hz.

    Returns
    -------
    numpy.ndarray
        ``2 Σ_j |H_j(j2πf)|²`` at every frequency.

    Raises
    ------
    ValueError
        If ``sys`` is not a continuous single-output LTI system.

    Examples
    --------
    >>> import control
    >>> float(psd_of(control.tf([1.0], [1.0, 1.0]), [0.0])[0])
    2.0
    """
    if not isinstance(sys, (control.StateSpace, control.TransferFunction)):
        raise ValueError(f"sys: expected a python-control LTI system, got {type(sys).__name__}")
    if sys.isdtime(strict=True) or sys.noutputs != 1:
        raise ValueError("sys: expected a continuous-time system with one output")
    f = as_finite_array(f_hz, "f_hz").ravel()
    sys = control.ss(sys)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    s = 1j * _TWO_PI * f
    resp = np.broadcast_to(D.astype(complex), (f.size, *D.shape)).copy()
    if A.shape[0]:  # C (sI − A)⁻¹ B + D at every frequency at once
        X = np.linalg.solve(
            s[:, None, None] * np.eye(A.shape[0]) - A, np.broadcast_to(B, (f.size, *B.shape))
        )
        resp += C @ X
    return 2.0 * np.sum(np.abs(resp[:, 0, :]) ** 2, axis=-1)


# ------------------------------------------------------------------ step 1: VF in x = ω²
def _basis(x: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Real partial-fraction basis at real points ``x`` for poles ``q`` (pairs adjacent)."""
    cols, k = [], 0
    while k < q.size:
        if abs(q[k].imag) > 0:
            g = 1.0 / (x - q[k])
            cols += [2.0 * g.real, -2.0 * g.imag]  # r/(x-q) + conj, r = a + jb
            k += 2
        else:
            cols.append(1.0 / (x - q[k].real))
            k += 1
    return np.array(cols).T


def _realisation(q: np.ndarray, c: np.ndarray):
    """``(A, b, c)`` of ``Σ r_k/(x − q_k)`` in the real block form of vector fitting."""
    n = q.size
    A, b = np.zeros((n, n)), np.zeros(n)
    k = 0
    while k < n:
        if abs(q[k].imag) > 0:
            A[k : k + 2, k : k + 2] = [[q[k].real, q[k].imag], [-q[k].imag, q[k].real]]
            b[k] = 2.0
            k += 2
        else:
            A[k, k], b[k] = q[k].real, 1.0
            k += 1
    return A, b, c


def _sorted_poles(ev: np.ndarray) -> np.ndarray:
    """Poles as conjugate pairs ``(q, q̄)`` with ``Im q > 0`` first, then real ones."""
    ev = np.where(np.abs(ev.imag) < 1e-9 * np.maximum(np.abs(ev), 1e-300), ev.real, ev)
    cplx = np.sort_complex(ev[ev.imag > 0])
    real = np.sort(ev[ev.imag == 0].real)
    out = []
    for p in cplx:
        out += [p, np.conj(p)]
    return np.array(out + list(real), dtype=complex)


def _vector_fit(x, y, n: int, proper: bool, n_iter: int = 30):
    """Relative-weighted vector fit ``y ≈ Σ r/(x − q) (+ d)`` with ``n`` poles."""
    w = 1.0 / y
    lo, hi = np.log(x[0]), np.log(x[-1])
    n_c, n_r = n // 2, n % 2
    centres = np.exp(np.linspace(lo, hi, n_c + n_r + 2)[1:-1])
    q = []
    for xc in centres[:n_c]:  # a resonance at ω² = xc, ζ = 0.1: q ≈ xc (1 + 2jζ)
        q += [xc * (1 + 0.2j), xc * (1 - 0.2j)]
    q += [-xc + 0j for xc in centres[n_c:]]  # a real pole of H at √xc
    q = np.array(q, dtype=complex)
    for _ in range(n_iter):
        phi = _basis(x, q)
        cols = [phi] + ([np.ones((x.size, 1))] if proper else []) + [-y[:, None] * phi]
        M = np.hstack(cols) * w[:, None]
        sol, *_ = np.linalg.lstsq(M, y * w, rcond=None)
        ct = sol[-n:]
        A, b, _ = _realisation(q, ct)
        q_new = _sorted_poles(np.linalg.eigvals(A - np.outer(b, ct)))
        if q_new.size != n:
            break
        # a real pole of Φ at x > 0 is a pole of H on the imaginary axis: rotate it off
        q_new = np.where((q_new.imag == 0) & (q_new.real > 0), -q_new.real, q_new)
        q_new = _sorted_poles(q_new)
        done = np.max(np.abs(q_new - q) / np.abs(q)) < 1e-10
        q = q_new
        if done:
            break
    phi = _basis(x, q)
    cols = [phi] + ([np.ones((x.size, 1))] if proper else [])
    sol, *_ = np.linalg.lstsq(np.hstack(cols) * w[:, None], y * w, rcond=None)
    A, b, c = _realisation(q, sol[:n])
    d = float(sol[n]) if proper else 0.0
    return A, b, c, d


def _zeros_in_x(A, b, c, d) -> np.ndarray:
    n = A.shape[0]
    if d != 0.0:
        return np.linalg.eigvals(A - np.outer(b, c) / d)
    M = np.block([[A, b[:, None]], [c[None, :], np.zeros((1, 1))]])
    N = np.zeros((n + 1, n + 1))
    N[:n, :n] = np.eye(n)
    ev = sla.eigvals(M, N)
    return ev[np.isfinite(ev)]


def _left_roots(r_x: np.ndarray) -> np.ndarray:
    """``s`` with ``s² = −x`` and ``Re s ≤ 0`` for every root ``x``."""
    s = np.sqrt(-r_x.astype(complex))
    return np.where(s.real > 0, -s, s)


# ------------------------------------------------------------- step 2: log-magnitude NLS
def _factor_coefs(roots, n_quad: int, lin: bool) -> list:
    """``ln`` coefficients of ``n_quad`` factors ``s² + a s + b`` (and ``s + c``) from roots.

    Complex pairs make the quadratics first, then pairs of real roots; missing factors
    (a conjugate pair split by truncation) start critically damped at the band centre.
    """
    roots = np.asarray(roots, dtype=complex)
    cplx_mask = np.abs(roots.imag) > 1e-9 * np.maximum(np.abs(roots), 1e-300)
    reps = np.where(roots.imag < 0, np.conj(roots), roots)[cplx_mask]
    reps = np.unique(np.round(reps, 12))
    quads = [(-2.0 * r.real, abs(r) ** 2) for r in reps]
    real = sorted(roots[~cplx_mask].real, key=abs)
    while len(quads) > n_quad:
        a, b = quads.pop()
        real += [-np.sqrt(b), -np.sqrt(b)]
    while len(quads) < n_quad:
        if len(real) >= 2:
            r1, r2 = real.pop(0), real.pop(0)
            quads.append((-(r1 + r2), r1 * r2))
        else:
            quads.append((2.0, 1.0))
    out = []
    for a, b in quads:
        b = max(b, 1e-12)
        out += [np.log(max(a, 1e-6 * np.sqrt(b))), np.log(b)]
    if lin:
        out.append(np.log(max(-real[0], 1e-12)) if real else 0.0)
    return out


@dataclass
class _Factors:
    """``g Π(s²+a s+b) (s+c) / Π(...)`` with ``ln`` coefficients (Hurwitz factors)."""

    n_quad_num: int
    lin_num: bool
    n_quad_den: int
    lin_den: bool

    @classmethod
    def of(cls, nz: int, n: int) -> _Factors:
        return cls(nz // 2, bool(nz % 2), n // 2, bool(n % 2))

    def pack(self, zeros, poles, log_g) -> np.ndarray:
        num = _factor_coefs(zeros, self.n_quad_num, self.lin_num)
        den = _factor_coefs(poles, self.n_quad_den, self.lin_den)
        return np.array([*num, *den, log_g])

    def log_mag2(self, th: np.ndarray, w2: np.ndarray, jac: bool):
        """``ln |H(jω)|²`` at ``ω² = w2`` and its Jacobian in ``th``."""
        val = np.zeros_like(w2)
        J = np.zeros((w2.size, th.size))
        k = 0
        parts = ((1.0, self.n_quad_num, self.lin_num), (-1.0, self.n_quad_den, self.lin_den))
        for sign, n_quad, lin in parts:
            for _ in range(n_quad):
                a, b = np.exp(th[k]), np.exp(th[k + 1])
                m = (b - w2) ** 2 + a * a * w2  # |(jω)² + a jω + b|²
                val += sign * np.log(m)
                if jac:
                    J[:, k] = sign * 2.0 * a * a * w2 / m
                    J[:, k + 1] = sign * 2.0 * b * (b - w2) / m
                k += 2
            if lin:
                c = np.exp(th[k])
                m = c * c + w2
                val += sign * np.log(m)
                if jac:
                    J[:, k] = sign * 2.0 * c * c / m
                k += 1
        val += 2.0 * th[k]
        J[:, k] = 2.0
        return val, J

    def polynomials(self, th: np.ndarray) -> tuple[list, list]:
        """Monic factors (scaled frequency) of the numerator and the denominator."""
        out, k = ([], []), 0
        parts = ((self.n_quad_num, self.lin_num), (self.n_quad_den, self.lin_den))
        for target, (n_quad, lin) in zip(out, parts, strict=True):
            for _ in range(n_quad):
                target.append([1.0, np.exp(th[k]), np.exp(th[k + 1])])
                k += 2
            if lin:
                target.append([1.0, np.exp(th[k])])
                k += 1
        return out

    def statespace(self, th: np.ndarray, w0: float) -> control.StateSpace:
        """Cascade of sections in scaled frequency, ``H(s) = H̃(s/w0)``: ``(w0 Ã, w0 B̃, C̃, D̃)``.

        Numerator factors pair with denominator factors of at least their degree: there
        are never more numerator quadratics than denominator ones (``n − r ≤ n``).
        """
        num, den = self.polynomials(th)
        gain = float(np.exp(th[-1]))
        if not den:
            return control.ss(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), [[gain]])
        quad_d = [d for d in den if len(d) == 3]
        lin_d = [d for d in den if len(d) == 2]
        quad_n = [m for m in num if len(m) == 3]
        lin_n = [m for m in num if len(m) == 2]
        pairs = [(quad_n.pop(0) if quad_n else None, d) for d in quad_d]
        pairs += [(lin_n.pop(0) if lin_n else None, d) for d in lin_d]
        if lin_n:  # a first-order numerator left: it goes over a quadratic without zeros
            i = next(i for i, (m, d) in enumerate(pairs) if m is None and len(d) == 3)
            pairs[i] = (lin_n.pop(0), pairs[i][1])
        sys = None
        for m, d in pairs:
            sec = control.tf2ss(control.tf([1.0] if m is None else m, d))
            sys = sec if sys is None else control.series(sys, sec)
        a, b, c, dd = (np.asarray(x, float) for x in (sys.A, sys.B, sys.C, sys.D))
        return control.ss(a * w0, b * w0, gain * c, gain * dd)


def _vf_roots(w2, y, n: int, rel: int):
    """Initial poles and ``n − rel`` zeros of ``H`` from the vector fit in ``x = ω²``."""
    A, b, c, d = _vector_fit(w2, y, n, rel == 0)
    poles = _left_roots(np.linalg.eigvals(A))
    zeros = _left_roots(_zeros_in_x(A, b, c, d))
    nz = n - rel
    zeros = zeros[np.argsort(np.abs(zeros))][:nz] if zeros.size >= nz else zeros
    while zeros.size < nz:  # pad with zeros above the band
        zeros = np.append(zeros, -3.0 * np.sqrt(w2[-1]))
    return zeros, poles


def _peak_roots(w2, smooth, n: int, rel: int):
    """Lightly damped pole pairs at the most prominent peaks of the smoothed ln-PSD (their
    half-power width gives ζ), the other poles and the zeros real and log-spaced."""
    w = np.sqrt(w2)
    peaks, props = find_peaks(smooth, prominence=0.0)
    order = np.argsort(props["prominences"])[::-1][: n // 2]
    poles = []
    if order.size:
        widths = peak_widths(smooth, peaks[order], rel_height=np.log(2.0) / 2.0)[0]
        for i, wd in zip(peaks[order], widths, strict=True):
            dw = np.interp(i + wd / 2, np.arange(w.size), w) - np.interp(
                i - wd / 2, np.arange(w.size), w
            )
            zeta = float(np.clip(dw / (2.0 * w[i]), 1e-3, 0.5))
            r = w[i] * (-zeta + 1j * np.sqrt(1 - zeta**2))
            poles += [r, np.conj(r)]
    n_real = n - len(poles)
    poles += list(-np.geomspace(w[0], w[-1], n_real + 2)[1:-1]) if n_real else []
    nz = n - rel
    zeros = list(-np.geomspace(w[0], w[-1], nz + 2)[1:-1]) if nz else []
    return np.array(zeros, complex), np.array(poles, complex)


def _roots(fac: _Factors, th: np.ndarray):
    """Zeros and poles (scaled frequency) of a parameterised factor set."""
    num, den = fac.polynomials(th)
    z = np.concatenate([np.roots(p) for p in num]) if num else np.zeros(0)
    p = np.concatenate([np.roots(q) for q in den]) if den else np.zeros(0)
    return z, p


def _bounds(fac: _Factors, w2: np.ndarray):
    """Box bounds of the ln-coefficients: natural frequencies within two decades of the
    band (the data say nothing beyond), damping ratios between 1e-4 and 100."""
    wl, wh = np.sqrt(w2[0]) / 100.0, np.sqrt(w2[-1]) * 100.0
    quad = ([np.log(2e-4 * wl), 2 * np.log(wl)], [np.log(200.0 * wh), 2 * np.log(wh)])
    lin = ([np.log(wl)], [np.log(wh)])
    lo, hi = [], []
    for n_quad, has_lin in ((fac.n_quad_num, fac.lin_num), (fac.n_quad_den, fac.lin_den)):
        lo += quad[0] * n_quad + (lin[0] if has_lin else [])
        hi += quad[1] * n_quad + (lin[1] if has_lin else [])
    return np.array([*lo, -_LN_BOUND]), np.array([*hi, _LN_BOUND])


def _refine(fac: _Factors, th0, w2, logy, wts):
    """Step 2: the bounded log-magnitude least squares from one start; (theta, rss)."""

    def res(th):
        return np.sqrt(wts) * (fac.log_mag2(th, w2, False)[0] - logy)

    def jac(th):
        return np.sqrt(wts)[:, None] * fac.log_mag2(th, w2, True)[1]

    lo, hi = _bounds(fac, w2)
    th0 = np.clip(th0, lo + 1e-6, hi - 1e-6)
    v0, _ = fac.log_mag2(th0, w2, False)
    th0[-1] = np.clip(0.5 * np.sum(wts * (logy - v0)) / np.sum(wts), lo[-1], hi[-1])
    sol = sopt.least_squares(
        res,
        th0,
        jac=jac,
        bounds=(lo, hi),
        method="trf",
        x_scale="jac",
        max_nfev=200,
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
    )
    return sol.x, float(np.sum(sol.fun**2) / np.mean(wts))


def _fit_order(w2, logy, wts, n: int, rel: int, previous=None):
    """Steps 1 and 2 for ``n`` poles from several starts; returns (theta, factors, rss).

    Starts: the vector fit of the data, that of the data smoothed over ~1 % of the grid
    (noise in a measured PSD can mislead the pole relocation), resonances at the most
    prominent peaks of the smoothed data (:func:`_peak_roots`), and the previous order's
    solution with one pole and one zero added where its residual is largest.
    """
    nz = n - rel
    fac = _Factors.of(nz, n)
    k = max(3, (logy.size // 100) | 1)
    smooth = np.convolve(np.pad(logy, k // 2, mode="edge"), np.ones(k) / k, mode="valid")
    starts = []
    for data in (logy, smooth):
        zeros, poles = _vf_roots(w2, np.exp(data), n, rel)
        starts.append(fac.pack(zeros, poles, 0.0))
    starts.append(fac.pack(*_peak_roots(w2, smooth, n, rel), 0.0))
    if previous is not None:
        pfac, pth = previous
        z, p = _roots(pfac, pth)
        r = pfac.log_mag2(pth, w2, False)[0] - logy
        wx = np.sqrt(w2[np.argmax(np.abs(r))])
        z = np.append(z, -1.05 * wx) if nz > z.size else z
        starts.append(fac.pack(z, np.append(p, -wx), 0.0))
    best = None
    for th0 in starts:
        th, rss = _refine(fac, th0, w2, logy, wts)
        if best is None or rss < best[1]:
            best = (th, rss)
    return best[0], fac, best[1]


def fit_spectral_factor(
    f_hz,
    psd,
    order: int | None = None,
    *,
    relative_degree: int = 1,
    max_order: int = 10,
    weights=None,
    averages: int | None = None,
) -> SpectralFit:
    """Fit a stable minimum-phase shaping filter to a one-sided PSD (module docstring).

    Parameters
    ----------
    f_hz : array_like, shape (L,)
        Strictly increasing positive frequencies in Hz.
    psd : array_like, shape (L,)
        One-sided PSD per Hz, ``σ² = ∫ Φ df``, positive (e.g. nm²/Hz).
    order : int, optional
        Number of poles; default chosen by the information criterion.
    relative_degree : int, optional
        Poles minus zeros, ≥ 0 (1: the PSD falls as f⁻² at high frequency; 0 allows
        a white floor, e.g. sensor noise).  A disturbance with finite variance needs 1
        or more.
    max_order : int, optional
        Largest order tried with ``order=None``.
    weights : array_like, shape (L,), optional
        Non-negative weights of the log residuals (default: equal on a log-spaced
        grid; on a linear grid every point counts alike).
    averages : int, optional
        For a Welch-type estimate, the number ``K`` of averaged periodograms: each point
        is then ``Φ χ²_{2K}/2K``, whose logarithm is biased by ``ψ(K) − ln K`` (−3 % for
        ``K = 16``); that bias is removed.  Default: no correction.

    Returns
    -------
    SpectralFit
        The factor, its order and the fit error.

    Raises
    ------
    ValueError
        If the frequencies are not positive and increasing, the PSD is not positive
        and finite, or the orders are inconsistent.

    Examples
    --------
    >>> import numpy as np, control
    >>> H = control.tf([1e3], [1.0, 200.0, 4e6])           # a resonance at 318 Hz
    >>> f = np.logspace(0.5, 4, 300)
    >>> fit = fit_spectral_factor(f, psd_of(H, f), relative_degree=2)  # H falls as f⁻²
    >>> fit.order, fit.rms_db < 1e-6
    (2, True)
    """
    f = as_finite_array(f_hz, "f_hz", ndim=1)
    if f.size < 4 or np.any(f <= 0) or np.any(np.diff(f) <= 0):
        raise ValueError("f_hz: need at least 4 positive, strictly increasing frequencies")
    y = as_finite_array(psd, "psd", ndim=1)
    if y.shape != f.shape or np.any(y <= 0):
        raise ValueError(f"psd: expected {f.size} positive values, got shape {y.shape}")
    rel = check_positive_int(relative_degree, "relative_degree", minimum=0)
    max_order = check_positive_int(max_order, "max_order")
    wts = np.ones_like(f) if weights is None else as_finite_array(weights, "weights", ndim=1)
    if wts.shape != f.shape or np.any(wts < 0) or not np.any(wts > 0):
        raise ValueError("weights: expected non-negative values, one per frequency")
    if order is not None:
        order = check_positive_int(order, "order")
        if order < rel:
            raise ValueError(f"order: {order} poles cannot have relative degree {rel}")
    w0 = _TWO_PI * np.sqrt(f[0] * f[-1])  # scaled frequency: ω / w0 spans ±half the band
    w2 = (_TWO_PI * f / w0) ** 2
    logy = np.log(y / 2.0)  # ln |H|², eq. SF1
    if averages is not None:  # E ln(χ²_{2K} / 2K) = ψ(K) − ln K
        K = check_positive_int(averages, "averages")
        logy = logy - (digamma(K) - np.log(K))
    orders = [order] if order is not None else range(max(rel, 1), max_order + 1)
    L, best, bic = f.size, None, {}
    previous = None
    for n in orders:
        th, fac, rss = _fit_order(w2, logy, wts, n, rel, previous)
        previous = (fac, th)
        bic[n] = L * np.log(max(rss / L, _EXACT)) + (2 * n - rel + 1) * np.log(L)
        if best is None or bic[n] < best[0]:
            best = (bic[n], n, th, fac, rss)
        if rss / L < _EXACT or (n >= best[1] + 2):  # exact, or two orders without a gain
            break
    _, n, th, fac, rss = best
    sys = fac.statespace(th, w0)
    rms_db = 10.0 / np.log(10.0) * np.sqrt(rss / L)
    return SpectralFit(sys, n, rel, float(rms_db), bic)
