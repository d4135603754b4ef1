"""Variable projection and its Levenberg–Marquardt solver, for the joint polish.

The joint polish (:mod:`ctrl_uncertain.modal.polish`) is a separable least-squares
problem: for given poles (ωn, ζ of every group) the modal constants, nuisance
numerators and constants enter linearly. Per channel c, with ``w_c = 1/(σ_c |F_c|)``,

    r_c(θ) = P⊥_c(θ) y_c,   P⊥_c = I − Φ_c (Φ_cᵀ Φ_c)⁻¹ Φ_cᵀ,                      (V1)

where ``Φ_c`` holds the real and imaginary parts of the weighted basis columns of the
groups present on c (plus a constant) and ``y_c = F_c w_c``. The Jacobian is Kaufman's
``J_c ≈ −P⊥_c (∂Φ_c/∂θ) x_c`` (x_c the linear solution), sign folded into
``r = Φ x − y``. Channels share only the poles of the groups they have in common, so
``JᵀJ = Σ_c J_cᵀ J_c`` is assembled from small per-channel blocks and the damped
Gauss–Newton step solves a system of the size of θ: no SVD of the full Jacobian.
"""

from __future__ import annotations

import numpy as np

from ..modal_sum import delay_factor, zoh_basis, zoh_delay_coefficients, zoh_mode_coefficients
from ._lstsq import Gram

__all__: list[str] = []


def _stack(z: np.ndarray) -> np.ndarray:
    return np.concatenate([z.real, z.imag], axis=0)


def _weighted_rows(blocks, w) -> np.ndarray:
    """``_stack(concatenate(blocks).T * w)`` for complex blocks of shape (k_i, L), built in
    place: ``[Re; Im]`` of shape (2L, Σ k_i), column-major as that expression gives it
    (the Gram matrix's product then takes the same path, bit for bit)."""
    n_lines = w.size
    rows = np.empty((2 * n_lines, sum(blk.shape[0] for blk in blocks)), order="F")
    wc = w[:, None]
    lo = 0
    for blk in blocks:
        hi = lo + blk.shape[0]
        np.multiply(blk.real.T, wc, out=rows[:n_lines, lo:hi])
        np.multiply(blk.imag.T, wc, out=rows[n_lines:, lo:hi])
        lo = hi
    return rows


