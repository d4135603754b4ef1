"""Nominal curve G_nom(jω): a smooth analytic fit of one FRF (paper §II.B).

The circle fit needs points of arbitrary density around each peak; the paper
takes them from a nominal curve fitted to the data, "not constrained to the
form in (1)". The curve must smooth the noise, not interpolate it, so we use a
*fixed-order* weighted least-squares rational fit: relaxed vector fitting
(Gustavsen & Semlyen 1999; Gustavsen 2006), i.e. Sanathanan–Koerner iterations
with pole relocation,

    f(s) ≈ Σ_n c_n / (s − a_n) + d,

weighted by 1/|F| so that the fit error is relative, like the measurement noise
(:mod:`ctrl_uncertain.modal.vector_fitting`).
With P free parameters and L points the fit keeps a fraction ≈ sqrt(P / L) of
the noise (0.1 for P = 40, L = 4000), which is what makes the resampled points
useful. (AAA interpolates: at an rtol below the noise it needs ~80 terms and
returns spurious pole–zero doublets; see notes/findings.md.)

The order is either given or grown until the fit's residual is white at the noise
level (:mod:`ctrl_uncertain.modal.whiteness`, eqs. W1–W2): the noise σ comes from the
data alone (:func:`ctrl_uncertain.data.noise.estimate_noise`), never from the fit's
own misfit, so a fit that misses resonances cannot pass its misfit off as noise. Each
round adds a pole pair at the centre of every window where the normalised residual is
coherent beyond the white-noise level, and keeps the larger fit only if it lowers
``χ² = Σ |F − G|² / (σ|F|)²`` by more than the Bayesian information criterion's
``ln(2L)`` per added real parameter (σ known): so every resonance that stands above the
noise gets a pole pair, and growth stops at what the data can tell apart.
"""

from __future__ import annotations

import functools
from dataclasses import replace

import numpy as np
from scipy.signal import find_peaks

from .._validation import as_finite_array, check_frequencies, check_positive_int
from ..data.noise import estimate_noise
from .vector_fitting import NominalFit, _basis, _rigid_column, _stack, vector_fit
from .whiteness import WhitenessTest, whiteness_test

__all__ = ["NominalFit", "fit_nominal", "vector_fit"]


def _starting_poles(omega, n_pairs: int, anchors=()) -> np.ndarray:
    """Lightly damped pairs: the anchors, then log-spaced fillers across the band."""
    anchors = [float(a) for a in anchors]
    n_fill = max(n_pairs - len(anchors), 0)
    fill = np.geomspace(omega[0], omega[-1] * 1.5, n_fill + 2)[1:-1] if n_fill else []
    beta = np.sort(np.concatenate([anchors, fill]))[:n_pairs]
    return -0.01 * beta + 1j * beta


def _peak_poles(omega, f, sigma) -> np.ndarray:
    """A lightly damped start at every peak of |F| that stands out of the noise.

    On log|F| the relative noise has standard deviation σ/√2; a peak whose prominence
    exceeds 5 of those (a 5-σ detection) is a resonance, not noise. Its half-prominence
    width sets ζ.
    """
    logmag = np.log(np.abs(f))
    peaks, props = find_peaks(logmag, prominence=5.0 * sigma / np.sqrt(2.0), width=1)
    step = np.gradient(omega)[peaks]
    zeta = np.clip(0.5 * props["widths"] * step / omega[peaks], 1e-3, 0.3)
    return omega[peaks] * (-zeta + 1j * np.sqrt(1.0 - zeta**2))


def _local_pole(omega, misfit, weight, a: int, b: int) -> complex:
    """One pole pair fitted to the misfit around lines ``[a, b)`` (the window tripled)."""
    w = b - a
    lo, hi = max(a - w, 0), min(b + w, omega.size)
    centre = 0.5 * (omega[a] + omega[b - 1])
    zeta = float(np.clip((omega[b - 1] - omega[a]) / (2.0 * centre), 1e-3, 0.3))
    start = [centre * (-zeta + 1j * np.sqrt(1.0 - zeta**2))]
    sub = vector_fit(omega[lo:hi], misfit[lo:hi], start, weight=weight[lo:hi], n_iter=10)
    pairs = sub.poles[sub.poles.imag > 0]
    # a misfit at the top of the band may come from a mode above it (up to 3x the top)
    top = omega[-1] * (3.0 if hi == omega.size else 1.0) if hi == omega.size else omega[hi - 1]
    if pairs.size == 0 or not omega[lo] <= abs(pairs[0]) <= top:
        return complex(start[0])  # the local fit wandered off: keep the window's centre
    return complex(pairs[0])


