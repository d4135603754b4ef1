"""Modal sums: frequency response, exact ZOH image and canonical realization (eqs. 1, 6).

Shared by the synthetic data generators and the modal-model stage, so that both
evaluate exactly the same expression

    G(s) = sum_k R_k / (s^2 + 2 zeta_k wn_k s + wn_k^2) + D,

with ``R_k`` the (ny, nu) real residue (modal constant) matrix of mode k. A rigid-body
mode is the case wn = zeta = 0, i.e. ``R_k / s^2``. Through a zero-order hold every term
has an exact image (eqs. Z1–Z4 of :mod:`ctrl_uncertain.modal.polish`).

A fractional computation delay (eq. M1 of :mod:`ctrl_uncertain.data.measurement`,
``τ = d h + ε``, ``0 < ε < h``): per mode, with the 2-state realization (x, ẋ) of
``1/den`` (``B = [0, 1]ᵀ``; ``C = [1, 0]`` for 1/den, ``[0, 1]`` for s/den), the exactly
sampled response times ``e^{jωτ}`` (the known delay removed, as the fits see the data) is

    e^{jωε} z⁻¹ C (zI − Φ)⁻¹ (Γ₀ z + Γ₁) = z^{ε/h − 1} (n₂ z² + n₁ z + n₀) / den_h(z),   (ZD)

``Φ = e^{Ah}``, ``Γ₀ = Γ(h − ε) = [p, g](h − ε)``, ``Γ₁ = Γ(h) − Γ₀``, with the step
response ``p(t) = (1 − e^{−σt}(cos ωd t + σ sin ωd t/ωd))/ωn²`` of 1/den and its
derivative ``g(t) = e^{−σt} sin ωd t/ωd`` (scalar exponentials: vectorised over modes and
frequencies, no matrix exponential); ``e^{jωε} = z^{ε/h}`` on the principal branch
(ωh < π). A feedthrough D is seen as ``D z^{ε/h − 1}``. With ε = 0 these are eqs. Z1–Z4.

Aliased modes of sampled data (§III.B): through a zero-order hold of hold time h
(``Measurement.hold_time``) a continuous pole ``λ = −σ + jωd`` becomes the z-domain
pole ``e^{λh}``, whose angle ``ωd h`` is only known modulo 2π. In the data (frequencies
below π/h) the mode therefore shows at the apparent damped frequency ``ωa ∈ (0, π/h)``
with the same decay rate σ,

    ωd = (n + 1) π/h − ωa   for odd n,      ωd = n π/h + ωa   for even n,          (A1)

where the image index ``n = floor(ωd h / π)`` says in which band ``(nπ/h, (n + 1)π/h)``
the continuous mode lies (n = 0: an ordinary mode, ωd = ωa). The ZOH image of the
continuous mode (eqs. Z1–Z3 of :mod:`ctrl_uncertain.modal.polish`) has the same poles
as an ordinary mode at ωa but another numerator, so a mode declared as an alias
(:attr:`~ctrl_uncertain.modal.spec.ModeSpec.alias`) is fitted as the continuous mode, with a
physical ωn, ζ and modal constant.
"""

from __future__ import annotations

import control
import numpy as np

__all__ = [
    "alias_index",
    "apparent_pole",
    "continuous_pole",
    "delay_factor",
    "find_mode",
    "modal_frequency_response",
    "modal_statespace",
    "modal_zoh_response",
    "realization_response",
    "zoh_basis",
    "zoh_delay_coefficients",
    "zoh_mode_coefficients",
]


def find_mode(modes, name: str):
    """The entry of ``modes`` whose ``.name`` is ``name``.

    Parameters
    ----------
    modes : sequence
        Objects with a ``name`` attribute.
    name : str
        Name to look for.

    Returns
    -------
    object
        The first match.

    Raises
    ------
    ValueError
        If no mode has that name (the message lists the names).
    """
    for m in modes:
        if m.name == name:
            return m
    raise ValueError(f"name: no mode {name!r}; modes are {[m.name for m in modes]}")


