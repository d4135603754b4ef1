"""Relaxed vector fitting of one FRF with a fixed set of poles (nominal curve, §II.B).

Sanathanan–Koerner iterations with pole relocation (Gustavsen & Semlyen 1999;
Gustavsen 2006), weighted by 1/|F| so that the fit error is relative like the noise,

    f(s) ≈ Σ_n c_n / (s − a_n) + d  (+ a known rigid-body term),

each step solved by elimination in the Gram matrix of the stacked real system (fast
vector fitting); the best iterate is kept (relocation is not monotone). The order,
i.e. which poles to start from, is chosen by :func:`ctrl_uncertain.modal.nominal.fit_nominal`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import scipy.linalg

from .._validation import as_finite_array, check_frequencies
from ._lstsq import Gram, lstsq
from .whiteness import WhitenessTest

__all__ = ["NominalFit", "vector_fit"]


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
    noise : float, optional
        The data-only relative noise level σ the order was chosen against (NaN when
        the order was given).
    whiteness : WhitenessTest, optional
        The final residual's whiteness test (None when the order was given).
    rigid_hold : float, optional
        With a rigid-body term: 0 for ``r / s^2``; a hold time h for the ZOH image of
        a rigid body in the Tustin variable w, ``r (1/w² − h/(2w))``
        (:mod:`ctrl_uncertain.modal.warped`).
    """

    poles: np.ndarray
    residues: np.ndarray
    feedthrough: float
    rms_relative_error: float
    rigid_constant: float = 0.0
    noise: float = float("nan")
    whiteness: WhitenessTest | None = None
    rigid_hold: float = 0.0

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
        rigid = self.rigid_constant * (1.0 / s**2 - 0.5 * self.rigid_hold / s)
        return _evaluate(s, self.poles, self.residues, self.feedthrough) + rigid

    def terms(self, omega, indices) -> np.ndarray:
        """Sum of the partial-fraction terms of the poles ``indices`` at ``omega``.

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s.
        indices : sequence of int
            Poles (into :attr:`poles`); a complex pole brings its conjugate.

        Returns
        -------
        ndarray of complex
            Same shape as ``omega``.
        """
        idx = np.asarray(list(indices), int)
        s = 1j * np.asarray(omega, dtype=float)
        if idx.size == 0:
            return np.zeros_like(s)
        return _evaluate(s, self.poles[idx], self.residues[idx], 0.0)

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
    poles = np.asarray(poles, complex)
    complex_pole = poles.imag != 0
    # s = jω on the axis: 1/(jω − α − jβ) = (x − jy)/(x² + y²), x = −α, y = ω − β, in
    # real arithmetic (several times faster than complex division)
    w = np.asarray(s).imag[:, None]
    x = -poles.real[None]
    y1 = w - poles.imag[None]
    d1 = 1.0 / (x * x + y1 * y1)
    re1, im1 = x * d1, -y1 * d1
    # columns in pole order: real pole → one column, complex pair → two; written as
    # real and imaginary parts (interleaved in the complex array's memory)
    width = np.where(complex_pole, 2, 1)
    starts = np.concatenate([[0], np.cumsum(width)[:-1]])
    out = np.empty((w.shape[0], int(width.sum())), complex)
    parts = out.view(float)
    real = ~complex_pole
    if real.any():
        parts[:, 2 * starts[real]] = re1[:, real]
        parts[:, 2 * starts[real] + 1] = im1[:, real]
    if complex_pole.any():
        xc, re1, im1 = x[:, complex_pole], re1[:, complex_pole], im1[:, complex_pole]
        y2 = w + poles.imag[None, complex_pole]
        d2 = 1.0 / (xc * xc + y2 * y2)
        re2, im2 = xc * d2, -y2 * d2
        col = 2 * starts[complex_pole]
        parts[:, col] = re1 + re2  # 1/(s − a) + 1/(s − ā)
        parts[:, col + 1] = im1 + im2
        parts[:, col + 2] = -(im1 - im2)  # j/(s − a) − j/(s − ā)
        parts[:, col + 3] = re1 - re2
    return out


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
    return lstsq(matrix, rhs)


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
    noise: float | None = None,
    rigid_hold: float = 0.0,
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
    noise : float, optional
        Relative noise level σ of the data (with the default weight): also stop when an
        iteration lowers ``χ² = Σ |F − G|² / (σ|F|)²`` by less than 1, a change the
        noise cannot tell from none.
    rigid_hold : float, optional
        Hold time h: the rigid-body term is ``r (1/s² − h/(2s))`` (see
        :class:`NominalFit`); default 0.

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
    fixed = _rigid_column(s, rigid_hold * scale)[:, None] if rigid else np.zeros((n_rows, 0))
    best = (np.inf, poles, None)  # (rss, poles, their basis)
    for _ in range(n_iter + 1):
        phi = _basis(s, poles)
        rss, c_sigma, d_sigma, rounding = _sk_step(phi, fixed, fs, w)
        settled = noise is not None and best[0] - rss < noise**2
        if rss <= best[0] + rounding:  # later iterates win ties
            best = (rss, poles, phi)  # VF is not monotone: keep the best iterate (σ-free fit)
        if _ == n_iter or settled:
            break
        a_mat, b_vec, _r = _real_form(poles, np.zeros(phi.shape[1]))
        # zeros of σ(s) = d̃ + c̃ᵀ(sI − A)⁻¹b are the eigenvalues of A − b c̃ᵀ / d̃
        new = np.linalg.eigvals(a_mat - np.outer(b_vec, c_sigma) / d_sigma)
        new = np.where(new.real > 0, -new.real + 1j * new.imag, new)  # flip unstable
        new = _unique_poles(new)
        moved = _pole_change(poles, new)
        poles = new
        if moved < tol:
            phi = _basis(s, poles)
            rss, _c, _d, rounding = _sk_step(phi, fixed, fs, w)
            if rss <= best[0] + rounding:
                best = (rss, poles, phi)
            break
    _, poles, phi = best
    if phi is None:  # no finite residual on the way (non-finite data are rejected above)
        phi = _basis(s, poles)
    n = phi.shape[1]
    lhs = np.concatenate([phi, np.ones((n_rows, 1)), fixed], axis=1) * w[:, None]
    coeffs = _lstsq_scaled(_stack(lhs), _stack(fs * w))
    _, _, residues = _real_form(poles, coeffs[:n])
    # undo the frequency scaling: c/(s̃ − ã) = ω_s c/(s − a); r/s̃² = ω_s² r/s²
    rigid_constant = float(coeffs[n + 1] * scale**2) if rigid else 0.0
    fit = NominalFit(
        poles * scale, residues * scale, float(coeffs[n]), 0.0, rigid_constant,
        rigid_hold=rigid_hold,
    )  # fmt: skip
    rel = np.abs(f - fit(omega)) * w
    rms = float(np.sqrt(np.mean(rel**2)))
    return replace(fit, rms_relative_error=rms)


