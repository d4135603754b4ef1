"""Loop margins on the measured FRFs as a constraint of the robust design (issue 15).

The data checks of :func:`~ctrl_uncertain.robust.frf_loop_checks` judge a controller on
every measured FRF; :class:`FRFMargins` makes the same figures a design constraint.  On
the data lines ``ω_l`` of every plant ``p`` the loop (eq. N1, ``u = +K y``)

    L_pl = −Σ_j F_pj(ω_l) K_j(ω_l)

must stay outside two disks of the Nyquist plane (eq. M1):

* the sensitivity/phase disk, centre −1, radius ``r_S = max(1/S_max, 2 sin(PM/2))``:
  ``|1 + L| ≥ 1/S_max`` is ``|S| ≤ S_max``, and every point of the unit circle within
  ``PM`` of −1 lies inside the disk of radius ``2 sin(PM/2)``;
* the gain disk on the segment ``[−g, −1/g]`` (``g = 10^{GM/20}``), centre
  ``−(g + 1/g)/2``, radius ``(g − 1/g)/2``: a crossing of the negative real axis inside
  it has a gain margin below ``GM`` (the ``S`` disk alone gives only
  ``−20 log₁₀(1 + r_S)``, 3.5 dB for 6 dB).

Outside both, the loop meets all three thresholds at the data lines, and a path of
controllers that keeps the loop outside them cannot change its Nyquist count (eq. N2;
a closed-loop pole crosses the unit circle only where ``1 + L = 0``): the design turns
the penalty on at its first controller stable on every measured loop, and keeps that
stability from there on; at the latest it turns it on with the full box, where a loop
that passes −1 on the wrong side of its data (but on the stable side of its model,
which the design keeps) can be pulled out of the disks.  The constraint enters the cost
as the smooth exterior penalty (eq. M2)::

    Φ = μ / N Σ_{p,l} Σ_d max(0, 1 − |L_pl − c_d|² / ρ_d²)²,   ρ_d = (1 + s) r_d,

with ``N`` the number of plants, the radii inflated by the safety ``s`` so that the
penalty's small residual violation stays inside the thresholds.  ``K_j`` is
evaluated through the eigenvectors of ``A_K`` (``K(x) = Ĉ diag(1/(x − λ)) B̂ + D``,
``B̂ = V⁻¹B``, ``Ĉ = CV``: ``O(L n_K)`` per call), and with ``dΦ = Re Σ γᵀ dK`` the
gradient is ::

    ∂Φ/∂D = Re Σ_l γ_l,   ∂Φ/∂C = Re Σ_l γ_l (R_l B)ᵀ,   ∂Φ/∂B = Re Σ_l (γ_lᵀ C R_l)ᵀ,
    ∂Φ/∂A = Re Σ_l (γ_lᵀ C R_l)ᵀ (R_l B)ᵀ,   R_l = (x_l I − A)⁻¹

(``R_l = V diag(1/(x_l − λ)) V⁻¹``; a batched solve when ``V`` is ill conditioned).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..data.frf import FRFBatch
from .closedloop import _is_discrete
from .frf_checks import MarginThresholds, _input_channels, _vcm_pzt

__all__ = ["FRFMargins"]

#: condition number of the eigenvector matrix above which the resolvent is solved
_EIG_COND = 1e8
#: "not computed yet" for an eigendecomposition argument (None means: solve instead)
_UNSET = object()


@dataclass(frozen=True)
class FRFMargins:
    """Margins a design must keep on every measured FRF (eqs. M1, M2).

    Parameters
    ----------
    batch : FRFBatch
        The measured FRFs (one output, the position; inputs VCM and PZT, by label, else
        in that order): sampled at the controller's sample time for a discrete design,
        continuous for a continuous one.
    thresholds : MarginThresholds, optional
        Gain margin, phase margin and max ``|S|`` to keep (default 4 dB, 30°, 6 dB:
        those of :func:`~ctrl_uncertain.robust.frf_loop_checks`).
    safety : float, optional
        Relative inflation of the excluded disks (eq. M2), so that the exterior
        penalty's small residual violation stays within ``thresholds``.
    weight : float, optional
        ``μ`` of eq. M2, against the worst-case H2 cost normalised to about 1.

    Raises
    ------
    ValueError
        If ``batch`` is not a one-output, two-input FRFBatch, ``thresholds`` is not a
        MarginThresholds with positive margins, or ``safety``/``weight`` are not
        positive numbers.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=2, seed=0)
    >>> m = FRFMargins(batch)
    >>> [round(float(r), 4) for r in m.radii]      # S disk, gain disk (without safety)
    [0.5176, 0.477]
    """

    batch: FRFBatch
    thresholds: MarginThresholds = field(default_factory=MarginThresholds)
    safety: float = 0.05
    weight: float = 100.0

    def __post_init__(self):
        if not isinstance(self.batch, FRFBatch):
            raise ValueError(f"batch: expected an FRFBatch, got {type(self.batch).__name__}")
        if self.batch.n_outputs != 1 or self.batch.n_inputs != 2:
            raise ValueError(
                f"batch: expected 1 output and 2 inputs (vcm, pzt), got "
                f"{self.batch.n_outputs} and {self.batch.n_inputs}"
            )
        t = self.thresholds
        if not isinstance(t, MarginThresholds):
            raise ValueError(f"thresholds: expected a MarginThresholds, got {type(t).__name__}")
        if not (t.gain_db > 0 and 0 < t.phase_deg < 180 and t.sensitivity_db > 0):
            raise ValueError(
                "thresholds: the gain margin, phase margin (below 180°) and max |S| must "
                f"be positive, got {t}"
            )
        for name in ("safety", "weight"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a positive number, got {v!r}")

    @property
    def centres(self) -> np.ndarray:
        """Centres of the excluded disks (S/phase disk, gain disk), eq. M1."""
        g = 10.0 ** (self.thresholds.gain_db / 20.0)
        return np.array([-1.0, -(g + 1.0 / g) / 2.0])

    @property
    def radii(self) -> np.ndarray:
        """Radii of the excluded disks, eq. M1 (without the safety inflation)."""
        t = self.thresholds
        g = 10.0 ** (t.gain_db / 20.0)
        r_s = max(10.0 ** (-t.sensitivity_db / 20.0), 2.0 * np.sin(np.radians(t.phase_deg) / 2))
        return np.array([r_s, (g - 1.0 / g) / 2.0])


class _LoopPenalty:
    """Penalty Φ of eq. M2 and its gradient in the scaled controller's coordinates.

    ``F[p, j, l]`` is the data in the scaled controller's units with the loop's sign
    folded in (``L = Σ_j F_j K̃_j``); ``x`` the points where the scaled controller is
    evaluated (``e^{jωT}``, or ``jω/ω₀`` for a time-scaled continuous design).
    """

    def __init__(self, F: np.ndarray, x: np.ndarray, margins: FRFMargins):
        self.F, self.x = F, x
        self.centres = margins.centres.astype(complex)
        self.r2 = margins.radii**2
        self.rho2 = (1.0 + margins.safety) ** 2 * self.r2
        self.scale = margins.weight / F.shape[0]

    @classmethod
    def of(cls, margins: FRFMargins, sc, labels, ncon: int, nmeas: int, dt) -> _LoopPenalty:
        """The penalty for the scaled plant ``sc`` (``_PlantScaling``) of a design."""
        if nmeas != 1 or ncon != 2:
            raise ValueError(
                f"margins: need one measurement (PES) and two controls, got {nmeas} and {ncon}"
            )
        batch = margins.batch
        meas = batch.measurement
        sampled = meas is not None and meas.sampled
        discrete = _is_discrete(dt)
        if discrete != sampled:
            raise ValueError(
                "margins: a discrete design needs FRFs measured at its sample time and a "
                "continuous one continuous FRFs"
            )
        if discrete and not np.isclose(float(dt), meas.sample_time, rtol=1e-9, atol=0):
            raise ValueError(
                f"margins: the FRFs' sample time {meas.sample_time} differs from the plant's {dt}"
            )
        iv, ip = _input_channels(batch)
        kv, kp = _vcm_pzt(list(labels)[-ncon:])
        su = sc.su if sc.su is not None else np.ones(ncon)
        sy = sc.sy if sc.sy is not None else np.ones(nmeas)
        F = np.zeros((batch.n_plants, ncon, batch.omega.size), complex)
        # u = S_u ũ, y = S_y ỹ: L = −Σ G_j u_j/y = −Σ G_j s_u,j K̃_j / s_y (u = +K y)
        F[:, kv] = -batch.frf[:, 0, iv] * su[kv] / sy[0]
        F[:, kp] = -batch.frf[:, 0, ip] * su[kp] / sy[0]
        w = batch.omega
        x = np.exp(1j * w * float(dt)) if discrete else 1j * w / sc.w0
        return cls(F, x, margins)

    def _resolvent(self, A, B, C):
        """``R B`` (L, n) and ``C R`` as a function of a row weight, via eigenvectors."""
        lam, V = np.linalg.eig(A)
        if np.linalg.cond(V) > _EIG_COND:
            return None
        Vinv = np.linalg.inv(V)
        r = 1.0 / (self.x[:, None] - lam[None, :])  # (L, n)
        return V, Vinv, r, Vinv @ B[:, 0], C @ V

    def _solve(self, A, B, transposed: bool = False) -> np.ndarray:
        """Rows ``(x_l I − A)⁻¹ B_l`` (or with ``Aᵀ``) by a batched solve, (L, n)."""
        n = A.shape[0]
        M = self.x[:, None, None] * np.eye(n) - (A.T if transposed else A)
        rhs = np.broadcast_to(B, (self.x.size, n)) if B.ndim == 1 else B
        return np.linalg.solve(M, rhs[..., None])[..., 0]

    def response(self, A, B, C, D, eig=_UNSET) -> np.ndarray:
        """``K̃(x_l)``, shape (ncon, L); ``eig``: :meth:`_resolvent` of ``A`` if known."""
        n = A.shape[0]
        D0 = np.zeros((C.shape[0], 1)) if D is None else D
        if n == 0:
            return np.broadcast_to(D0, (C.shape[0], self.x.size)).astype(complex)
        if eig is _UNSET:
            eig = self._resolvent(A, B, C)
        if eig is None:
            return C @ self._solve(A, B[:, 0]).T + D0
        _, _, r, bh, ch = eig
        return ch @ (r * bh[None, :]).T + D0

    def loop(self, A, B, C, D, eig=_UNSET) -> np.ndarray:
        """The measured loops ``L_pl`` (eq. M1) of the scaled controller, (P, L)."""
        return np.einsum("pjl,jl->pl", self.F, self.response(A, B, C, D, eig))

    def met(self, A, B, C, D) -> bool:
        """Whether every loop stays outside the disks of eq. M1 (without the safety)."""
        L = self.loop(A, B, C, D)
        d2 = np.abs(L[None] - self.centres[:, None, None]) ** 2
        return bool(np.all(d2 >= self.r2[:, None, None]))

    def __call__(self, A, B, C, D):
        """``(Φ, (∂Φ/∂A, ∂Φ/∂B, ∂Φ/∂C, ∂Φ/∂D))``, eq. M2 and the module docstring."""
        n = A.shape[0]
        eig = self._resolvent(A, B, C) if n else None  # one decomposition per call
        L = self.loop(A, B, C, D, eig)
        # h_d = max(0, 1 − |L − c_d|²/ρ_d²); Φ = μ/N Σ h²; dΦ = Re Σ η dL with
        # η = −4 μ/N Σ_d h_d conj(L − c_d)/ρ_d²
        eta = np.zeros(L.shape, complex)
        phi = 0.0
        for c, rho2 in zip(self.centres, self.rho2, strict=True):
            dL = L - c
            h = np.maximum(0.0, 1.0 - (dL.real**2 + dL.imag**2) / rho2)
            phi += float(np.sum(h * h))
            eta -= 4.0 * h * np.conj(dL) / rho2
        phi *= self.scale
        eta *= self.scale
        # dL = Σ_j F_j dK_j: γ_jl = Σ_p η_pl F_pjl, dΦ = Re Σ_jl γ_jl dK_jl
        gamma = np.einsum("pl,pjl->lj", eta, self.F)  # (L, ncon)
        gD = np.real(gamma.sum(axis=0))[:, None]
        if n == 0:
            return phi, (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((C.shape[0], 0)), gD)
        if eig is None:
            RB = self._solve(A, B[:, 0])
            # (γ_lᵀ C R_l)ᵀ = (x_l I − Aᵀ)⁻¹ Cᵀ γ_l
            CRt = self._solve(A, gamma @ C, transposed=True)
        else:
            V, Vinv, r, bh, ch = eig
            RB = (r * bh[None, :]) @ V.T  # rows: (R_l B)ᵀ
            CRt = ((gamma @ ch) * r) @ Vinv  # rows: γ_lᵀ C R_l
        gA = np.real(CRt.T @ RB)
        gB = np.real(CRt.sum(axis=0))[:, None]
        gC = np.real(gamma.T @ RB)
        return phi, (gA, gB, gC, gD)