class VarPro:
    """Projected residual, Jacobian products and linear solution of the polish (eq. V1).

    Parameters
    ----------
    omega : ndarray, shape (L,)
        Frequencies, rad/s.
    frf : ndarray, shape (ny, nu, L)
        Data of one plant.
    groups : sequence of ModeGroup
        Pole groups (kind "resonant", "rigid" or "nuisance").
    channels : sequence of (int, int)
        Channels fitted.
    noise : dict, optional
        Channel → relative noise σ_c (weights ``1/(σ_c |F|)``); default 1 for all.
    delay : bool, optional
        Fit a common pure delay.
    hold_time : float, optional
        ZOH hold time h of sampled data (eqs. Z1–Z4), else continuous.
    fraction : float, optional
        Sampled data: the fractional part ε (s, ``0 ≤ ε < h``) of the known computation
        delay removed from the data; the basis is then the exactly sampled image with
        the delay inside the hold (eq. ZD of :mod:`ctrl_uncertain.modal_sum`), the
        constant column ``z^{ε/h − 1}`` (D seen through the delayed hold). Default 0.
    """

    def __init__(
        self, omega, frf, groups, channels, noise=None, delay=False, hold_time=None, fraction=0.0
    ):
        self.scale = float(omega[-1])  # s/ω_max keeps every column O(1)
        self.w = np.asarray(omega, float) / self.scale
        self.s = 1j * self.w
        self.ts = None if hold_time is None else float(hold_time) * self.scale
        self.z = None if hold_time is None else np.exp(self.s * self.ts)
        self.frac = 0.0 if hold_time is None else float(fraction) * self.scale
        # D through the delayed hold: D z^{ε/h − 1} (eq. ZD), D for ε = 0
        self.feed = (
            np.ones(self.s.size) if not self.frac else delay_factor(self.z, self.ts, self.frac)
        )
        self.groups = list(groups)
        self.channels = [tuple(c) for c in channels]
        noise = noise or {}
        self.weight = {
            c: 1.0 / (noise.get(c, 1.0) * np.maximum(np.abs(frf[c]), np.finfo(float).tiny))
            for c in self.channels
        }
        self.data = {c: frf[c] * self.weight[c] for c in self.channels}
        self.free = [k for k, g in enumerate(self.groups) if g.kind != "rigid"]
        self.position = {k: i for i, k in enumerate(self.free)}
        self.delay = bool(delay)
        self.n_params = 2 * len(self.free) + int(self.delay)
        # per channel: the groups present, in column order
        self.members = {
            c: [k for k, g in enumerate(self.groups) if c in g.channels] for c in self.channels
        }
        self._layouts = {}
        self._rigid_column = None
        self._cache = None

    def subset(self, keep) -> VarPro:
        """The same problem with only the groups ``keep`` (indices, in order).

        Parameters
        ----------
        keep : sequence of int
            Groups to keep.

        Returns
        -------
        VarPro
            A problem sharing the data and weights.
        """
        sub = VarPro.__new__(VarPro)
        sub.__dict__.update(self.__dict__)
        sub.groups = [self.groups[k] for k in keep]
        sub.free = [i for i, g in enumerate(sub.groups) if g.kind != "rigid"]
        sub.position = {k: i for i, k in enumerate(sub.free)}
        sub.members = {
            c: [i for i, g in enumerate(sub.groups) if c in g.channels] for c in sub.channels
        }
        sub.n_params = 2 * len(sub.free) + int(sub.delay)
        sub._layouts = {}
        sub._cache = None
        return sub

    # ------------------------------------------------------------------ parameters
    def pack(self) -> np.ndarray:
        """Starting parameters ``[log ω̃n, log ζ, (τ̃)]``."""
        wn = np.array([self.groups[k].wn for k in self.free]) / self.scale
        zeta = np.array([self.groups[k].zeta for k in self.free])
        return np.concatenate([np.log(wn), np.log(zeta), [0.0] if self.delay else []])

    def unpack(self, x):
        """(wn, zeta) per group in scaled units (0 for rigid groups)."""
        n = len(self.free)
        wn, zeta = np.zeros(len(self.groups)), np.zeros(len(self.groups))
        wn[self.free], zeta[self.free] = np.exp(x[:n]), np.exp(x[n : 2 * n])
        return wn, zeta

    # ------------------------------------------------------------------ basis
    def _basis(self, wn, zeta, derivatives: bool):
        """Columns 1/den and s/den of the free groups (or their ZOH images), and their
        derivatives in log ωn and log ζ, shape (G_free, L)."""
        wf, zf = wn[self.free], zeta[self.free]
        b, a, aux = self._values(wf, zf)
        if not derivatives:
            return b, a, None
        return b, a, self._derivatives(wf, zf, b, a, aux)

    def _values(self, wf, zf):
        """The basis columns ``(b, a)`` of poles ``wf, zf`` and what their derivatives
        reuse (:meth:`_derivatives`)."""
        if self.z is None:
            # den = (ωn² − ω²) + j 2ζωn ω on the axis, inverted in real arithmetic
            re = (wf**2)[:, None] - self.w[None] ** 2
            im = 2.0 * (zf * wf)[:, None] * self.w[None]
            mag = 1.0 / (re * re + im * im)
            inv = (re * mag) - 1j * (im * mag)
            return inv, self.s[None] * inv, (inv, im)
        z = self.z[None]
        if self.frac:
            # sampled with a fractional delay: the images of eq. ZD,
            # q (n2 z² + n1 z + n0)/D and q (m2 z² + m1 z + m0)/D, q = z^{ε/h − 1}
            coef = zoh_delay_coefficients(wf, zf, self.ts, self.frac)
            d1, d0, n2, n1, n0, m2, m1, m0 = (c[:, None] for c in coef)
            inv = self.feed[None] / (z * (z + d1) + d0)  # q / D
            b = ((n2 * z + n1) * z + n0) * inv
            a = ((m2 * z + m1) * z + m0) * inv
            return b, a, inv
        # sampled: exact ZOH images (eqs. Z1-Z3), h_b = (n1 z + n0)/D, h_a = m (z − 1)/D,
        # D = z² + d1 z + d0
        d1, d0, n1, n0, m = (c[:, None] for c in zoh_mode_coefficients(wf, zf, self.ts))
        inv = 1.0 / (z * (z + d1) + d0)
        return (n1 * z + n0) * inv, m * (z - 1.0) * inv, inv

    def _derivatives(self, wf, zf, b, a, aux) -> dict:
        """Derivatives of the columns ``(b, a)`` in log ωn and log ζ (:meth:`_values`).

        Sampled: from those of the scalar coefficients (central differences in log
        space, cheap) by the quotient rule.
        """
        if self.z is None:
            # ∂den/∂log ζ = 2ζωn s = j·im, ∂den/∂log ωn = 2ωn² + j·im; ∂(1/den) = −∂den/den²
            inv, im = aux
            inv2 = inv * inv
            db_v = -1j * im * inv2
            db_u = db_v - 2.0 * (wf**2)[:, None] * inv2
            return {"b": (db_u, db_v), "a": (self.s * db_u, self.s * db_v)}
        z, inv = self.z[None], aux
        step = 1e-6
        out = {"b": [], "a": []}
        for fu, fv in ((np.exp(step), 1.0), (1.0, np.exp(step))):
            if self.frac:
                hi = zoh_delay_coefficients(wf * fu, zf * fv, self.ts, self.frac)
                lo = zoh_delay_coefficients(wf / fu, zf / fv, self.ts, self.frac)
                dd1, dd0, dn2, dn1, dn0, dm2, dm1, dm0 = (
                    (up - down)[:, None] / (2 * step) for up, down in zip(hi, lo, strict=True)
                )
                q = (dd1 * z + dd0) * inv / self.feed[None]  # (∂D/∂θ) / D
                out["b"].append(((dn2 * z + dn1) * z + dn0) * inv - b * q)
                out["a"].append(((dm2 * z + dm1) * z + dm0) * inv - a * q)
                continue
            hi = zoh_mode_coefficients(wf * fu, zf * fv, self.ts)
            lo = zoh_mode_coefficients(wf / fu, zf / fv, self.ts)
            dd1, dd0, dn1, dn0, dm = (
                (up - down)[:, None] / (2 * step) for up, down in zip(hi, lo, strict=True)
            )
            q = (dd1 * z + dd0) * inv
            out["b"].append((dn1 * z + dn0) * inv - b * q)
            out["a"].append(dm * (z - 1.0) * inv - a * q)
        return {"b": tuple(out["b"]), "a": tuple(out["a"])}

    def _rigid(self):
        """Rigid-body column: 1/s̃², or its ZOH image T̃²(z + 1)/(2(z − 1)²) (eq. Z4);
        computed once (it does not depend on the parameters)."""
        if self._rigid_column is None:
            if self.z is None:
                col = 1.0 / self.s**2
            elif self.frac:  # eq. ZD at ωn = 0 (1/s² through the delayed hold)
                col = zoh_basis(self.z, [0.0], [0.0], self.ts, self.frac)[0][0]
            else:
                col = self.ts**2 * (self.z + 1.0) / (2.0 * (self.z - 1.0) ** 2)
            self._rigid_column = col
        return self._rigid_column

    def _layout(self, c):
        """Column layout of channel c: free-group positions of the 1/den and s/den
        columns, rigid groups, and the (group, part) label of every column."""
        if c not in self._layouts:
            b_groups = [k for k in self.members[c] if self.groups[k].kind != "rigid"]
            a_groups = [
                k
                for k in b_groups
                if self.groups[k].kind == "nuisance" or c in self.groups[k].complex_channels
            ]
            rigid = [k for k in self.members[c] if self.groups[k].kind == "rigid"]
            parts = (
                [(k, "b") for k in b_groups]
                + [(k, "a") for k in a_groups]
                + [(k, "b") for k in rigid]
                + [(None, "d")]
            )
            b_pos = np.array([self.position[k] for k in b_groups], int)
            a_pos = np.array([self.position[k] for k in a_groups], int)
            # row of each 1/den column in b_pos that also has an s/den column
            a_in_b = np.array([b_groups.index(k) for k in a_groups], int)
            self._layouts[c] = (b_pos, a_pos, a_in_b, len(rigid), parts)
        return self._layouts[c]

    def _columns(self, c, b, a):
        """Weighted complex columns (L, m) of channel c and their (group, part) labels."""
        b_pos, a_pos, _, n_rigid, parts = self._layout(c)
        blocks = [b[b_pos], a[a_pos]]
        if n_rigid:
            blocks.append(np.broadcast_to(self._rigid(), (n_rigid, self.s.size)))
        blocks.append(self.feed[None])
        cols = np.concatenate(blocks, axis=0).T * self.weight[c][:, None]
        return cols, parts

    def _rows(self, c, b, a):
        """``[Re; Im]`` of the weighted columns of channel c, shape (2L, m): the stacked
        :meth:`_columns`, written in place (no complex intermediate)."""
        b_pos, a_pos, _, n_rigid, parts = self._layout(c)
        blocks = [b[b_pos], a[a_pos]] + [self._rigid()[None]] * n_rigid + [self.feed[None]]
        return _weighted_rows(blocks, self.weight[c]), parts

    # ------------------------------------------------------------------ evaluation
    def _linear(self, x):
        """The linear solution at ``x``, per channel, kept for the Jacobian at the same
        ``x`` (the optimiser evaluates a trial's cost first, its Jacobian if accepted).

        Returns ``(wf, zf, b, a, aux, per_channel, cost, solutions)`` with
        ``per_channel[c] = (rows, y_c, gram, coef, r)``.
        """
        key = np.asarray(x, float).tobytes()
        if self._cache is not None and self._cache[0] == key:
            return self._cache[1]
        wn, zeta = self.unpack(x)
        wf, zf = wn[self.free], zeta[self.free]
        b, a, aux = self._values(wf, zf)
        shift = np.exp(self.s * x[-1]) if self.delay else None
        cost = 0.0
        per, solutions = {}, {}
        for c in self.channels:
            rows, parts = self._rows(c, b, a)
            y_c = self.data[c] * shift if self.delay else self.data[c]
            rhs = _stack(y_c)
            gram = Gram(rows)
            coef = gram.solve(rhs)
            r = rows @ coef - rhs
            cost += float(r @ r)
            solutions[c] = (parts, coef)
            per[c] = (rows, y_c, gram, coef, r)
        state = (wf, zf, b, a, aux, per, cost, solutions)
        self._cache = (key, state)
        return state

    def evaluate(self, x, jacobian: bool = True):
        """Residual (and Gauss–Newton blocks) at ``x``.

        Returns
        -------
        cost : float
            ``Σ_c ||r_c||²`` (χ² when the noise levels were given).
        gradient, hessian : ndarray or None
            ``Jᵀr`` and ``JᵀJ`` (eq. V1, Kaufman's Jacobian).
        solutions : dict
            Channel → (parts, linear coefficients).
        """
        wf, zf, b, a, aux, per, cost, solutions = self._linear(x)
        if not jacobian:
            return cost, None, None, solutions
        d = self._derivatives(wf, zf, b, a, aux)
        grad = np.zeros(self.n_params)
        hess = np.zeros((self.n_params, self.n_params))
        n_free = len(self.free)
        for c in self.channels:
            rows, y_c, gram, coef, r = per[c]
            b_pos, a_pos, a_in_b, _, _ = self._layout(c)
            nb = b_pos.size
            coef_b, coef_a = coef[:nb], coef[nb : nb + a_pos.size]
            # ∂(Φx)/∂θ for θ = log ωn, log ζ of each free group of the channel (Kaufman)
            du = coef_b[:, None] * d["b"][0][b_pos]
            dv = coef_b[:, None] * d["b"][1][b_pos]
            if a_pos.size:
                du[a_in_b] += coef_a[:, None] * d["a"][0][a_pos]
                dv[a_in_b] += coef_a[:, None] * d["a"][1][a_pos]
            idx = list(b_pos) + list(b_pos + n_free)
            # Kaufman's Jacobian is an approximation: no refinement needed
            jac = (
                gram.project_out(_weighted_rows([du, dv], self.weight[c]), refine=False)
                if nb
                else np.zeros((rows.shape[0], 0))
            )
            if self.delay:
                # r = Φx − P(y e^{s̃τ}) ... ∂r/∂τ = −P⊥ s̃ y (exact, y depends on τ)
                col = -gram.project_out(_stack(self.s * y_c)[:, None])
                jac = np.concatenate([jac, col], axis=1)
                idx = idx + [self.n_params - 1]
            idx = np.array(idx, int)
            grad[idx] += jac.T @ r
            hess[np.ix_(idx, idx)] += jac.T @ jac
        return cost, grad, hess, solutions

    def significance(self, x) -> np.ndarray:
        """χ² lost, per group, when that group alone is removed with the poles fixed.

        For fixed poles the linear coefficients are a least-squares solution; removing
        the columns S of a group raises the cost by exactly ``x_Sᵀ (G⁻¹)_SS⁻¹ x_S`` per
        channel (G the Gram matrix of the unit-norm columns, x their coefficients).

        Parameters
        ----------
        x : ndarray
            Parameters.

        Returns
        -------
        ndarray, shape (n_groups,)
            Summed over the group's channels.
        """
        *_, per, _, solutions = self._linear(x)
        out = np.zeros(len(self.groups))
        for c in self.channels:
            gram, parts = per[c][2], solutions[c][0]
            coef = per[c][3] * gram.norms  # unit-norm units
            inv = np.linalg.pinv(gram.gram, hermitian=True)
            labels = [k for k, _ in parts]
            for k in set(labels) - {None}:
                idx = [i for i, lab in enumerate(labels) if lab == k]
                block = np.linalg.pinv(inv[np.ix_(idx, idx)], hermitian=True)
                out[k] += float(coef[idx] @ block @ coef[idx])
        return out

    def determination(self, x) -> dict:
        """Channel → (parts, t-values, correlations) of the linear coefficients at ``x``.

        With χ² costs the coefficients' covariance is ``G⁻¹`` (G the Gram matrix of the
        weighted columns, unit-norm scaled), so ``t = |x| / sqrt((G⁻¹)_ii)`` says how many
        standard errors each coefficient is from zero, and G itself holds the columns'
        correlations (1 for collinear columns).

        Parameters
        ----------
        x : ndarray
            Parameters.

        Returns
        -------
        dict
            Channel → (list of (group, part), ndarray t, ndarray correlations).
        """
        *_, per, _, solutions = self._linear(x)
        out = {}
        for c in self.channels:
            gram, parts = per[c][2], solutions[c][0]
            coef = per[c][3] * gram.norms
            se = np.sqrt(np.maximum(np.diag(np.linalg.pinv(gram.gram, hermitian=True)), 0.0))
            out[c] = (parts, np.abs(coef) / np.maximum(se, np.finfo(float).tiny), gram.gram)
        return out

    def relative_residuals(self, x, frf) -> dict:
        """Channel → ``(F − G)/(σ F)`` at ``x`` (eq. W1 of :mod:`.whiteness`).

        Parameters
        ----------
        x : ndarray
            Parameters.
        frf : ndarray, shape (ny, nu, L)
            The data the problem was built on.

        Returns
        -------
        dict
            Complex normalised residual per channel.
        """
        wn, zeta = self.unpack(x)
        b, a, _ = self._basis(wn, zeta, False)
        shift = np.exp(self.s * x[-1]) if self.delay else 1.0
        out = {}
        for c in self.channels:
            cols, _ = self._columns(c, b, a)
            y = self.data[c] * shift
            rows = _stack(cols)
            coef = Gram(rows).solve(_stack(y))
            # y − Φx = (F e^{sτ} − G)/(σ|F|): divide by the data's phase (and the shift)
            out[c] = (y - cols @ coef) * np.abs(frf[c]) / (frf[c] * shift)
        return out