def modal_frequency_response(
    s: np.ndarray,
    wn: np.ndarray,
    zeta: np.ndarray,
    residues: np.ndarray,
    feedthrough: np.ndarray | None = None,
) -> np.ndarray:
    """Evaluate a modal sum on complex frequencies, vectorised over a batch.

    Parameters
    ----------
    s : ndarray, shape (L,)
        Complex frequencies, e.g. ``1j * omega``.
    wn, zeta : ndarray, shape (..., N)
        Natural frequencies (rad/s) and damping ratios of N modes; leading
        dimensions are batch dimensions (plants).
    residues : ndarray, shape (..., N, ny, nu)
        Modal constants ``b0`` per mode and channel.
    feedthrough : ndarray, shape (..., ny, nu), optional
        Constant term ``D``.

    Returns
    -------
    ndarray, shape (..., ny, nu, L)
        The complex frequency response.
    """
    s = np.asarray(s, dtype=complex)
    wn = np.asarray(wn, dtype=float)[..., None]
    zeta = np.asarray(zeta, dtype=float)[..., None]
    # eq. 1 with eta = 2 zeta: 1 / (s^2 + 2 zeta wn s + wn^2), shape (..., N, L)
    inv_den = 1.0 / (s**2 + 2.0 * zeta * wn * s + wn**2)
    response = np.einsum("...kij,...kl->...ijl", np.asarray(residues, dtype=float), inv_den)
    if feedthrough is not None:
        response = response + np.asarray(feedthrough, dtype=float)[..., None]
    return response


def _factor_residue(residue: np.ndarray, rtol: float = 1e-12) -> list[tuple]:
    """Split a residue matrix into rank-one terms ``c b^T`` with ``c`` normalised.

    For one output (the common case) this is ``c = [1]``, ``b = residue[0]``.
    """
    ny = residue.shape[0]
    if ny == 1:
        return [(np.ones(1), residue[0].copy())]
    u, sv, vt = np.linalg.svd(residue)
    scale = sv[0] if sv.size else 0.0
    terms = []
    for r in range(sv.size):
        if sv[r] <= rtol * max(scale, np.finfo(float).tiny):
            break
        c = u[:, r] * sv[r]
        b = vt[r]
        # normalise c so its first significant entry is 1 (makes the factor unique)
        lead = int(np.argmax(np.abs(c) > rtol * np.abs(c).max()))
        terms.append((c / c[lead], b * c[lead]))
    if not terms:
        terms.append((np.eye(ny)[0], np.zeros(residue.shape[1])))
    return terms


def modal_statespace(wn, zeta, residues, feedthrough=None) -> control.StateSpace:
    """Canonical modal realization of a modal sum (DESIGN.md, paper eq. 6).

    One 2x2 block per mode (per rank-one term of its residue when there are several
    outputs), states (x, xdot): ``A_k = [[0, 1], [-wn^2, -2 zeta wn]]``, the second
    row of ``B_k`` holds the modal constants, ``C_k = [c, 0]`` picks position.

    Parameters
    ----------
    wn, zeta : array_like, shape (N,)
        Natural frequencies (rad/s) and damping ratios; 0 and 0 for a rigid-body mode.
    residues : array_like, shape (N, ny, nu)
        Modal constants.
    feedthrough : array_like, shape (ny, nu), optional
        Feedthrough ``D``.

    Returns
    -------
    control.StateSpace
        The realization, with 2 states per block.
    """
    wn = np.asarray(wn, dtype=float).ravel()
    zeta = np.asarray(zeta, dtype=float).ravel()
    residues = np.asarray(residues, dtype=float)
    n_modes, ny, nu = residues.shape
    blocks = []
    for k in range(n_modes):
        a_k = np.array([[0.0, 1.0], [-(wn[k] ** 2), -2.0 * zeta[k] * wn[k]]])
        for c, b in _factor_residue(residues[k]):
            b_k = np.zeros((2, nu))
            b_k[1] = b
            c_k = np.zeros((ny, 2))
            c_k[:, 0] = c
            blocks.append((a_k, b_k, c_k))
    n = 2 * len(blocks)
    a = np.zeros((n, n))
    b = np.zeros((n, nu))
    c = np.zeros((ny, n))
    for idx, (a_k, b_k, c_k) in enumerate(blocks):
        sl = slice(2 * idx, 2 * idx + 2)
        a[sl, sl] = a_k
        b[sl] = b_k
        c[:, sl] = c_k
    d = np.zeros((ny, nu)) if feedthrough is None else np.asarray(feedthrough, dtype=float)
    return control.ss(a, b, c, d)


