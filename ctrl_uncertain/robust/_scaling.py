"""Joint scaling of a generalised plant for synthesis, undone on the controller.

The H2 problem ``min ‖F_l(P, K)‖₂`` is invariant under

* a state similarity ``T = diag(d)``: ``(T⁻¹AT, T⁻¹B, CT, D)``;
* scalings of the controls and measurements, ``u = S_u ũ``, ``y = S_y ỹ``
  (``S_u = diag(s_u)``, ``S_y = diag(s_y)``): the columns of ``B₂, D₁₂, D₂₂`` are
  multiplied by ``s_u``, the rows of ``C₂, D₂₁, D₂₂`` divided by ``s_y``; a controller
  ``ũ = K̃ ỹ`` of the scaled plant is ``K = S_u K̃ S_y⁻¹`` of the original one;
* in continuous time, a time scaling ``P̃(s) = P(ω₀ s)`` (``A/ω₀, B/ω₀``;
  ``‖T‖₂² = ω₀ ‖T̃‖₂²``, controller ``A_K = ω₀ Ã_K``, ``B_K = ω₀ B̃_K``).

The exogenous inputs ``w`` and performance outputs ``z`` are not scaled: their scale
is the cost.  Balancing ``A`` alone (``scipy.linalg.matrix_balance``) cannot fix the
relative scale of states that ``A`` does not couple (plant, disturbance filters,
weights: only ``B`` and ``C`` couple them) nor the units of ``u`` and ``y``; the plant
of the issue had a gramian condition of ~1e32 that way.  Here ``A`` is balanced first
(keeping its eigenvalues well conditioned); then one common factor per connected
block of ``A`` and ``s_u, s_y`` (powers of 2) minimise ``Σ (log₂ |S̃_ij|)²`` over the
nonzero entries of the packed ``S̃ = [Ã B̃; C̃ D̃]`` — the log-least-squares (Curtis &
Reid 1972) scaling — with the magnitudes ``|S₀| + Σ|S_i|`` of the nominal and every
basis matrix.  A factor common to a block leaves the block's part of ``A`` unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from ..linalg import balance_states, time_scale
from .closedloop import _is_discrete

#: weight of the pull of each log-scaling towards 0 (fixes directions no entry sees)
_RIDGE = 1e-3


def _log_scalings(M: np.ndarray, groups: np.ndarray, nmeas: int, ncon: int) -> tuple:
    """``(log₂ t, log₂ s_u, log₂ s_y)`` minimising ``Σ (log₂|M̃_ij|)²`` (module docstring).

    ``groups[i]`` is the group of state ``i`` (``t`` has one entry per group: a common
    factor on the states of a group).  ``log₂|M̃_ij| = log₂|M_ij| − r_i + c_j`` with
    ``r`` the row scalings (the group's on the state rows, ``log₂ s_y`` on the
    measurement rows, 0 on ``z``) and ``c`` the column ones (the group's on the state
    columns, ``log₂ s_u`` on the controls, 0 on ``w``): linear least squares.
    """
    n = groups.size
    ng = int(groups.max()) + 1 if n else 0
    nrow, ncol = M.shape
    nv = ng + ncon + nmeas
    row_var = np.full(nrow, -1)
    row_var[:n] = groups
    row_var[nrow - nmeas :] = ng + ncon + np.arange(nmeas)
    col_var = np.full(ncol, -1)
    col_var[:n] = groups
    col_var[ncol - ncon :] = ng + np.arange(ncon)
    i, j = np.nonzero(M)
    L = np.log2(M[i, j])
    G = np.zeros((i.size, nv))
    rows = np.arange(i.size)
    ri, cj = row_var[i], col_var[j]
    # r_i and c_j may be the same variable (inside a group of A): they cancel
    np.add.at(G, (rows[ri >= 0], ri[ri >= 0]), -1.0)
    np.add.at(G, (rows[cj >= 0], cj[cj >= 0]), 1.0)
    G = np.vstack([G, _RIDGE * np.eye(nv)])
    rhs = np.concatenate([-L, np.zeros(nv)])
    v = np.linalg.lstsq(G, rhs, rcond=None)[0]
    v = np.round(v)  # powers of 2: the scaling is exact in floating point
    return v[:ng], v[ng : ng + ncon], v[ng + ncon :]


@dataclass(frozen=True)
class _PlantScaling:
    """Time scale ``w0``, state scaling ``d``, control and measurement scalings."""

    w0: float
    d: np.ndarray
    su: np.ndarray | None = None
    sy: np.ndarray | None = None

    @classmethod
    def of(cls, A: np.ndarray, discrete: bool = False) -> _PlantScaling:
        """Time scale and a balance of ``A`` alone (no control/measurement scaling)."""
        if discrete:  # no time scaling in discrete time: balanced states only
            return cls(1.0, balance_states(A))
        w0 = time_scale(A)
        return cls(w0, balance_states(A / w0))

    @classmethod
    def of_plant(cls, P, nmeas: int, ncon: int) -> _PlantScaling:
        """The joint scaling of an uncertain generalised plant (module docstring)."""
        nom = P.nominal
        n = nom.nstates
        S0 = np.block([[nom.A, nom.B], [nom.C, nom.D]]).astype(float)
        M = np.abs(S0) + np.sum(np.abs(np.asarray(P.basis, float)), axis=0)
        base = cls.of(np.asarray(nom.A, float), _is_discrete(P.dt))
        M = np.abs(base.plant(M, n))  # time-scaled, A balanced
        # one common factor per block A couples (its balance is kept inside the block)
        _, groups = connected_components(csr_matrix(M[:n, :n] != 0), directed=False)
        lt, lu, ly = _log_scalings(M, groups, nmeas, ncon)
        return cls(base.w0, base.d * 2.0 ** lt[groups], 2.0**lu, 2.0**ly)

    def plant(self, S: np.ndarray, n: int) -> np.ndarray:
        """Scaled packed ``[A B; C D]`` (stacked): ``(T⁻¹AT/ω₀, T⁻¹B/ω₀, CT, D)``, then
        the control columns times ``s_u`` and the measurement rows over ``s_y``."""
        d, w0 = self.d, self.w0
        out = np.array(S, dtype=float, copy=True)
        out[..., :n, :n] = S[..., :n, :n] / d[:, None] * d[None, :] / w0
        out[..., :n, n:] = S[..., :n, n:] / d[:, None] / w0
        out[..., n:, :n] = S[..., n:, :n] * d[None, :]
        if self.su is not None:
            out[..., :, out.shape[-1] - self.su.size :] *= self.su
            out[..., out.shape[-2] - self.sy.size :, :] /= self.sy[:, None]
        return out

    def _io(self, ncon: int, nmeas: int) -> tuple[np.ndarray, np.ndarray]:
        su = self.su if self.su is not None else np.ones(ncon)
        sy = self.sy if self.sy is not None else np.ones(nmeas)
        return su, sy

    def controller_to(self, K) -> tuple:
        """A controller of the plant as ``(Ã_K, B̃_K, C̃_K, D̃_K)`` of the scaled plant."""
        A, B, C, D = (np.asarray(m, float) for m in (K.A, K.B, K.C, K.D))
        su, sy = self._io(C.shape[0], B.shape[1])
        # K̃ = S_u⁻¹ K S_y, in scaled time K̃(s) = K(ω₀ s)
        return A / self.w0, B * sy[None, :] / self.w0, C / su[:, None], D / su[:, None] * sy

    def controller_back(self, Ak, Bk, Ck, Dk=None, dt=0) -> control.StateSpace:
        """The controller ``K = S_u K̃ S_y⁻¹`` (``K(s) = K̃(s/ω₀)``) of the plant."""
        w0 = self.w0
        if Dk is None:
            Dk = np.zeros((Ck.shape[0], Bk.shape[1]))
        su, sy = self._io(Ck.shape[0], Bk.shape[1])
        Bk, Ck, Dk = Bk / sy[None, :], Ck * su[:, None], Dk * su[:, None] / sy[None, :]
        if _is_discrete(dt):
            return control.ss(Ak, Bk, Ck, Dk, dt)
        return control.ss(Ak * w0, Bk * w0, Ck, Dk)