def _sk_step(phi, fixed, fs, w):
    """One Sanathanan–Koerner step of relaxed vector fitting, and the current fit.

    Unknowns: numerator coefficients x1 of ``[Φ, 1, fixed]`` and σ coefficients
    ``x2 = (c̃, d̃)`` of ``[Φ, 1]``; rows ``(Φ x1 − f Φ x2) w = 0`` plus the relaxation
    ``Re Σ_l σ(s_l) = L`` (Gustavsen 2006). The Gram matrix G of the stacked,
    column-scaled system also gives, for free, the weighted residual of the residue fit
    at the current poles: ``rss = yᵀy − b1ᵀ G11⁻¹ b1`` with ``y = f w``, which is minus
    the last σ column (so ``b1`` is minus its block of G). Returns (rss, c̃, d̃).
    """
    n_rows, n = phi.shape
    n_fixed = fixed.shape[1]
    k = n + 1 + n_fixed
    fw = fs * w
    rows = np.zeros((2 * n_rows + 1, k + n + 1))  # [Re; Im; relaxation] of [A1, A2]
    for col, block in (
        (0, phi * w[:, None]),
        (n + 1, fixed * w[:, None]),
        (k, -phi * fw[:, None]),
    ):
        rows[:n_rows, col : col + block.shape[1]] = block.real
        rows[n_rows:-1, col : col + block.shape[1]] = block.imag
    rows[:n_rows, n] = w
    rows[:n_rows, -1], rows[n_rows:-1, -1] = -fw.real, -fw.imag
    lam = np.linalg.norm(fw) / n_rows
    rows[-1, k:-1] = lam * phi.real.sum(0)
    rows[-1, -1] = lam * n_rows
    rhs = np.zeros(rows.shape[0])
    rhs[-1] = lam * n_rows
    gram = Gram(rows)
    sol = gram.solve(rhs)
    g11, g1y = gram.gram[:k, :k], -gram.gram[:k, -1]  # the relaxation row: negligible here
    try:
        x1 = scipy.linalg.cho_solve(scipy.linalg.cho_factor(g11, check_finite=False), g1y)
    except np.linalg.LinAlgError:
        x1 = np.linalg.pinv(g11, hermitian=True) @ g1y
    rss = float(gram.norms[-1] ** 2 * max(1.0 - g1y @ x1, 0.0))
    c_sigma, d_sigma = sol[k:-1], sol[-1]
    if abs(d_sigma) < 1e-8:
        d_sigma = np.copysign(1e-8, d_sigma)
    # rss is a difference of O(||y||²) terms: below 1e-12 ||y||² it is rounding
    return rss, c_sigma, d_sigma, 1e-12 * gram.norms[-1] ** 2


def _rigid_column(s, hold):
    """Rigid-body column ``1/s² − hold/(2s)`` (``hold`` in the units of 1/s)."""
    return 1.0 / s**2 - 0.5 * hold / s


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
