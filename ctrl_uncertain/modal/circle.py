"""SDOF circle fit of one mode (paper eqs. 2–5, Fig. 2).

Near a resonance a receptance FRF is dominated by one mode plus a constant; with
structural damping (eq. 2) the locus ``b0 / (ωn² − ω² + j η ωn²)`` is exactly a
circle of radius ``R = |b0| / (2 η ωn²)``. About its centre the angle obeys

    θ(ω²) = 2 atan((ωn² − ω²) / (η ωn²)) + const,

so the sweep rate γ = dθ/d(ω²) (eq. 3) peaks at ω = ωn with |γ_max| = 2/(η ωn²)
(eq. 4), and b0 = 2 R ωn² η (eq. 5). The points come from the dense nominal
curve (§II.B), not from the sparse data.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .._validation import as_finite_array, check_frequencies

__all__ = [
    "CircleFit",
    "fit_circle",
    "sweep_rate",
    "circle_fit_mode",
    "rigid_body_constant",
]


def fit_circle(points, method: str = "hyper") -> tuple[complex, float]:
    """Algebraic least-squares circle through points of the complex plane.

    Parameters
    ----------
    points : array_like of complex, shape (n,)
        At least 3 points, not all on a line.
    method : {"hyper", "taubin", "kasa"}, optional
        ``"hyper"`` (Al-Sharadqah & Chernov 2009, no essential bias), ``"taubin"``
        (Taubin 1991) or ``"kasa"`` (Kåsa 1976; biased low on short arcs, kept for
        comparison only).

    Returns
    -------
    center : complex
        Centre of the circle.
    radius : float
        Radius.

    Raises
    ------
    ValueError
        With fewer than 3 points, an unknown method, or collinear points.

    Examples
    --------
    >>> import numpy as np
    >>> from ctrl_uncertain.modal.circle import fit_circle
    >>> t = np.linspace(0, 2, 20)
    >>> c, r = fit_circle(1 + 2j + 3 * np.exp(1j * t))
    >>> bool(np.isclose(c, 1 + 2j) and np.isclose(r, 3))
    True
    """
    pts = as_finite_array(points, "points", dtype=complex, ndim=1)
    if pts.size < 3:
        raise ValueError(f"points: need at least 3 points for a circle, got {pts.size}")
    if method not in ("hyper", "taubin", "kasa"):
        raise ValueError(f"method: expected 'hyper', 'taubin' or 'kasa', got {method!r}")
    # centre and scale first: the algebraic fit is not invariant to either numerically
    mean = pts.mean()
    scale = np.sqrt(np.mean(np.abs(pts - mean) ** 2))
    if scale == 0:
        raise ValueError("points: all points coincide")
    u = (pts - mean) / scale
    x, y = u.real, u.imag
    z = x**2 + y**2
    # circle A z + B x + C y + D = 0; design matrix rows [z, x, y, 1]
    design = np.column_stack([z, x, y, np.ones_like(x)])
    moment = design.T @ design / x.size
    zbar = z.mean()
    if method == "kasa":
        # Kåsa: minimise Σ (z + B x + C y + D)², i.e. fix A = 1
        coef, *_ = np.linalg.lstsq(design[:, 1:], -z, rcond=None)
        params = np.concatenate([[1.0], coef])
    else:
        if method == "taubin":
            # Taubin constraint: mean squared gradient = 1 → N = [[4z̄, 2x̄, 2ȳ, 0], ...]
            constraint = np.array(
                [[4 * zbar, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]], float
            )
        else:
            # Hyper constraint (Al-Sharadqah & Chernov): 2·Taubin − Pratt, x̄ = ȳ = 0 here
            constraint = np.array(
                [[8 * zbar, 0, 0, 2], [0, 1, 0, 0], [0, 0, 1, 0], [2, 0, 0, 0]], float
            )
        # generalized eigenproblem M a = λ N a; the fit is the smallest λ >= 0 (exact
        # data give λ = 0 and a singular M, Taubin's N is singular: scipy handles both)
        eigvals, eigvecs = scipy.linalg.eig(moment, constraint)
        finite = np.isfinite(eigvals) & (np.abs(eigvals.imag) <= 1e-9 * (1 + np.abs(eigvals)))
        lam = np.where(finite, eigvals.real, np.inf)
        lam = np.where(lam >= -1e-10, lam, np.inf)
        if not np.isfinite(lam).any():
            raise ValueError("points: no circle fits these points (degenerate data)")
        params = eigvecs[:, int(np.argmin(lam))].real
    a, b, c, d = params
    if abs(a) < 1e-12 * np.abs(params).max():
        raise ValueError("points: points are collinear; no finite circle")
    centre_u = complex(-b / (2 * a), -c / (2 * a))
    radius_u = np.sqrt(max(b**2 + c**2 - 4 * a * d, 0.0)) / (2 * abs(a))
    return mean + scale * centre_u, float(scale * radius_u)


def sweep_rate(omega, theta) -> tuple[np.ndarray, np.ndarray]:
    """Sweep rate γ(ω²) = Δθ/Δ(ω²) between consecutive points (eq. 3).

    Parameters
    ----------
    omega : array_like, shape (n,)
        Increasing frequencies in rad/s.
    theta : array_like, shape (n,)
        Unwrapped angles about the circle centre, rad.

    Returns
    -------
    omega_mid : ndarray, shape (n - 1,)
        Midpoints ``sqrt((ω_k² + ω_{k+1}²) / 2)``.
    gamma : ndarray, shape (n - 1,)
        ``Δθ / Δ(ω²)`` in rad/(rad/s)².
    """
    omega = np.asarray(omega, dtype=float)
    w2 = omega**2
    d_w2 = np.diff(w2)
    return np.sqrt(0.5 * (w2[1:] + w2[:-1])), np.diff(np.asarray(theta, dtype=float)) / d_w2


def _parabolic_peak(x: np.ndarray, y: np.ndarray, k: int) -> tuple[float, float]:
    """Vertex of the parabola through (x, y)[k-1:k+2] — sub-grid peak refinement."""
    if k == 0 or k == x.size - 1:
        return float(x[k]), float(y[k])
    xs, ys = x[k - 1 : k + 2], y[k - 1 : k + 2]
    coef = np.polyfit(xs - xs[1], ys, 2)
    if coef[0] >= 0:
        return float(x[k]), float(y[k])
    dx = -coef[1] / (2 * coef[0])
    dx = float(np.clip(dx, xs[0] - xs[1], xs[2] - xs[1]))
    return float(xs[1] + dx), float(np.polyval(coef, dx))


@dataclass(frozen=True)
class CircleFit:
    """Result of the SDOF circle fit of one mode on one channel (eqs. 2–5).

    Parameters
    ----------
    wn : float
        Natural frequency at the sweep-rate maximum, rad/s.
    eta : float
        Loss factor η = 2/(ωn² γ_max) (eq. 4); ζ = η/2.
    b0 : float
        Modal constant 2 R ωn² η (eq. 5) with its sign.
    center : complex
        Circle centre.
    radius : float
        Circle radius R.
    omega : ndarray
        Dense frequencies used for the fit, rad/s.
    points : ndarray of complex
        The nominal-curve points at ``omega``.
    theta : ndarray
        Unwrapped angles of the points about the centre.
    arc_span : float
        Angle covered by the points used, rad.
    residual : float
        RMS of ``(|G − c| − R) / R`` over the points.
    n_data_points : int
        Measured frequencies inside the half-power band ωn(1 ± ζ).
    """

    wn: float
    eta: float
    b0: float
    center: complex
    radius: float
    omega: np.ndarray
    points: np.ndarray
    theta: np.ndarray
    arc_span: float
    residual: float
    n_data_points: int

    @property
    def zeta(self) -> float:
        """Damping ratio ζ = η/2."""
        return 0.5 * self.eta

    @property
    def sign(self) -> float:
        """Sign of the modal constant."""
        return float(np.sign(self.b0)) or 1.0

    def sweep(self) -> tuple[np.ndarray, np.ndarray]:
        """Sweep rate of the fitted points (eq. 3), for Fig. 4.

        Returns
        -------
        omega_mid, gamma : ndarray
            See :func:`sweep_rate`.
        """
        return sweep_rate(self.omega, self.theta)


def _half_power_eta(omega_mid, gamma, k):
    """η from the half-maximum width of |γ| in ω²: ω±² = ωn²(1 ± η) (eq. 3 with eq. 2)."""
    level = 0.5 * abs(gamma[k])
    mag = np.abs(gamma)
    lo = k
    while lo > 0 and mag[lo] > level:
        lo -= 1
    hi = k
    while hi < mag.size - 1 and mag[hi] > level:
        hi += 1
    w2 = omega_mid**2
    return (w2[hi] - w2[lo]) / (2.0 * w2[k]), lo == 0 or hi == mag.size - 1


def circle_fit_mode(
    omega,
    points,
    *,
    width: float = 2.0,
    method: str = "hyper",
    data_omega=None,
    min_arc: float = np.pi / 2,
) -> CircleFit:
    """SDOF modal parameters from dense points of one resonance (eqs. 2–5).

    The peak is first located where the points are furthest apart (the sweep
    rate is largest, whatever the centre); a first η from the half-power width
    of that speed selects the points with ω² within ωn²(1 ± width·η) — an arc
    of 4 atan(width) (254° for width 2) — which are circle-fitted. Angles about
    the centre, unwrapped, give γ(ω²); ωn is at ``|γ|`` max, refined by a parabola
    through the three highest values; then eqs. 4 and 5.

    Parameters
    ----------
    omega : array_like, shape (n,)
        Dense increasing frequencies in rad/s covering the mode's band.
    points : array_like of complex, shape (n,)
        Nominal-curve values at ``omega``.
    width : float, optional
        Half-width of the fitted arc in units of η (see above).
    method : {"hyper", "taubin", "kasa"}, optional
        Circle fit, see :func:`fit_circle`.
    data_omega : array_like, optional
        Measured frequencies, to count the data points inside the half-power band.
    min_arc : float, optional
        Warn when the points used cover less than this angle (rad).

    Returns
    -------
    CircleFit
        Parameters and diagnostics.

    Raises
    ------
    ValueError
        If the sweep rate peaks at the band edge (no resonance inside the band) or
        the points are too few.
    """
    omega = check_frequencies(omega, "omega", min_points=8)
    pts = as_finite_array(points, "points", dtype=complex, ndim=1)
    if pts.size != omega.size:
        raise ValueError(f"points: {pts.size} values for {omega.size} frequencies")
    # the speed |ΔG|/Δ(ω²) is R·|γ|: its maximum locates ωn without knowing the centre
    speed = np.abs(np.diff(pts)) / np.diff(omega**2)
    mid = np.sqrt(0.5 * (omega[1:] ** 2 + omega[:-1] ** 2))
    k = int(np.argmax(speed))
    if k < 2 or k > speed.size - 3:
        raise ValueError(
            f"omega: the sweep rate peaks at the band edge ({mid[k]:.6g} rad/s): "
            "no resonance inside the band"
        )
    eta0, clipped = _half_power_eta(mid, speed, k)
    w2_peak = mid[k] ** 2
    keep = np.abs(omega**2 - w2_peak) <= width * eta0 * w2_peak
    if keep.sum() < 8:
        # too few dense points in the arc: take the 8 nearest
        keep = np.zeros(omega.size, bool)
        keep[np.argsort(np.abs(omega - mid[k]))[:8]] = True
    w_fit, g_fit = omega[keep], pts[keep]
    center, radius = fit_circle(g_fit, method)
    theta = np.unwrap(np.angle(g_fit - center))
    w_mid, gamma = sweep_rate(w_fit, theta)
    kk = int(np.argmax(np.abs(gamma)))
    # sub-grid refinement of the maximum in the ω² variable, where γ is symmetric
    w2_n, gamma_max = _parabolic_peak(w_mid**2, np.abs(gamma), kk)
    wn = float(np.sqrt(w2_n))
    eta = 2.0 / (w2_n * gamma_max)  # eq. 4
    # sign: at ωn the point sits at −90° from the centre for b0 > 0 (eq. 2 at ω = ωn)
    g_n = np.interp(wn, w_fit, g_fit.real) + 1j * np.interp(wn, w_fit, g_fit.imag)
    sign = -np.sign((g_n - center).imag) or 1.0
    b0 = sign * 2.0 * radius * w2_n * eta  # eq. 5
    arc = float(theta.max() - theta.min())
    residual = float(np.sqrt(np.mean((np.abs(g_fit - center) - radius) ** 2)) / radius)
    n_data = 0
    if data_omega is not None:
        d = np.asarray(data_omega, dtype=float)
        n_data = int(np.sum(np.abs(d - wn) <= 0.5 * eta * wn))
    if arc < min_arc or clipped:
        warnings.warn(
            f"mode at {wn / (2 * np.pi):.1f} Hz poorly resolved: arc of "
            f"{np.degrees(arc):.0f} deg inside the band; widen the band",
            stacklevel=2,
        )
    return CircleFit(
        wn,
        float(eta),
        float(b0),
        complex(center),
        radius,
        w_fit,
        g_fit,
        theta,
        arc,
        residual,
        n_data,
    )


def rigid_body_constant(omega, response) -> tuple[float, float]:
    """Modal constant of a rigid-body mode ``b0 / s²`` by least squares.

    ``−ω² G(jω) ≈ b0 − ω² c`` in the band: the constant c absorbs the static
    compliance of the flexible modes, which a fit of ``−ω²G`` to a constant alone
    would pick up (about (f/f₁)² relative; notes/findings.md).

    Parameters
    ----------
    omega : array_like, shape (n,)
        Frequencies of the band, rad/s.
    response : array_like of complex, shape (n,)
        FRF values (data or nominal) in the band.

    Returns
    -------
    b0 : float
        Rigid-body modal constant.
    compliance : float
        The fitted static compliance c of the other modes.

    Raises
    ------
    ValueError
        With fewer than 3 points.
    """
    omega = check_frequencies(omega, "omega", min_points=3)
    g = as_finite_array(response, "response", dtype=complex, ndim=1)
    y = (-(omega**2) * g).real
    design = np.column_stack([np.ones_like(omega), -(omega**2)])
    scale = np.abs(design).max(axis=0)
    coef, *_ = np.linalg.lstsq(design / scale, y, rcond=None)
    coef = coef / scale
    return float(coef[0]), float(coef[1])
