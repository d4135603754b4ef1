"""Nominal curve G_nom(jω): a smooth analytic fit of one FRF (paper §II.B).

The circle fit needs points of arbitrary density around each peak; the paper
takes them from a nominal curve fitted to the data, "not constrained to the
form in (1)". The curve must smooth the noise, not interpolate it, so we use a
*fixed-order* weighted least-squares rational fit: relaxed vector fitting
(Gustavsen & Semlyen 1999; Gustavsen 2006), i.e. Sanathanan–Koerner iterations
with pole relocation,

    f(s) ≈ Σ_n c_n / (s − a_n) + d,

weighted by 1/|F| so that the fit error is relative, like the measurement noise.
With P free parameters and L points the fit keeps a fraction ≈ sqrt(P / L) of
the noise (0.1 for P = 40, L = 4000), which is what makes the resampled points
useful. (AAA interpolates: at an rtol below the noise it needs ~80 terms and
returns spurious pole–zero doublets; see notes/findings.md.)

The order is either given or chosen by the Bayesian information criterion over
a short range of pole counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .._validation import as_finite_array, check_frequencies, check_positive_int

__all__ = ["NominalFit", "fit_nominal", "vector_fit"]


@dataclass(frozen=True)
class NominalFit:
    """A pole–residue model of one FRF.

    Parameters
    ----------
    poles : ndarray of complex, shape (N,)
        Stable poles in rad/s; complex poles appear once with Im > 0 and stand for
        their conjugate pair too.
    residues : ndarray of complex, shape (N,)
        Residue of each pole (the conjugate pole has the conjugate residue).
    feedthrough : float
        Constant term d.
    rms_relative_error : float
        RMS of ``|F − G_nom| / |F|`` over the data used: an estimate of the
        relative noise level when the model is adequate.
    rigid_constant : float, optional
        Coefficient r of a known double pole at the origin, ``r / s^2`` (a
        rigid-body mode), 0 when the fit has none.
    """

    poles: np.ndarray
    residues: np.ndarray
    feedthrough: float
    rms_relative_error: float
    rigid_constant: float = 0.0

    def __call__(self, omega) -> np.ndarray:
        """Evaluate the fit at ``omega`` (rad/s).

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s.

        Returns
        -------
        ndarray of complex
            ``G_nom(jω)``, same shape as ``omega``.
        """
        s = 1j * np.asarray(omega, dtype=float)
        return (
            _evaluate(s, self.poles, self.residues, self.feedthrough) + self.rigid_constant / s**2
        )

    @property
    def n_parameters(self) -> int:
        """Number of real parameters of the fit."""
        n_real = int(np.sum(self.poles.imag == 0))
        return 2 * n_real + 4 * (self.poles.size - n_real) + 1 + int(self.rigid_constant != 0)

    def pole_pairs(self) -> tuple[np.ndarray, np.ndarray]:
        """Natural frequencies and damping ratios of the complex pole pairs.

        Returns
        -------
        wn : ndarray
            Modulus ``abs(a)`` of each complex pole a, rad/s.
        zeta : ndarray
            ``-Re(a) / abs(a)``.
        """
        pairs = self.poles[self.poles.imag > 0]
        wn = np.abs(pairs)
        return wn, -pairs.real / wn


def _evaluate(s, poles, residues, d):
    s = np.asarray(s)[..., None]
    complex_pole = poles.imag != 0
    terms = residues / (s - poles)
    terms = terms + np.where(complex_pole, np.conj(residues) / (s - np.conj(poles)), 0.0)
    return terms.sum(axis=-1) + d


def _basis(s: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Real-coefficient partial-fraction basis, shape (L, n_real_params).

    A real pole a gives 1/(s − a); a complex pair (a, ā) gives
    1/(s − a) + 1/(s − ā) and j/(s − a) − j/(s − ā), so that the coefficients
    (c', c'') of the residue c = c' + j c'' are real.
    """
    cols = []
    for a in poles:
        if a.imag == 0:
            cols.append(1.0 / (s - a.real))
        else:
            p, q = 1.0 / (s - a), 1.0 / (s - np.conj(a))
            cols += [p + q, 1j * p - 1j * q]
    return np.stack(cols, axis=1)