def zoh_mode_coefficients(wn, zeta, sample_time: float):
    """Coefficients of the ZOH images of ``1/den(s)`` and ``s/den(s)`` (eqs. Z1–Z3).

    ``den(s) = s² + 2ζωn s + ωn²``; valid for every ζ > 0 (underdamped, critically
    damped and overdamped), vectorised over modes.

    Parameters
    ----------
    wn : array_like, shape (N,)
        Natural frequencies, rad/s (positive).
    zeta : array_like, shape (N,)
        Damping ratios (positive).
    sample_time : float
        Sample time T in s (same time unit as ``1/wn``); for a multirate hold
        the hold time h = T/N (eq. M2 of :mod:`ctrl_uncertain.data.measurement`).

    Returns
    -------
    d1, d0 : ndarray, shape (N,)
        ``den_T(z) = z² + d1 z + d0`` (eq. Z1): ``d1 = −2a cos ωdT``, ``d0 = a²``.
    n1, n0 : ndarray, shape (N,)
        ``ZOH[1/den] = (n1 z + n0)/den_T`` (eq. Z2).
    m : ndarray, shape (N,)
        ``ZOH[s/den] = m (z − 1)/den_T`` (eq. Z3), ``m = a sin(ωdT)/ωd``.
    """
    wn = np.asarray(wn, dtype=float)
    zeta = np.asarray(zeta, dtype=float)
    t = float(sample_time)
    sigma = zeta * wn
    wd = wn * np.sqrt((1.0 - zeta**2).astype(complex))  # imaginary when overdamped
    a = np.exp(-sigma * t)
    cos = np.cos(wd * t).real
    sin_over = (t * np.sinc(wd * t / np.pi)).real  # sin(ωd T)/ωd, → T at ζ = 1
    d1 = -2.0 * a * cos
    d0 = a * a
    n1 = (1.0 - a * (cos + sigma * sin_over)) / wn**2
    n0 = (d0 - a * (cos - sigma * sin_over)) / wn**2
    m = a * sin_over
    return d1, d0, n1, n0, m


def zoh_basis(z, wn, zeta, sample_time: float, fraction: float = 0.0):
    """ZOH images of ``1/den(s)`` and ``s/den(s)`` on the unit circle (eqs. Z1–Z3, ZD).

    Parameters
    ----------
    z : ndarray, shape (L,)
        Points ``e^{jωT}``.
    wn, zeta : array_like, shape (N,)
        Continuous natural frequencies (rad/s) and damping ratios.
    sample_time : float
        Sample time T, s (the hold time h = T/N for a multirate hold, with
        ``z = e^{jωh}``).
    fraction : float, optional
        Fractional part ε (``0 ≤ ε < h``, s) of a delay of the held input: the images
        are then those of eq. ZD (the exactly sampled response times ``e^{jωτ}``;
        ``z = e^{jωh}`` with ωh < π). Default 0.

    Returns
    -------
    h_b, h_a : ndarray, shape (N, L)
        ``ZOH[1/den](z)`` and ``ZOH[s/den](z)``.
    """
    if fraction:
        return _delay_basis(
            z, np.asarray(wn, float), np.asarray(zeta, float), sample_time, fraction
        )
    d1, d0, n1, n0, m = zoh_mode_coefficients(wn, zeta, sample_time)
    z = np.asarray(z)[None]
    den = z**2 + d1[:, None] * z + d0[:, None]
    return (n1[:, None] * z + n0[:, None]) / den, m[:, None] * (z - 1.0) / den