def misfit_poles(omega, f, model, test: WhitenessTest, limit: int, existing=()) -> np.ndarray:
    """A starting pole for each of the ``limit`` most significant non-white regions.

    Each is a one-pair vector fit of the misfit ``F − G`` around its region, so that it
    starts at the missed resonance's own frequency and damping; poles closer to each
    other, or to one of the ``existing`` poles, than their half-power widths are one (a
    repeated pole adds nothing a relocation could not).
    """
    misfit = f - model
    weight = 1.0 / np.abs(f)
    taken = [complex(q) for q in np.asarray(existing, complex) if q.imag > 0]
    poles: list[complex] = []
    for a, b in test.regions:
        if len(poles) == limit:
            break
        p = _local_pole(omega, misfit, weight, a, b)
        if all(abs(p - q) > max(-p.real, -q.real) for q in poles + taken):
            poles.append(p)
    return np.array(poles, complex)


def above_band_pole(omega) -> complex:
    """A starting pole above the band: 1.3 times the top frequency, ζ = 0.05.

    A mode above the measured band shows in it as a smooth trend over its top (notes/
    findings.md: a mode 1 kHz above the top bends the in-band residual); one pair a
    third of the band's top above it, moderately damped, lets the fit place it.
    """
    zeta = 0.05
    return complex(1.3 * omega[-1] * (-zeta + 1j * np.sqrt(1.0 - zeta**2)))


def _prune(omega, f, poles, rigid: bool, sigma: float, rigid_hold: float = 0.0) -> np.ndarray:
    """Drop, one at a time, the pole that explains least, while it explains too little.

    With the poles fixed the residues are a linear least-squares solution; removing the
    columns S of one pole raises χ² by exactly ``x_Sᵀ (G⁻¹)_SS⁻¹ x_S`` (G the Gram
    matrix of the σ-weighted basis). A pole is kept only if that exceeds the Bayesian
    information criterion's ``ln(2L)`` per real parameter it carries (pole and
    residue: 4 for a pair, 2 for a real pole).
    """
    scale = omega[-1]
    s = 1j * omega / scale
    w = 1.0 / (sigma * np.abs(f))
    rhs = _stack(f * w)
    poles = np.asarray(poles, complex) / scale
    fixed = [np.ones((omega.size, 1))]
    if rigid:
        fixed.append(_rigid_column(s, rigid_hold * scale)[:, None])
    penalty = np.log(2 * omega.size)
    # a pole's columns do not depend on the others: one basis and Gram matrix for all,
    # each round takes the sub-matrix of the poles left
    a = _stack(np.concatenate([_basis(s, poles), *fixed], axis=1) * w[:, None])
    a = a / np.linalg.norm(a, axis=0)
    gram_all, a_rhs = a.T @ a, a.T @ rhs
    width = np.where(poles.imag == 0, 1, 2)
    start = np.concatenate([[0], np.cumsum(width)])
    cols_of = [list(range(start[i], start[i + 1])) for i in range(poles.size)]
    fixed_cols = list(range(start[-1], a.shape[1]))
    keep = list(range(poles.size))
    while len(keep) > 1:
        idx_all = [i for q in keep for i in cols_of[q]] + fixed_cols
        gram_inv = np.linalg.pinv(gram_all[np.ix_(idx_all, idx_all)], hermitian=True)
        x = gram_inv @ a_rhs[idx_all]
        cost, k = [], 0
        for q in keep:
            idx = slice(k, k + width[q])
            k = idx.stop
            block = np.linalg.pinv(np.atleast_2d(gram_inv[idx, idx]), hermitian=True)
            gain = float(x[idx] @ block @ x[idx])  # χ² lost without this pole
            cost.append(gain / (2 * width[q] * penalty))
        worst = int(np.argmin(cost))
        if cost[worst] >= 1.0:
            break
        keep.pop(worst)
    poles = poles[keep]
    return poles * scale


def _chi2(fit: NominalFit, omega, f, sigma) -> float:
    """Σ |F − G|² / (σ |F|)²: the Gaussian log-likelihood with the noise known."""
    return float(np.sum(np.abs(1.0 - fit(omega) / f) ** 2) / sigma**2)


def _bic(fit: NominalFit, omega, f, sigma) -> float:
    """Bayesian information criterion with σ known: χ² + (real parameters) ln(2L)."""
    return _chi2(fit, omega, f, sigma) + fit.n_parameters * np.log(2 * omega.size)


def _whiteness(fit: NominalFit, omega, f, sigma, alpha) -> WhitenessTest:
    return whiteness_test((f - fit(omega)) / (sigma * f), alpha)  # eq. W1


