"""Unmodelled dynamics: measured per plant, bounded over the batch, respected by design.

The design models of a batch (one per plant, e.g. ``ModalFit.statespaces(data=batch)``)
leave a residual against the measured FRFs, ``r_p(ω) = F_p(ω) − G_p(ω)`` (on sampled
data ``G_p`` is exactly sampled at the hold time with the computation delay of the
held input, eqs. M1–M2 of :mod:`ctrl_uncertain.data.measurement`).
It holds the measurement noise and whatever the model form misses. Over the batch:

* **additive bound** ``W_a(ω) = max_p |r_p(ω)|`` per channel (position unit per input
  unit): every plant is ``F_p = G_p + Δ_p`` with ``|Δ_p| ≤ W_a`` on the measured grid;
* **relative bound** ``W_r(ω) = max_p |r_p(ω)| / |G_p(ω)|``: ``F_p = G_p (1 + Δ_p)``,
  ``|Δ_p| ≤ W_r``.

Robust stability against it (small gain, convention ``u = K·pes``, ``pes = +position``,
positive feedback, ``L = Σ_j G_j K_j``, ``S = 1/(1 − L)``): with the perturbed channels
``G̃_j = G_j (1 + Δ_j)``,

    1 − Σ_j G̃_j K_j = (1 − L) (1 − Σ_j Δ_j G_j K_j S),

which stays away from 0 for every ``|Δ_j| ≤ W_r,j`` (independent phases) iff

    μ(ω) = Σ_j W_r,j(ω) |G_j(ω) K_j(ω) S(ω)| < 1   (eq. U1);

the **small-gain margin** is ``1 / max_ω μ`` (> 1: the loop tolerates the measured
unmodelled dynamics; only on the measured band). The additive form is the same with
``W_a,j |K_j S|``.

A design respects the bound through an effort weight: ``z_j = W_j(s) u_j`` with ``|W_j|``
a smooth upper bound of ``W_a,j`` is the position the unmodelled dynamics of channel j
can add (in the position unit, like the PES), so the H2 cost that includes it
penalises control activity where the model is not trusted (:func:`with_effort_weight`).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .._validation import check_statespace
from ..data.frf import FRFBatch
from ..data.noise import estimate_noise
from ..modal_sum import realization_response
from ..zoh_delay import delay_fraction
from .discretize import c2d_delay
from .uss import UncertainStateSpace

__all__ = ["UnmodelledBound", "unmodelled_bound", "with_effort_weight"]

_TINY = np.finfo(float).tiny


def _lti_response(sys, omega: np.ndarray) -> np.ndarray:
    """``C (xI − A)⁻¹ B + D`` at ``x = e^{jω dt}`` (discrete) or ``jω``, chunked solves."""
    sys = control.ss(sys)
    discrete = sys.isdtime(strict=True)
    x = np.exp(1j * omega * float(sys.dt)) if discrete else 1j * omega
    a, b, c, d = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    out = np.broadcast_to(d[..., None], d.shape + (omega.size,)).astype(complex)
    n = a.shape[0]
    if n == 0:
        return out
    eye = np.eye(n)
    for i in range(0, omega.size, 256):  # bounded memory: 256 (n × n) systems at a time
        xi = x[i : i + 256]
        res = np.linalg.solve(xi[:, None, None] * eye - a, np.broadcast_to(b, (xi.size, *b.shape)))
        out[..., i : i + 256] += np.einsum("ik,lkj->ijl", c, res)
    return out


@dataclass(frozen=True)
class UnmodelledBound:
    """Residuals of a batch's design models and their batch bound (module docstring).

    Build it with :func:`unmodelled_bound`.

    Parameters
    ----------
    omega : ndarray, shape (L,)
        Frequencies, rad/s.
    model : ndarray, shape (P, ny, nu, L)
        Each plant's design model as measured (hold and delay included).
    residual : ndarray, shape (P, ny, nu, L)
        ``F_p − G_p``.
    noise : ndarray, shape (P, ny, nu)
        Data-only relative noise level of each channel
        (:func:`~ctrl_uncertain.data.noise.estimate_noise`).
    channels : tuple of tuple of int
        The channels with data (not all zero).
    models : tuple of control.StateSpace, optional
        The continuous design models (for the nominal stability of a loop).
    delay : ndarray, shape (P,), optional
        Each plant's delay in s against its model.
    """

    omega: np.ndarray
    model: np.ndarray
    residual: np.ndarray
    noise: np.ndarray
    channels: tuple
    models: tuple = ()
    delay: np.ndarray | None = None

    @property
    def additive(self) -> np.ndarray:
        """``W_a(ω) = max_p |r_p(ω)|``, shape (ny, nu, L)."""
        return np.max(np.abs(self.residual), axis=0)

    @property
    def relative(self) -> np.ndarray:
        """``W_r(ω) = max_p |r_p(ω)| / |G_p(ω)|``, shape (ny, nu, L)."""
        return np.max(np.abs(self.residual) / np.maximum(np.abs(self.model), _TINY), axis=0)

    def misfit_to_noise(self) -> np.ndarray:
        """RMS relative misfit over the noise level, per plant and channel.

        About 1 where the model reproduces the data to the noise (white residual);
        the listed modes alone of a sampled HDD batch give hundreds.

        Returns
        -------
        ndarray, shape (P, ny, nu)
            ``sqrt(mean_ω |r_p / G_p|²) / σ_p`` (nan on channels without data).
        """
        rel = np.abs(self.residual) / np.maximum(np.abs(self.model), _TINY)
        rms = np.sqrt(np.mean(rel**2, axis=-1))
        with np.errstate(divide="ignore", invalid="ignore"):
            out = rms / self.noise
        mask = np.zeros(out.shape[1:], bool)
        for c in self.channels:
            mask[c] = True
        return np.where(mask[None], out, np.nan)

    def small_gain_margin(self, K, kind: str = "relative") -> np.ndarray:
        """Small-gain margin of a controller against the bound, per plant (eq. U1).

        Parameters
        ----------
        K : control.StateSpace or control.TransferFunction
            Controller, 2 outputs (vcm, pzt) and 1 input (the PES), ``u = K·pes``
            (a :class:`~ctrl_uncertain.robust.controller.Controller` with
            ``sign = -1`` means ``u = −K·pes`` and is taken so); discrete with the
            data's sample time for sampled data.
        kind : {"relative", "additive"}, optional
            Which bound.

        Returns
        -------
        ndarray, shape (P,)
            ``1 / max_ω μ_p(ω)`` with plant p's model as the nominal loop: > 1 means
            the loop stays stable for every perturbation within the bound, on the
            measured band. 0 where the loop is unstable on the model itself (closed-loop
            poles of the model, exactly sampled with its delay for a discrete ``K``):
            the small-gain argument needs a stable nominal loop.

        Raises
        ------
        ValueError
            If ``K`` has the wrong size or ``kind`` is unknown.
        """
        if kind not in ("relative", "additive"):
            raise ValueError(f"kind: expected 'relative' or 'additive', got {kind!r}")
        # a robust.Controller states its sign (u = sign·K·pes): work with u = +K·pes
        sign = getattr(K, "sign", 1)
        if sign not in (1, -1):
            raise ValueError(f"K: sign must be 1 or -1, got {sign!r}")
        K = control.ss(K) * float(sign)
        Kr = _lti_response(K, self.omega)  # (nu, ny, L)
        ny, nu = self.model.shape[1:3]
        if Kr.shape[:2] != (nu, ny):
            raise ValueError(f"K: expected {nu} outputs and {ny} input(s), got {Kr.shape[:2]}")
        # L_p = Σ_j G_pj K_j (single output), S_p = 1 / (1 − L_p): u = K pes, positive loop
        GK = self.model[:, 0, :, :] * Kr[None, :, 0, :]  # (P, nu, L)
        S = 1.0 / (1.0 - np.sum(GK, axis=1))
        W = self.relative if kind == "relative" else self.additive
        if kind == "relative":
            mu = np.sum(W[None, 0] * np.abs(GK), axis=1) * np.abs(S)  # eq. U1
        else:
            mu = np.sum(W[None, 0] * np.abs(Kr[None, :, 0, :]), axis=1) * np.abs(S)
        margin = 1.0 / np.max(mu, axis=-1)
        return np.where(self._nominally_stable(K), margin, 0.0)

    def _nominally_stable(self, K) -> np.ndarray:
        """Closed loop of each stored model with ``K`` stable (True without models)."""
        if not self.models:
            return np.ones(self.model.shape[0], bool)
        K = control.ss(K)
        out = []
        for g, tau in zip(self.models, self.delay, strict=True):
            if K.isdtime(strict=True):
                poles = control.feedback(c2d_delay(g, float(K.dt), float(tau)), K, sign=1).poles()
                out.append(bool(np.all(np.abs(poles) < 1.0)))
            else:  # u = K pes, positive feedback
                out.append(bool(np.all(control.feedback(g, K, sign=1).poles().real < 0)))
        return np.array(out)

    def weight(self, channel: tuple[int, int], kind: str = "additive") -> control.TransferFunction:
        """A smooth stable minimum-phase upper bound ``|W(jω)| ≥ W_a`` (or ``W_r``).

        ``W(s) = k (s/ω_c)^n / (s/ω_c + 1)^n``, n ∈ {0, 1, 2} (flat, or rising to a
        plateau above ω_c); for each n and ω_c on a log grid over the band the gain
        ``k = max_ω bound / |shape|`` makes it an upper bound, and the choice is the
        one with the least mean log excess ``mean_ω log(|W| / bound)`` (the tightest).

        Parameters
        ----------
        channel : tuple of int
            (output, input).
        kind : {"additive", "relative"}, optional
            Which bound.

        Returns
        -------
        control.TransferFunction
            Continuous weight.

        Raises
        ------
        ValueError
            If the channel has no data or ``kind`` is unknown.
        """
        if kind not in ("relative", "additive"):
            raise ValueError(f"kind: expected 'relative' or 'additive', got {kind!r}")
        if tuple(channel) not in self.channels:
            raise ValueError(f"channel: {channel!r} has no data")
        bound = (self.additive if kind == "additive" else self.relative)[tuple(channel)]
        bound = np.maximum(bound, _TINY)
        w = self.omega[self.omega > 0]
        bound = bound[self.omega > 0]
        best = (np.inf, 0, 1.0, float(np.max(bound)))
        corners = np.geomspace(w[0], w[-1], 64)
        for n in (0, 1, 2):
            for wc in corners if n else corners[:1]:
                x = 1j * w / wc
                shape = np.abs(x / (x + 1.0)) ** n
                k = float(np.max(bound / shape))
                excess = float(np.mean(np.log(k * shape / bound)))
                if excess < best[0]:
                    best = (excess, n, wc, k)
        _, n, wc, k = best
        s = control.tf("s")
        return k * ((s / wc) / (s / wc + 1.0)) ** n if n else control.tf([k], [1.0], 0)


def unmodelled_bound(batch: FRFBatch, models, delay=None) -> UnmodelledBound:
    """Residual of every plant's design model against its data, and the batch bound.

    Parameters
    ----------
    batch : FRFBatch
        The measured FRFs (sampled data: ``batch.measurement`` gives the hold).
    models : sequence of control.StateSpace
        Continuous design models, one per plant in batch order (same inputs and
        outputs as the batch), e.g. ``ModalFit.statespaces(data=batch)``.
    delay : float or sequence of float, optional
        Delay in s of the data against the models (per plant or common): on sampled
        data the delay of the held input (its fraction of a hold period acts inside
        the hold, eq. M1); default the measurement's computation delay (0 for
        continuous data).

    Returns
    -------
    UnmodelledBound
        Residuals, models as measured, noise levels; bounds as properties.

    Raises
    ------
    ValueError
        If ``batch`` is not an FRFBatch, the models' number or sizes differ from the
        batch, a model is not continuous, or ``delay`` is invalid.
    """
    if not isinstance(batch, FRFBatch):
        raise ValueError(f"batch: expected an FRFBatch, got {type(batch).__name__}")
    models = list(models)
    if len(models) != batch.n_plants:
        raise ValueError(
            f"models: expected {batch.n_plants} models (one per plant), got {len(models)}"
        )
    ny, nu = batch.frf.shape[1:3]
    for i, g in enumerate(models):
        g = check_statespace(g, f"models[{i}]")
        if (g.noutputs, g.ninputs) != (ny, nu):
            raise ValueError(f"models[{i}]: {g.noutputs}x{g.ninputs}, the batch is {ny}x{nu}")
        if g.isdtime(strict=True):
            raise ValueError(f"models[{i}]: expected a continuous-time model")
    meas = batch.measurement
    h = meas.hold_time if meas is not None and meas.sampled else None
    if delay is None:
        delay = meas.delay if meas is not None else 0.0
    tau = np.broadcast_to(np.asarray(delay, float), (batch.n_plants,))
    if not np.all(np.isfinite(tau)):
        raise ValueError(f"delay: expected finite delays in s, got {delay!r}")
    w = batch.omega
    # as measured: the delay is that of the held input, its fraction ε of a hold period
    # inside the ZOH image (eq. ZD of modal_sum; exact, eq. M1 of data.measurement)
    model = np.stack(
        [realization_response(g.A, g.B, g.C, g.D, w, h, delay_fraction(h, t)) * np.exp(-1j * w * t)
         for g, t in zip(models, tau, strict=True)]
    )  # fmt: skip
    residual = batch.frf - model
    channels = tuple(
        (i, j) for i in range(ny) for j in range(nu) if np.any(batch.frf[:, i, j] != 0)
    )
    noise = np.zeros((batch.n_plants, ny, nu))
    for c in channels:
        noise[(slice(None), *c)] = estimate_noise(batch.frf[(slice(None), *c)], w)
    return UnmodelledBound(w, model, residual, noise, channels, tuple(models), tau.copy())


def with_effort_weight(P: UncertainStateSpace, weight, ncon: int, nmeas: int = 1, scenarios=None):
    """Add the outputs ``z_j = W_j u_j`` (weighted controls) to a generalised plant.

    The weight's states are appended after P's, its outputs inserted before the
    measurements; they depend on the controls only, so they are certain: the new
    ``[A B; C D]`` is affine in P's (the basis gets zero rows and columns), and the
    same augmentation maps exact scenario matrices (``scenarios=``).

    Parameters
    ----------
    P : UncertainStateSpace
        Generalised plant, controls its last ``ncon`` inputs, measurements its last
        ``nmeas`` outputs.
    weight : control LTI
        ``ncon``-input weight with P's time base (e.g. ``append`` of the channels'
        :meth:`UnmodelledBound.weight`, discretised for a discrete P).
    ncon : int
        Number of controls.
    nmeas : int, optional
        Number of measurements.
    scenarios : callable, optional
        ``scenarios(deltas) -> (N, n + ny, n + nu)`` exact plants of P (e.g.
        ``SampledProblem.matrices``), to be augmented the same way.

    Returns
    -------
    P_aug : UncertainStateSpace
        Outputs ``[z..., z_unm..., y]``.
    scenarios_aug : callable or None
        The augmented scenarios.

    Raises
    ------
    ValueError
        If ``P`` is not an UncertainStateSpace or the weight does not fit.
    """
    if not isinstance(P, UncertainStateSpace):
        raise ValueError(f"P: expected an UncertainStateSpace, got {type(P).__name__}")
    W = control.ss(weight)
    n, ny, nu = P.shape
    if W.ninputs != ncon:
        raise ValueError(f"weight: expected {ncon} inputs (the controls), got {W.ninputs}")
    if bool(W.isdtime(strict=True)) != bool(P.isdtime(strict=True)) or (
        W.isdtime(strict=True) and not np.isclose(float(W.dt), float(P.dt))
    ):
        raise ValueError(f"weight: time base {W.dt} differs from P's {P.dt}")
    nw, nz = W.nstates, W.noutputs

    def augment(S: np.ndarray, certain: bool) -> np.ndarray:
        # [A B; C D] of P -> rows [x; x_W; z; z_unm; y], columns [x; x_W; w; u]
        out = np.zeros(S.shape[:-2] + (n + nw + ny + nz, n + nw + nu))
        rows_p = np.r_[
            0:n, n + nw : n + nw + ny - nmeas, n + nw + ny - nmeas + nz : n + nw + ny + nz
        ]
        cols_p = np.r_[0:n, n + nw : n + nw + nu]
        out[..., rows_p[:, None], cols_p[None, :]] = S
        if certain:  # the weight: x_W+ = A_W x_W + B_W u, z_unm = C_W x_W + D_W u
            u = np.arange(n + nw + nu - ncon, n + nw + nu)
            zr = np.arange(n + nw + ny - nmeas, n + nw + ny - nmeas + nz)
            out[..., n : n + nw, n : n + nw] = W.A
            out[..., n : n + nw, u] = W.B
            out[..., zr[:, None], np.arange(n, n + nw)[None, :]] = W.C
            out[..., zr[:, None], u[None, :]] = W.D
        return out

    S0 = np.block([[P.nominal.A, P.nominal.B], [P.nominal.C, P.nominal.D]])
    A0 = augment(S0, True)
    dt = P.nominal.dt
    nom = control.ss(A0[: n + nw, : n + nw], A0[: n + nw, n + nw :], A0[n + nw :, : n + nw],
                     A0[n + nw :, n + nw :], dt)  # fmt: skip
    basis = [augment(S, False) for S in P.basis]
    P_aug = UncertainStateSpace(nom, basis, names=P.names)
    if scenarios is None:
        return P_aug, None

    def scenarios_aug(deltas):
        return augment(np.asarray(scenarios(deltas), float), True)

    return P_aug, scenarios_aug