def _step_parts(wn, zeta, t: float):
    """``e^{−σt} cos ωd t`` and ``e^{−σt} sin(ωd t)/ωd`` for every ζ ≥ 0 (→ t e^{−σt} as ωd → 0).

    Overdamped (ζ > 1, ``ωd = jβ``): from the two real exponents ``r₁ = −ωn/(ζ + √(ζ² − 1))``
    and ``r₁ − 2β``, ``e^{r₁t}(1 ± e^{−2βt})/2`` and ``e^{r₁t}(−expm1(−2βt))/(2β)`` — no
    ``0 · ∞`` when ``e^{−σt}`` underflows while ``cosh βt`` overflows.
    """
    wn, zeta = np.asarray(wn, float), np.asarray(zeta, float)
    sigma = zeta * wn
    under = zeta <= 1.0
    wd = wn * np.sqrt(np.where(under, 1.0 - zeta**2, 0.0))
    a = np.exp(-sigma * t)
    cos_u, sin_u = a * np.cos(wd * t), a * t * np.sinc(wd * t / np.pi)
    root = np.sqrt(np.where(under, 0.0, zeta**2 - 1.0))
    beta = wn * root
    slow = np.exp(-np.divide(wn, zeta + root, out=np.zeros_like(wn), where=~under) * t)
    fast = np.exp(-2.0 * beta * t)
    over = np.where(beta > 0, -np.expm1(-2.0 * beta * t) / np.where(beta > 0, 2 * beta, 1.0), t)
    return np.where(under, cos_u, 0.5 * slow * (1.0 + fast)), np.where(under, sin_u, slow * over)


def zoh_delay_coefficients(wn, zeta, sample_time: float, fraction: float):
    """Coefficients of the images of ``1/den`` and ``s/den`` with a fractional delay (eq. ZD).

    ``den(s) = s² + 2ζωn s + ωn²`` (``wn = 0``: the rigid body 1/s², whose s/den part is
    ``1/s``); vectorised over modes.

    Parameters
    ----------
    wn, zeta : array_like, shape (N,)
        Natural frequencies (rad/s, ≥ 0) and damping ratios (> 0 unless ``wn = 0``).
    sample_time : float
        Hold time h in s.
    fraction : float
        The fractional part ε of the delay, ``0 ≤ ε < h``, in s.

    Returns
    -------
    d1, d0 : ndarray, shape (N,)
        ``den_h(z) = z² + d1 z + d0``, the poles of ``Φ = e^{Ah}``.
    n2, n1, n0 : ndarray, shape (N,)
        Image of 1/den: ``z^{ε/h − 1} (n2 z² + n1 z + n0) / den_h`` (eq. ZD).
    m2, m1, m0 : ndarray, shape (N,)
        Image of s/den: ``z^{ε/h − 1} (m2 z² + m1 z + m0) / den_h``.
    """
    wn, zeta = np.asarray(wn, float), np.asarray(zeta, float)
    h, eps = float(sample_time), float(fraction)
    rigid = wn == 0
    w2 = np.where(rigid, 1.0, wn**2)
    sigma = zeta * wn

    def gamma(t):  # Γ(t) = [p(t), g(t)], p = step response of 1/den, g = p'
        cos, sin_over = _step_parts(wn, zeta, t)  # both times e^{−σt}
        p = np.where(rigid, 0.5 * t * t, (1.0 - (cos + sigma * sin_over)) / w2)
        return p, sin_over

    cos, sin_over = _step_parts(wn, zeta, h)
    # Φ = e^{−σh} [cos ωd h I + (sin ωd h/ωd)(A + σI)], A + σI = [[σ, 1], [−ωn², −σ]]
    f11, f12 = cos + sigma * sin_over, sin_over
    f21, f22 = -(wn**2) * sin_over, cos - sigma * sin_over
    p0, g0 = gamma(h - eps)  # Γ₀ = Γ(h − ε)
    ph, gh = gamma(h)
    p1, g1 = ph - p0, gh - g0  # Γ₁ = Γ(h) − Γ(h − ε) = e^{A(h−ε)} Γ(ε)
    # C adj(zI − Φ) (Γ₀ z + Γ₁), adj = [[z − Φ22, Φ12], [Φ21, z − Φ11]], C = [1, 0] / [0, 1]
    n2, n1, n0 = p0, p1 - f22 * p0 + f12 * g0, -f22 * p1 + f12 * g1
    m2, m1, m0 = g0, f21 * p0 + g1 - f11 * g0, f21 * p1 - f11 * g1
    return -(f11 + f22), f11 * f22 - f12 * f21, n2, n1, n0, m2, m1, m0