def fit_nominal(
    omega,
    response,
    *,
    n_pairs: int | None = None,
    anchors=(),
    rigid: bool = False,
    noise: float | None = None,
    alpha: float = 0.01,
    max_pairs: int | None = None,
    n_iter: int = 8,
    rigid_hold: float = 0.0,
) -> NominalFit:
    """Nominal curve of one FRF by vector fitting (paper §II.B), order by whiteness.

    Parameters
    ----------
    omega : array_like, shape (L,)
        Frequencies in rad/s.
    response : array_like of complex, shape (L,)
        Measured FRF.
    n_pairs : int, optional
        Number of complex pole pairs. Default: grown from ``len(anchors) + 2`` until the
        residual is white at the noise level (module docstring).
    anchors : sequence of float, optional
        Frequencies (rad/s) where starting poles are placed, e.g. the centres of
        the mode bands.
    rigid : bool, optional
        Model a rigid-body mode exactly by a known double pole at the origin.
    noise : float, optional
        Relative noise level σ of the data; default
        :func:`~ctrl_uncertain.data.noise.estimate_noise` of ``response``.
    alpha : float, optional
        Probability that a white residual is taken for unmodelled dynamics (eq. W2).
    max_pairs : int, optional
        Safety limit on the number of pairs; default ``L // 20`` (at least 20 lines per
        pole pair).
    n_iter : int, optional
        Vector-fitting iterations per order (the poles settle to the noise level in
        about 5 relocations on HDD-like data; more do not change the fit).
    rigid_hold : float, optional
        Hold time h of the rigid-body term (see :class:`NominalFit`; for fits in the
        Tustin variable of sampled data); default 0.

    Returns
    -------
    NominalFit
        The chosen fit, with the noise level and the final whiteness test.

    Raises
    ------
    ValueError
        On invalid frequencies or data, or too few points for the order.

    Examples
    --------
    >>> import numpy as np
    >>> from ctrl_uncertain.modal.nominal import fit_nominal
    >>> w = np.linspace(1e3, 1e5, 800)
    >>> g = 1e9 / ((1j * w) ** 2 + 2 * 0.02 * 3e4 * 1j * w + 3e4**2)
    >>> fit = fit_nominal(w, g, n_pairs=1)
    >>> bool(np.allclose(fit(w), g))
    True
    """
    omega = check_frequencies(omega, "omega", min_points=4)
    f = as_finite_array(response, "response", dtype=complex, ndim=1)
    if n_pairs is not None:
        n_pairs = check_positive_int(n_pairs, "n_pairs")
        if 4 * n_pairs + 1 >= 2 * omega.size:
            raise ValueError(f"n_pairs: {n_pairs} pole pairs need more than {omega.size} points")
        start = _starting_poles(omega, n_pairs, anchors)
        return vector_fit(omega, f, start, rigid=rigid, n_iter=n_iter, rigid_hold=rigid_hold)
    sigma = float(estimate_noise(f, omega)) if noise is None else float(noise)
    if not (np.isfinite(sigma) and sigma > 0):
        raise ValueError(f"noise: must be a positive relative level, got {noise!r}")
    if max_pairs is None:
        max_pairs = omega.size // 20
    max_pairs = check_positive_int(max_pairs, "max_pairs")
    # start: the anchors and every peak that stands out of the noise (then growth by
    # whiteness adds what the peaks hide: neighbours, modes above the band)
    start = _starting_poles(omega, max(len(anchors), 1) + 2, anchors)
    peaks = _peak_poles(omega, f, sigma)
    far = [p for p in peaks if np.all(np.abs(np.abs(start) / abs(p) - 1) > 0.5 * -p.real / abs(p))]
    start = np.concatenate([start, far])[:max_pairs]
    # the poles only need to settle well below the noise: they start the joint polish
    # while growing, a few relocations per trial suffice to rank it; the final fit
    # relocates fully
    vf = functools.partial(
        vector_fit, rigid=rigid, n_iter=max(n_iter // 2, 1), noise=sigma, rigid_hold=rigid_hold
    )
    fit = vf(omega, f, start)
    test = _whiteness(fit, omega, f, sigma, alpha)
    score = _bic(fit, omega, f, sigma)
    while not test.white:
        # at most half as many new pairs as there are: a misfit far above the noise
        # everywhere shows more peaks than missing modes; relocation sorts the rest out
        limit = min(max(2, fit.poles.size // 2), max_pairs - fit.poles.size)
        new = (
            misfit_poles(omega, f, fit(omega), test, limit, fit.poles)
            if limit > 0
            else np.array([])
        )
        best = None
        # candidates: every new pole, the most significant one, or a pair above the band
        # (the misfit of a mode above the band spreads over the top of the band)
        above = np.array([above_band_pole(omega)])
        for candidate in ((new, new[:1]) if new.size > 1 else (new,)) + (above,):
            if candidate.size == 0:
                continue
            trial = vf(omega, f, np.concatenate([fit.poles, candidate]))
            kept = _prune(omega, f, trial.poles, rigid, sigma, rigid_hold)
            if kept.size < trial.poles.size:
                trial = vf(omega, f, kept)
            trial_score = _bic(trial, omega, f, sigma)
            # a round must buy at least one pair's worth of χ² (else it only relocates)
            if trial_score < score - 4.0 * np.log(2 * omega.size):
                best = trial, trial_score
                break
        if best is None:  # no larger model pays for its parameters
            break
        fit, score = best
        test = _whiteness(fit, omega, f, sigma, alpha)
    final = vector_fit(
        omega, f, fit.poles, rigid=rigid, n_iter=n_iter, noise=sigma, rigid_hold=rigid_hold
    )
    if _bic(final, omega, f, sigma) < score:
        fit = final
        test = _whiteness(fit, omega, f, sigma, alpha)
    return replace(fit, noise=sigma, whiteness=test)