def _real_form(poles: np.ndarray, coeffs: np.ndarray):
    """State-space (A, b) of the basis and the residues from real coefficients."""
    n = sum(1 if a.imag == 0 else 2 for a in poles)
    a_mat = np.zeros((n, n))
    b_vec = np.zeros(n)
    residues = np.zeros(poles.size, complex)
    k = 0
    for idx, a in enumerate(poles):
        if a.imag == 0:
            a_mat[k, k] = a.real
            b_vec[k] = 1.0
            residues[idx] = coeffs[k]
            k += 1
        else:
            # c/(s-a) + c̄/(s-ā) = [c' c''] (sI - [[a', a''], [-a'', a']])^-1 [2; 0]
            a_mat[k : k + 2, k : k + 2] = [[a.real, a.imag], [-a.imag, a.real]]
            b_vec[k] = 2.0
            residues[idx] = coeffs[k] + 1j * coeffs[k + 1]
            k += 2
    return a_mat, b_vec, residues


def _lstsq_scaled(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Least squares with unit-norm columns (the basis spans many decades)."""
    norms = np.linalg.norm(matrix, axis=0)
    norms[norms == 0] = 1.0
    sol, *_ = scipy.linalg.lstsq(matrix / norms, rhs, lapack_driver="gelsy", check_finite=False)
    return sol / norms


def _stack(complex_rows: np.ndarray) -> np.ndarray:
    return np.concatenate([complex_rows.real, complex_rows.imag], axis=0)


def vector_fit(
    omega,
    response,
    initial_poles,
    *,
    weight=None,
    rigid: bool = False,
    n_iter: int = 20,
    tol: float = 1e-10,
) -> NominalFit:
    """Relaxed vector fitting of one FRF with a fixed number of poles.

    Parameters
    ----------
    omega : array_like, shape (L,)
        Frequencies in rad/s.
    response : array_like of complex, shape (L,)
        Measured FRF.
    initial_poles : array_like of complex
        Starting poles (complex ones once, with Im > 0).
    weight : array_like, shape (L,), optional
        Real weights; default ``1/|response|`` (relative error).
    rigid : bool, optional
        Add a known double pole at the origin, ``r / s^2`` (rigid-body mode). It
        enters the numerator basis only, not σ: σ f then still has a partial
        fraction expansion on the relocated poles plus ``1/s^2``.
    n_iter : int, optional
        Maximum number of pole relocations.
    tol : float, optional
        Stop when the poles move less than ``tol`` relative.

    Returns
    -------
    NominalFit
        Final poles, residues by weighted least squares with those poles, and the
        relative RMS error.

    Raises
    ------
    ValueError
        On invalid frequencies, non-finite data or mismatched lengths.
    """
    omega = check_frequencies(omega, "omega", min_points=4)
    f = as_finite_array(response, "response", dtype=complex, ndim=1)
    if f.size != omega.size:
        raise ValueError(f"response: {f.size} values for {omega.size} frequencies")
    w = 1.0 / np.maximum(np.abs(f), np.finfo(float).tiny) if weight is None else weight
    w = as_finite_array(w, "weight", ndim=1)
    scale = omega[-1]  # work in s/ω_max so every basis column is O(1)
    s = 1j * omega / scale
    fs = f
    poles = np.asarray(initial_poles, dtype=complex) / scale
    poles = np.where(poles.imag < 0, np.conj(poles), poles)
    n_rows = omega.size
    fixed = (1.0 / s**2)[:, None] if rigid else np.zeros((n_rows, 0))
    n_fixed = fixed.shape[1]
    for _ in range(n_iter):
        phi = _basis(s, poles)
        n = phi.shape[1]
        # Sanathanan–Koerner linearisation: (Φc + d + r/s²) − f (Φc̃ + d̃) = 0, weighted
        lhs = (
            np.concatenate(
                [phi, np.ones((n_rows, 1)), fixed, -fs[:, None] * phi, -fs[:, None]], axis=1
            )
            * w[:, None]
        )
        rows = _stack(lhs)
        # relaxation (Gustavsen 2006): Re Σ_l σ(s_l) = L fixes the scale of σ
        relax = np.concatenate([np.zeros(n + 1 + n_fixed), phi.real.sum(0), [n_rows]])
        relax_weight = np.linalg.norm(w * fs) / n_rows
        rows = np.vstack([rows, relax_weight * relax])
        rhs = np.zeros(rows.shape[0])
        rhs[-1] = relax_weight * n_rows
        sol = _lstsq_scaled(rows, rhs)
        c_sigma, d_sigma = sol[n + 1 + n_fixed : -1], sol[-1]
        if abs(d_sigma) < 1e-8:
            d_sigma = np.copysign(1e-8, d_sigma)
        a_mat, b_vec, _ = _real_form(poles, np.zeros(n))
        # zeros of σ(s) = d̃ + c̃ᵀ(sI − A)⁻¹b are the eigenvalues of A − b c̃ᵀ / d̃
        new = np.linalg.eigvals(a_mat - np.outer(b_vec, c_sigma) / d_sigma)
        new = np.where(new.real > 0, -new.real + 1j * new.imag, new)  # flip unstable
        new = _unique_poles(new)
        moved = _pole_change(poles, new)
        poles = new
        if moved < tol:
            break
    phi = _basis(s, poles)
    n = phi.shape[1]
    lhs = np.concatenate([phi, np.ones((n_rows, 1)), fixed], axis=1) * w[:, None]
    coeffs = _lstsq_scaled(_stack(lhs), _stack(fs * w))
    _, _, residues = _real_form(poles, coeffs[:n])
    # undo the frequency scaling: c/(s̃ − ã) = ω_s c/(s − a); r/s̃² = ω_s² r/s²
    rigid_constant = float(coeffs[n + 1] * scale**2) if rigid else 0.0
    fit = NominalFit(poles * scale, residues * scale, float(coeffs[n]), 0.0, rigid_constant)
    rel = np.abs(f - fit(omega)) * w
    rms = float(np.sqrt(np.mean(rel**2)))
    return NominalFit(fit.poles, fit.residues, fit.feedthrough, rms, rigid_constant)


def _unique_poles(eigs: np.ndarray) -> np.ndarray:
    """Keep real poles and one member (Im > 0) of each complex pair, sorted by |a|."""
    tiny = 1e-12 * max(np.abs(eigs).max(), 1.0)
    real = eigs[np.abs(eigs.imag) <= tiny].real.astype(complex)
    upper = eigs[eigs.imag > tiny]
    poles = np.concatenate([real, upper])
    return poles[np.argsort(np.abs(poles))]


def _pole_change(old: np.ndarray, new: np.ndarray) -> float:
    if old.size != new.size:
        return np.inf
    old_s = old[np.argsort(np.abs(old))]
    return float(np.max(np.abs(new - old_s) / np.maximum(np.abs(old_s), 1e-12)))


def _starting_poles(omega, n_pairs: int, anchors=()) -> np.ndarray:
    """Lightly damped pairs: the anchors, then log-spaced fillers across the band."""
    anchors = [float(a) for a in anchors]
    n_fill = max(n_pairs - len(anchors), 0)
    fill = np.geomspace(omega[0], omega[-1] * 1.5, n_fill + 2)[1:-1] if n_fill else []
    beta = np.sort(np.concatenate([anchors, fill]))[:n_pairs]
    return -0.01 * beta + 1j * beta


def fit_nominal(
    omega,
    response,
    *,
    n_pairs: int | None = None,
    anchors=(),
    rigid: bool = False,
    max_extra: int = 4,
    n_iter: int = 8,
) -> NominalFit:
    """Nominal curve of one FRF by vector fitting (paper §II.B).

    Parameters
    ----------
    omega : array_like, shape (L,)
        Frequencies in rad/s.
    response : array_like of complex, shape (L,)
        Measured FRF.
    n_pairs : int, optional
        Number of complex pole pairs. Default: chosen by the Bayesian information
        criterion among ``len(anchors) + 1`` … ``len(anchors) + max_extra`` pairs.
    anchors : sequence of float, optional
        Frequencies (rad/s) where starting poles are placed, e.g. the centres of
        the mode bands.
    rigid : bool, optional
        Model a rigid-body mode exactly by a known double pole at the origin.
    max_extra : int, optional
        Largest number of pairs beyond the anchors tried by the automatic choice.
    n_iter : int, optional
        Vector-fitting iterations per order (the poles settle to the noise level in
        about 5 relocations on HDD-like data; more do not change the fit).

    Returns
    -------
    NominalFit
        The chosen fit.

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
    if n_pairs is not None:
        n_pairs = check_positive_int(n_pairs, "n_pairs")
        orders = [n_pairs]
    else:
        base = max(len(anchors), 1)
        orders = list(range(base + 1, base + max_extra + 1))
    best, best_bic = None, np.inf
    for order in orders:
        if 4 * order + 1 >= 2 * omega.size:
            raise ValueError(f"n_pairs: {order} pole pairs need more than {omega.size} points")
        start = _starting_poles(omega, order, anchors)
        fit = vector_fit(omega, response, start, rigid=rigid, n_iter=n_iter)
        # BIC for Gaussian residuals: 2L log(rss) + k log(2L)
        n_obs = 2 * omega.size
        bic = n_obs * np.log(fit.rms_relative_error**2 + 1e-300) + fit.n_parameters * np.log(n_obs)
        if bic < best_bic:
            best, best_bic = fit, bic
    return best