def delay_factor(z, sample_time: float, fraction: float) -> np.ndarray:
    """``z^{ε/h − 1}`` (= ``e^{−jω(h − ε)}`` for ``z = e^{jωh}``, ωh < π), 1 when ε = 0 (eq. ZD).

    Parameters
    ----------
    z : ndarray
        Points ``e^{jωh}``.
    sample_time : float
        Hold time h in s.
    fraction : float
        The fractional part ε of the delay in s.

    Returns
    -------
    ndarray
        The factor on the feedthrough and on every numerator of eq. ZD.
    """
    z = np.asarray(z, complex)
    if not fraction:
        return np.ones_like(z)
    return z ** (float(fraction) / float(sample_time) - 1.0)


def _delay_basis(z, wn, zeta, sample_time: float, fraction: float):
    """Images (eq. ZD) of 1/den and s/den, shape (N, L) each."""
    d1, d0, n2, n1, n0, m2, m1, m0 = (
        c[:, None] for c in zoh_delay_coefficients(wn, zeta, sample_time, fraction)
    )
    z = np.asarray(z, complex)[None]
    q = delay_factor(z, sample_time, fraction) / (z * (z + d1) + d0)
    return ((n2 * z + n1) * z + n0) * q, ((m2 * z + m1) * z + m0) * q


def modal_zoh_response(
    z, hold_time, wn, zeta, residues, feedthrough=None, fraction: float = 0.0
) -> np.ndarray:
    """Exact ZOH image of a modal sum (eqs. Z1–Z4 of :mod:`ctrl_uncertain.modal.polish`).

    Parameters
    ----------
    z : ndarray, shape (L,)
        Points ``e^{jωh}`` on the unit circle.
    hold_time : float
        Hold time h in s.
    wn, zeta : ndarray, shape (N,)
        Natural frequencies (rad/s) and damping ratios; ``wn = 0`` is a rigid-body mode.
    residues : ndarray, shape (N, ny, nu)
        Modal constants.
    feedthrough : ndarray, shape (ny, nu), optional
        Constant term (``D``, or ``D z^{ε/h − 1}`` with a fractional delay).
    fraction : float, optional
        Fractional part ε (``0 ≤ ε < h``, s) of the delay of the held input: the
        result is then the exactly sampled response times ``e^{jωτ}`` (eq. ZD of this
        module; multiply by ``e^{−jωτ}`` for the data). Default 0: the plain ZOH image.

    Returns
    -------
    ndarray, shape (ny, nu, L)
        ``G_h(z)``, the ZOH discretisation at h of the continuous modal sum (with the
        fractional delay inside the hold, known delay removed).
    """
    z = np.asarray(z, complex)
    wn, zeta = np.asarray(wn, float), np.asarray(zeta, float)
    residues = np.asarray(residues, float)
    if fraction:
        # eq. ZD; the rigid body is wn = 0 in the same coefficients
        cols, _ = _delay_basis(z, wn, zeta, hold_time, fraction)
    else:
        rigid = wn == 0
        cols = np.empty((wn.size, z.size), complex)
        if np.any(~rigid):
            cols[~rigid], _ = zoh_basis(z, wn[~rigid], zeta[~rigid], hold_time)
        cols[rigid] = hold_time**2 * (z + 1.0) / (2.0 * (z - 1.0) ** 2)  # eq. Z4
    out = np.einsum("kij,kl->ijl", residues, cols)
    if feedthrough is not None:
        feed = np.asarray(feedthrough, float)[..., None]
        out = out + feed * delay_factor(z, hold_time, fraction)
    return out