def _predicted_gain(grad, hess, x, lower, upper) -> float:
    """χ² decrease a full Gauss–Newton step would still bring (free parameters only)."""
    held = ((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0))
    g = grad[~held]
    if g.size == 0:
        return 0.0
    step = np.linalg.lstsq(hess[np.ix_(~held, ~held)], -g, rcond=1e-12)[0]
    return float(-(g @ step))  # cost = rᵀr: decrease 2gᵀδ − δᵀHδ = −gᵀδ at the GN step


def levenberg_marquardt(
    problem: VarPro, x0, lower, upper, *, max_iter: int = 100, tol=1e-10, unit: float | None = None
):
    """Box-constrained Levenberg–Marquardt on a :class:`VarPro` problem.

    Damped Gauss–Newton steps ``(JᵀJ + λ diag(JᵀJ)) δ = −Jᵀr`` on the free parameters
    (those at a bound whose gradient pushes outwards are held), projected onto the box,
    accepted when they lower the cost (λ then shrinks, else grows). Stops when an
    accepted step lowers the cost by less than ``tol`` (relative), when the costs are χ²
    values (``unit`` = 1, the cost of one unit of noise) and a step lowers it by less than
    1e-4 units, the last five together by less than one (the optimiser is crawling along
    a direction the noise cannot resolve) or a full Gauss–Newton step would lower it by
    less than 0.1 (the parameters are within a fraction of their standard errors of the
    optimum), or after ``max_iter`` evaluations.

    Returns
    -------
    x : ndarray
        Final parameters.
    cost, initial_cost : float
        Final and starting cost.
    n_evaluations : int
        Residual evaluations used.
    """
    x = np.clip(np.asarray(x0, float), lower, upper)
    cost, grad, hess, _ = problem.evaluate(x)
    initial = cost
    n_eval = 1
    lam = 1e-3
    history = [cost]
    while n_eval < max_iter and x.size:
        held = ((x <= lower) & (grad > 0)) | ((x >= upper) & (grad < 0))
        free = ~held
        h = hess[np.ix_(free, free)]
        diag = np.maximum(np.diag(h), 1e-12 * max(np.diag(h).max(initial=0.0), 1e-300))
        step = np.zeros_like(x)
        try:
            step[free] = np.linalg.solve(h + lam * np.diag(diag), -grad[free])
        except np.linalg.LinAlgError:
            lam *= 10.0
            continue
        trial = np.clip(x + step, lower, upper)
        trial_cost = problem.evaluate(trial, jacobian=False)[0]
        n_eval += 1
        if trial_cost < cost:
            gain = cost - trial_cost
            x, lam = trial, max(lam / 3.0, 1e-9)
            cost, grad, hess, _ = problem.evaluate(x)
            n_eval += 1
            history.append(cost)
            if gain < tol * cost:
                break
            if unit is not None and (
                gain < 1e-4 * unit
                or (len(history) > 5 and history[-6] - cost < unit)
                or _predicted_gain(grad, hess, x, lower, upper) < 0.1 * unit
            ):
                break
        else:
            lam *= 4.0
            if lam > 1e12:
                break
    return x, cost, initial, n_eval