def alias_index(wd, hold_time: float) -> np.ndarray:
    """Image index ``n = floor(ωd h / π)`` of continuous damped frequencies (eq. A1).

    Parameters
    ----------
    wd : array_like
        Damped frequencies ``ωn √(1 − ζ²)`` in rad/s.
    hold_time : float
        Hold time h in s.

    Returns
    -------
    ndarray of int
        0 below the Nyquist frequency π/h, 1 between π/h and 2π/h, ...
    """
    return np.floor(np.asarray(wd, float) * hold_time / np.pi).astype(int)


def _polar(wd, sigma):
    wn = np.hypot(wd, sigma)
    return wn, sigma / wn


def apparent_pole(wn, zeta, hold_time: float) -> tuple[np.ndarray, np.ndarray]:
    """(ωn, ζ) of the ordinary mode with the same z-domain pole (eq. A1, folded).

    Parameters
    ----------
    wn, zeta : array_like
        Continuous natural frequencies (rad/s) and damping ratios (ζ < 1).
    hold_time : float
        Hold time h in s.

    Returns
    -------
    wn_a, zeta_a : ndarray
        Apparent natural frequency and damping ratio (same decay rate σ = ζωn).
    """
    wn, zeta = np.asarray(wn, float), np.asarray(zeta, float)
    sigma, wd = zeta * wn, wn * np.sqrt(1.0 - zeta**2)
    period = 2.0 * np.pi / hold_time
    folded = np.mod(wd, period)
    wa = np.where(folded > 0.5 * period, period - folded, folded)  # eq. A1 inverted
    return _polar(wa, sigma)


def continuous_pole(wn_a, zeta_a, alias: int, hold_time: float) -> tuple[float, float]:
    """(ωn, ζ) of the continuous mode of image ``alias`` behind an apparent pole (eq. A1).

    Parameters
    ----------
    wn_a, zeta_a : float
        Apparent natural frequency (rad/s, below π/h) and damping ratio.
    alias : int
        Image index n ≥ 0 (0 returns the apparent pole unchanged).
    hold_time : float
        Hold time h in s.

    Returns
    -------
    wn, zeta : float
        The continuous mode, ``ωd ∈ (nπ/h, (n + 1)π/h)``, same σ.

    Raises
    ------
    ValueError
        If ``alias`` is negative or the apparent pole is overdamped.

    Examples
    --------
    >>> import numpy as np
    >>> h = 1 / 50.4e3
    >>> wn, zeta = continuous_pole(2 * np.pi * 6.4e3, 0.1, 1, h)
    >>> wa, za = apparent_pole(wn, zeta, h)
    >>> bool(np.isclose(wa, 2 * np.pi * 6.4e3) and np.isclose(za, 0.1))
    True
    """
    if int(alias) != alias or alias < 0:
        raise ValueError(f"alias: expected an integer >= 0, got {alias!r}")
    if not zeta_a < 1.0:
        raise ValueError(f"zeta_a: an overdamped pole has no image, got {zeta_a!r}")
    sigma, wa = zeta_a * wn_a, wn_a * np.sqrt(1.0 - zeta_a**2)
    half = np.pi / hold_time
    wd = (alias + 1) * half - wa if alias % 2 else alias * half + wa  # eq. A1
    wn, zeta = _polar(wd, sigma)
    return float(wn), float(zeta)


def _blocks(a: np.ndarray) -> list[slice] | None:
    """The diagonal blocks (1×1 or 2×2) of a block-diagonal A, or None if it is not."""
    n = a.shape[0]
    out, k = [], 0
    while k < n:
        size = 2 if k + 1 < n and (a[k, k + 1] != 0 or a[k + 1, k] != 0) else 1
        out.append(slice(k, k + size))
        k += size
    mask = np.zeros_like(a, dtype=bool)
    for sl in out:
        mask[sl, sl] = True
    return out if not np.any(a[~mask]) else None


def _block_response(x, ak, bk, ck) -> np.ndarray:
    """``C_k (xI − A_k)⁻¹ B_k`` of one diagonal block, shape (ny, nu, L)."""
    if ak.shape == (2, 2):
        # (xI − A)⁻¹ = adj / det, adj = [[x − a22, a12], [a21, x − a11]]
        det = (x - ak[0, 0]) * (x - ak[1, 1]) - ak[0, 1] * ak[1, 0]
        r00, r11 = (x - ak[1, 1]) / det, (x - ak[0, 0]) / det
        r01, r10 = ak[0, 1] / det, ak[1, 0] / det
        res = np.array([[r00, r01], [r10, r11]])  # (2, 2, L)
        return np.einsum("ik,klL,lj->ijL", ck, res, bk)
    if ak.shape == (1, 1):
        return np.einsum("i,j,L->ijL", ck[:, 0], bk[0], 1.0 / (x - ak[0, 0]))
    eye = np.eye(ak.shape[0])
    sol = np.linalg.solve(x[:, None, None] * eye - ak, np.broadcast_to(bk, (x.size,) + bk.shape))
    return np.einsum("ik,Lkj->ijL", ck, sol)


def realization_response(
    a, b, c, d, omega, hold_time: float | None = None, fraction: float = 0.0
) -> np.ndarray:
    """``C (xI − A)⁻¹ B + D`` of a (block-diagonal) realization at ``x = jω`` or its ZOH.

    For a block-diagonal A (1×1 and 2×2 blocks, as the modal realizations of this
    package) every block is evaluated in closed form, vectorised over frequencies;
    otherwise by a stacked solve. With ``hold_time`` the realization is first discretised
    exactly (ZOH, ``A_h = e^{Ah}``, ``B_h = ∫₀ʰ e^{At} dt B``, block by block) and
    evaluated at ``z = e^{jωh}`` (eqs. M1, M2 of :mod:`ctrl_uncertain.data.measurement`).

    Parameters
    ----------
    a, b, c, d : ndarray
        State-space matrices.
    omega : ndarray, shape (L,)
        Frequencies, rad/s.
    hold_time : float, optional
        Hold time h of a sampled-data measurement.
    fraction : float, optional
        With ``hold_time``: the fractional part ε (s) of a delay of the held input. The
        result is then the exactly sampled response times ``e^{jωτ}`` (eq. ZD of this
        module): ``z^{ε/h − 1} [C (zI − Φ)⁻¹ (Γ₀ z + Γ₁) + D]``, ``Γ₀ = Γ(h − ε)``,
        ``Γ₁ = Γ(h) − Γ₀``. Default 0.

    Returns
    -------
    ndarray, shape (ny, nu, L)
        The response (no delay; the known delay removed).
    """
    import scipy.linalg

    a, b, c, d = (np.asarray(m, float) for m in (a, b, c, d))
    omega = np.asarray(omega, float)
    x = 1j * omega if hold_time is None else np.exp(1j * omega * hold_time)
    frac = 0.0 if hold_time is None else float(fraction)
    out = np.broadcast_to(d[..., None], d.shape + (omega.size,)).astype(complex)
    blocks = _blocks(a) if a.size else []
    if blocks is None:
        blocks = [slice(0, a.shape[0])]
    nu = b.shape[1]
    for sl in blocks:
        ak, bk, ck = a[sl, sl], b[sl], c[:, sl]
        if hold_time is None:
            out = out + _block_response(x, ak, bk, ck)
            continue
        m = ak.shape[0]
        big = np.zeros((m + nu, m + nu))
        big[:m, :m], big[:m, m:] = ak, bk
        phi = scipy.linalg.expm(big * hold_time)  # [[Φ, Γ(h)], [0, I]]
        if not frac:
            out = out + _block_response(x, phi[:m, :m], phi[:m, m:], ck)
            continue
        g0 = scipy.linalg.expm(big * (hold_time - frac))[:m, m:]  # Γ₀ = Γ(h − ε)
        # C (zI − Φ)⁻¹ (Γ₀ z + Γ₁), Γ₁ = Γ(h) − Γ₀ (eq. ZD before the factor z^{ε/h − 1})
        out = out + x * _block_response(x, phi[:m, :m], g0, ck)
        out = out + _block_response(x, phi[:m, :m], phi[:m, m:] - g0, ck)
    return out * delay_factor(x, hold_time, frac) if frac else out
