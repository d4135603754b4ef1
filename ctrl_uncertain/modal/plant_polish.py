"""The joint polish of one plant: what it fits, where it starts, and its guards.

The polish (:func:`~ctrl_uncertain.modal.polish.polish_plant`) fits every listed mode
together with a nuisance pair for every nominal pole the listed modes do not claim
(:mod:`ctrl_uncertain.modal.poles`), weighted by ``1/(σ_c |F|)`` with σ_c the data-only
noise level of each channel, so that its cost is χ² (maximum likelihood for relative
Gaussian noise). Around it:

* **start**: the better (lower χ²) of the circle-fit values (the paper's estimate) and
  the claimed nominal poles; the optimiser only goes down from there;
* **guards**: a nuisance pair may not cancel a listed mode of its channel (make its
  modal constant undetermined: less than one standard error from zero, through
  columns collinear with it) nor duplicate it (a statistically indistinct pole the
  data do not need): the two would trade
  huge opposite residues (seen: ±7.5e12 on a listed mode, exported model error 1e5).
  Such a pair is removed and the polish rerun;
* **pairs by criterion**: nuisance pairs that do not pay for their four parameters
  (χ² lost without them, poles fixed, below the Bayesian information criterion's
  ``4 ln(2L)``) are dropped; then, while a channel's residual is not white
  (:mod:`ctrl_uncertain.modal.whiteness`), a pair is added at each non-white misfit —
  above the band when the misfit is at its top — and kept if it lowers χ² by more
  than ``4 ln(2L)`` per pair. The listed modes' constraints (real modal constants,
  shared poles) can leave a misfit the free nominal fit did not (a broad unlisted mode
  under a listed one): this is where it gets its pair;
* **roles**: a listed mode keeps the dominant resonance of its band; where a nuisance
  pair dominates it on a channel, the two poles are exchanged — and for a listed mode
  fitted on several channels, the alternative with the listed pole at the pair's
  resonance and the pair moved to the channels it was not on (the shared pole settles
  between two unresolved resonances of one channel, the others then fit their own with
  a pair on top of the listed term) is polished too; the better by the information
  criterion is kept unless χ² rises by more than a pair's price. Checked after the
  first polish and again after the growth;
* **never worse than the start**: if the result fits worse than the circle-fit start
  (it can only after a guard removed a pair), the start is returned with a warning
  that says why.
"""

from __future__ import annotations

import functools
import warnings
from dataclasses import replace

import numpy as np

from ..modal_sum import apparent_pole, continuous_pole, zoh_basis
from ..zoh_delay import delay_fraction
from ._varpro import VarPro
from .nominal import above_band_pole, misfit_poles
from .poles import group_start, nuisance_groups
from .polish import ModeGroup, PolishResult, polish_plant
from .quality import AMPLIFICATION
from .whiteness import whiteness_test

__all__: list[str] = []


def _spec_name(mode) -> str:
    """The mode-table name of a circle-fit mode (a non-fused mode is ``name[out/in]``)."""
    return mode.diagnostics.get("spec", mode.name)


def _listed_groups(modes, checked, claims, hold_time, use_claims: bool) -> list[ModeGroup]:
    specs = {spec.name: spec for spec, _ in checked}
    out = []
    for m in modes:
        chans = tuple(tuple(int(i) for i in c) for c in np.argwhere(m.residues != 0))
        wn, zeta = m.wn, m.zeta
        base = _spec_name(m)
        if use_claims and m.kind == "resonant":
            per = {c: v for c, v in claims[base].items() if c in chans}
            wn, zeta = group_start(specs[base], per, hold_time)
        out.append(ModeGroup(chans, float(wn), float(zeta), m.kind))
    return out


def _apparent(u, v, hold_time) -> complex:
    """Pole where the data see it, from log ωn and log ζ (apparent when sampled)."""
    wn, zeta = np.exp(u), np.exp(v)
    if hold_time is not None and zeta < 1.0:
        wn, zeta = apparent_pole(wn, zeta, hold_time)
    wn, zeta = float(wn), float(zeta)
    return complex(-zeta * wn, wn * np.sqrt(max(1.0 - zeta**2, 0.0)))


def _indistinct(problem: VarPro, x, cov, j: int, k: int, hold_time) -> bool:
    """Are the poles of groups j and k the same within their statistical uncertainty?

    Wald test of ``p_j = p_k`` (apparent poles, as the data see them): the squared
    distance in units of the covariance of the difference, from the polish's
    Gauss–Newton covariance ``(JᵀJ)⁻¹`` (χ² costs), against the 99 % point of χ² with
    2 degrees of freedom. A duplicated resonance has a near-singular information matrix
    and passes; two modes the data tell apart do not, however much they overlap.
    """
    n = len(problem.free)
    ij = [problem.position[j], problem.position[k]]
    cols = [ij[0], ij[0] + n, ij[1], ij[1] + n]
    sc = np.log(problem.scale)
    u = [x[ij[0]] + sc, x[ij[1]] + sc]
    v = [x[ij[0] + n], x[ij[1] + n]]
    diff = _apparent(u[0], v[0], hold_time) - _apparent(u[1], v[1], hold_time)
    grad = np.zeros((2, 4))
    step = 1e-7
    for q in range(4):
        du = [0.0, 0.0, 0.0, 0.0]
        du[q] = step
        shifted = _apparent(u[0] + du[0], v[0] + du[1], hold_time) - _apparent(
            u[1] + du[2], v[1] + du[3], hold_time
        )
        d = (shifted - diff) / step
        grad[:, q] = [d.real, d.imag]
    var = grad @ cov[np.ix_(cols, cols)] @ grad.T
    delta = np.array([diff.real, diff.imag])
    stat = float(delta @ np.linalg.pinv(var, hermitian=True) @ delta)
    return stat < -2.0 * np.log(0.01)  # χ²₂ at 99 %: P(X > t) = e^{−t/2}


def _on_listed(problem, x, result: PolishResult, groups, n_listed, hold_time, omega, frf):
    """Nuisance groups that duplicate a listed mode, or make its modal constant moot.

    Poles compared where the data see them (apparent poles on sampled data), with
    half-power widths σ = ζωn:

    * duplicates: a nuisance pole within the wider half-power width of a listed one
      and statistically the same pole (:func:`_indistinct`) — candidates, dropped only
      if the data do not need them;
    * cancelling: a listed modal constant no longer determined by the data — less than
      one standard error from zero — because a nuisance pair's columns are collinear
      with the listed one (a near-coincident pole trading huge opposite residues; seen:
      ±7.5e12 on a listed mode, exported model error 1e5): the nuisance pair most
      correlated with it goes, always; and a listed mode whose own term exceeds the data
      at its peak by more than :data:`~ctrl_uncertain.modal.quality.AMPLIFICATION` (an
      order of magnitude: something cancels it) loses the nuisance pair within its
      half-power width that is largest there. A genuine neighbour, however much it
      overlaps, leaves the listed constant determined, the listed term of the order of
      the data, and stays.

    Returns (duplicates, cancelling): lists of group indices.
    """
    fr = problem.frac / problem.scale  # the delay fraction ε of the basis, in s

    @functools.cache
    def cov():  # Gauss–Newton covariance, only when a pair is close enough to test
        return np.linalg.pinv(problem.evaluate(x)[2], hermitian=True)

    def pole(k):
        p = _apparent(np.log(result.wn[k]), np.log(result.zeta[k]), hold_time)
        return p, -p.real

    duplicates = []
    for k in range(n_listed, len(groups)):
        pn, sn = pole(k)
        for j in range(n_listed):
            shared = set(groups[j].channels) & set(groups[k].channels)
            if groups[j].kind != "resonant" or not shared:
                continue
            pl, sl = pole(j)
            if abs(pn - pl) < max(sn, sl) and _indistinct(problem, x, cov(), j, k, hold_time):
                duplicates.append((j, k))
                break
    cancelling = []
    for j in range(n_listed):
        if groups[j].kind != "resonant":
            continue
        pl, sl = pole(j)
        for c in groups[j].channels:
            w, mag = _peak(result, j, c, hold_time, fr)
            level = abs(np.interp(np.clip(w, omega[0], omega[-1]), omega, np.abs(frf[c])))
            if mag <= AMPLIFICATION * level:
                continue
            near = [
                k
                for k in range(n_listed, len(groups))
                if c in groups[k].channels and abs(pole(k)[0] - pl) < max(pole(k)[1], sl)
            ]
            if near:
                k = max(near, key=lambda k: _peak(result, k, c, hold_time, fr)[1])
                if k not in cancelling:
                    cancelling.append(k)
    for parts, t, corr in problem.determination(x).values():
        for i, (j, _) in enumerate(parts):
            if j is None or j >= n_listed or groups[j].kind != "resonant" or t[i] >= 1.0:
                continue
            nuis = [q for q, (k, _) in enumerate(parts) if k is not None and k >= n_listed]
            if nuis:
                q = max(nuis, key=lambda q: abs(corr[i, q]))
                if parts[q][0] not in cancelling:
                    cancelling.append(parts[q][0])
    return duplicates, cancelling


def _peak(result: PolishResult, k: int, c, hold_time, fraction=0.0) -> tuple[float, float]:
    """(apparent peak frequency, magnitude of group k's term there) on channel c."""
    wn, zeta = float(result.wn[k]), float(result.zeta[k])
    p = _apparent(np.log(wn), np.log(zeta), hold_time)
    w = abs(p.imag) or abs(p)
    value = result.coefficients[k].get(c, 0.0)
    a, b = value if isinstance(value, tuple) else (0.0, value)
    if hold_time is None:
        s = 1j * w
        return w, float(abs((a * s + b) / (s * s + 2.0 * zeta * wn * s + wn * wn)))
    h_b, h_a = zoh_basis(np.exp([1j * w * hold_time]), [wn], [zeta], hold_time, fraction)
    return w, float(abs(a * h_a[0, 0] + b * h_b[0, 0]))


def _swapped(result: PolishResult, groups, n_listed: int, bands, hold_time, fraction=0.0):
    """(listed, nuisance) pairs where a nuisance resonance dominates a listed mode's band.

    A listed mode is the dominant resonance of its band (that is how it claimed its
    pole); if after the polish a nuisance pair on the same channel peaks inside that band
    higher than the listed mode does, the two have traded roles in a local optimum.
    """
    out = []
    for j in range(n_listed):
        if groups[j].kind != "resonant" or bands[j] is None:
            continue
        lo, hi = bands[j]
        for c in groups[j].channels:
            _, listed = _peak(result, j, c, hold_time, fraction)
            best = None
            for k in range(n_listed, len(groups)):
                if c not in groups[k].channels:
                    continue
                w, mag = _peak(result, k, c, hold_time, fraction)
                if lo <= w <= hi and mag > listed and (best is None or mag > best[1]):
                    best = (k, mag)
            if best is not None:
                out.append((j, best[0]))
                break
    return out


def _score(result: PolishResult, groups, penalty: float) -> float:
    """Bayesian information criterion of a polish (σ known): χ² plus the price of its
    nuisance pairs (4 parameters each) and tied s-terms (1 each)."""
    n_pairs = sum(g.kind == "nuisance" for g in groups)
    n_tied = sum(len(g.complex_channels) for g in groups)
    return result.cost + penalty * (n_pairs + 0.25 * n_tied)


def _restart(groups, result: PolishResult, drop=()) -> list[ModeGroup]:
    """The groups at the result's poles, without the dropped ones."""
    out = []
    for k, g in enumerate(groups):
        if k in drop:
            continue
        if g.kind == "rigid":
            out.append(g)
        else:
            out.append(replace(g, wn=float(result.wn[k]), zeta=float(result.zeta[k])))
    return out


def _problem(omega, frf, groups, result, channels, noise, delay, hold_time, fraction=0.0):
    """The polish problem at the result's poles (and delay)."""
    problem = VarPro(
        omega, frf, _restart(groups, result), channels, noise, delay, hold_time, fraction
    )
    x = problem.pack()
    if delay:
        x[-1] = result.delay * problem.scale
    return problem, x


def _listed_pole(nuisance: ModeGroup, spec, hold_time) -> tuple[float, float]:
    """Start of a listed mode at a nuisance pair's resonance (its continuous image if the
    mode is an alias)."""
    if hold_time is None or not spec.alias:
        return nuisance.wn, nuisance.zeta
    return continuous_pole(nuisance.wn, nuisance.zeta, spec.alias, hold_time)


def _exchanged(groups, j: int, k: int, spec, hold_time, channels=None) -> list[ModeGroup]:
    """The groups with listed mode j at nuisance pair k's resonance and k at j's pole
    (where the data see it if j is an alias), k on ``channels`` if given."""
    out = list(groups)
    gj, gk = out[j], out[k]
    wj, zj = _listed_pole(gk, spec, hold_time)
    out[j] = replace(gj, wn=wj, zeta=zj)
    wk, zk = gj.wn, gj.zeta
    if hold_time is not None and spec.alias:
        # the nuisance pair takes the alias's image (where the data see it)
        wk, zk = _polar(_apparent(np.log(gj.wn), np.log(gj.zeta), hold_time))
    out[k] = replace(gk, wn=wk, zeta=zk, channels=gk.channels if channels is None else channels)
    return out


def _polar(p: complex) -> tuple[float, float]:
    wn = float(abs(p))
    return wn, float(max(-p.real / wn, 1e-4))


def _misfit_groups(problem: VarPro, x, omega, frf, noise) -> list[ModeGroup]:
    """A nuisance pair at each misfit where a channel's polished residual is not white.

    As in the nominal fit's growth (:func:`~ctrl_uncertain.nominal.misfit_poles`): one
    pole pair fitted locally to the misfit of each non-white region, at most as many
    per channel as half its pairs; a misfit at the top of the band may give a pair
    above it.
    """
    extra = []
    for c, rel in problem.relative_residuals(x, frf).items():
        test = whiteness_test(rel)
        if test.white:
            continue
        misfit = rel * noise[c] * frf[c]  # F − G
        limit = max(2, sum(c in g.channels for g in problem.groups) // 2)
        for p in misfit_poles(omega, frf[c], frf[c] - misfit, test, limit):
            extra.append(ModeGroup((c,), *_polar(p), "nuisance"))
    return extra


def _pair_room(nominal: dict) -> dict:
    """Most pole pairs the polished model may hold per channel: 1.5 × the nominal fit's.

    The nominal fit is a free rational model of the channel whose order was grown until
    its residual was white (:mod:`~ctrl_uncertain.modal.whiteness`): its number of
    resonant pole pairs ``n`` is the data's own count of resonances. A modal model of
    the right form (hold, delay, measurement) needs about as many; the growth adds at
    most half of a channel's pairs per round (:func:`_misfit_groups`), so ``n + n/2``
    allows one such round beyond the rational fit's count. A model that needs more is
    fitting a model-form error, and growing it only costs time (at 300 lines a plain
    ZOH fit of multirate-hold data grew to 116 pairs in 107 polishes).
    """
    room = {}
    for c, fit in nominal.items():
        n = _nominal_pairs(fit)
        room[c] = max(2, n + (n + 1) // 2)
    return room


def _nominal_pairs(fit) -> int:
    """Resonant pole pairs of a nominal fit (poles with Im > 0)."""
    return int(np.count_nonzero(np.asarray(fit.poles).imag > 0))


def _pairs_on(groups: list, c) -> int:
    """Pole pairs of the model on channel ``c`` (listed modes and nuisance pairs)."""
    return sum(c in g.channels for g in groups if g.kind != "rigid")


def _within_room(extra: list, groups: list, room: dict) -> list:
    """The candidate pairs that keep every channel within its room (first ones first)."""
    count = {c: _pairs_on(groups, c) for c in room}
    kept = []
    for g in extra:
        if all(count.get(c, 0) < room.get(c, 0) for c in g.channels):
            kept.append(g)
            for c in g.channels:
                count[c] = count.get(c, 0) + 1
    return kept


def _warn_model_form(plant, wanted, extra, groups, nominal) -> None:
    full = sorted({c for g in wanted if g not in extra for c in g.channels})
    counts = ", ".join(
        f"{c}: {_pairs_on(groups, c)} pairs vs {_nominal_pairs(nominal[c])} in the nominal fit"
        for c in full
    )
    warnings.warn(
        f"plant {plant!r}: the modal model's residual is still not white with 1.5 times "
        f"the pole pairs of the free rational fit on channel(s) {counts}: the model form "
        "may not match the data; check the measurement settings (sample time, hold "
        "divisions, delay). Stopping the growth of nuisance pairs there.",
        stacklevel=4,
    )


def _insignificant(problem: VarPro, x, n_listed: int, penalty: float) -> list[int]:
    """Nuisance groups that do not pay for their 4 parameters, dropped one at a time.

    The least significant nuisance pair (χ² lost without it, poles fixed) goes while
    it explains less than the information criterion's price; then the rest are
    re-assessed without it.
    """
    dropped: list[int] = []
    groups = list(problem.groups)
    keep = list(range(len(groups)))
    while True:
        sub = problem.subset(keep)
        n_free = len(problem.free)
        idx = [problem.position[k] for k in keep if groups[k].kind != "rigid"]
        xs = np.concatenate([x[:n_free][idx], x[n_free : 2 * n_free][idx], x[2 * n_free :]])
        gain = sub.significance(xs)
        candidates = [i for i, k in enumerate(keep) if k >= n_listed]
        if not candidates:
            return dropped
        worst = min(candidates, key=lambda i: gain[i])
        if gain[worst] >= penalty:
            return dropped
        dropped.append(keep.pop(worst))


def polish_modes(
    omega, frf, checked, modes, nominal, claims, noise, *, delay, hold_time, sample_time,
    hold_divisions, plant, known_delay=0.0,
):  # fmt: skip
    """Joint polish of one plant's listed modes with every unclaimed nominal pole.

    Parameters
    ----------
    omega, frf : ndarray
        Frequencies (rad/s) and the plant's data (known delay removed).
    checked : list
        ``check_modes`` output.
    modes : list of Mode
        The circle-fit modes (the paper's estimate, and one start).
    nominal : dict
        Channel → NominalFit (on the data with the hold divided out when sampled).
    claims : dict
        Mode name → {channel: Claim, "band": ...} (:mod:`~ctrl_uncertain.modal.plant_circle`).
    noise : dict
        Channel → data-only noise level σ_c.
    delay : bool
        Fit a pure delay.
    hold_time, sample_time : float or None
        Sampled data: hold time h and sample time T.
    hold_divisions : int
        Multirate hold N.
    plant : str
        Plant name for messages.
    known_delay : float, optional
        Computation delay (s) of the held input removed from ``frf``; on sampled data
        its fraction of a hold period enters the basis (eq. ZD of
        :mod:`ctrl_uncertain.modal_sum`).

    Returns
    -------
    result : PolishResult
        Groups in the order ``groups``.
    groups : list of ModeGroup
        The listed groups (as ``modes``) followed by the nuisance groups.
    """
    nyquist = np.inf if hold_time is None else np.pi / hold_time
    claimed = {}
    for per in claims.values():
        for c, v in per.items():
            if c != "band":
                claimed.setdefault(c, set()).add(v.index)
    nuisance = nuisance_groups(nominal, claimed, nyquist)
    channels = list(nominal)
    kw = dict(
        channels=channels, delay=delay, sample_time=sample_time, hold_divisions=hold_divisions,
        noise=noise, known_delay=known_delay,
    )  # fmt: skip
    fraction = delay_fraction(hold_time, known_delay)
    circle_start = _listed_groups(modes, checked, claims, hold_time, use_claims=False)
    claim_start = _listed_groups(modes, checked, claims, hold_time, use_claims=True)
    n_listed = len(circle_start)

    def cost_at(groups):
        problem = VarPro(omega, frf, groups, channels, noise, delay, hold_time, fraction)
        return problem.evaluate(problem.pack(), jacobian=False)[0]

    circle_cost = cost_at(circle_start + nuisance)
    start = circle_start if circle_cost <= cost_at(claim_start + nuisance) else claim_start

    penalty = 4.0 * np.log(2 * omega.size)  # BIC price of a pair: 2 pole, 2 numerator
    room = _pair_room(nominal)
    specs = {spec.name: spec for spec, _ in checked}
    spec_of = [specs[_spec_name(m)] for m in modes]

    def guarded(groups):
        """Polish, then drop nuisance pairs that cancel listed modes (always); for pairs
        that duplicate a listed pole, keep the best by the information criterion of:
        dropping them, dropping them and regrowing pairs at the new misfit (they stood
        in for a neighbour), tying them to the listed pole (a complex residue), or
        keeping them."""
        result = polish_plant(omega, frf, groups, **kw)
        for _ in range(len(groups)):
            problem, x = _problem(
                omega, frf, groups, result, channels, noise, delay, hold_time, fraction
            )
            dup, cancel = _on_listed(problem, x, result, groups, n_listed, hold_time, omega, frf)
            if cancel:
                groups = _restart(groups, result, drop=cancel)
                result = polish_plant(omega, frf, groups, **kw)
                continue
            if not dup:
                break
            drop = [k for _, k in dup]
            dropped = _restart(groups, result, drop=drop)
            options = [(dropped, polish_plant(omega, frf, dropped, **kw))]
            # the pair may stand in for a neighbour elsewhere: regrow at the new misfit
            problem_d, x_d = _problem(
                omega, frf, dropped, options[0][1], channels, noise, delay, hold_time, fraction
            )
            regrow = _within_room(_misfit_groups(problem_d, x_d, omega, frf, noise), dropped, room)
            if regrow:
                regrown = _restart(dropped, options[0][1]) + regrow
                options.append((regrown, polish_plant(omega, frf, regrown, **kw)))
            # or the data need a second term on that very pole: the listed residue is
            # complex there (non-proportional damping); tie it to the listed pole
            tied = _restart(groups, result)
            for j, k in dup:
                extra = tuple(
                    c for c in groups[k].channels
                    if c in tied[j].channels and c not in tied[j].complex_channels
                )  # fmt: skip
                tied[j] = replace(tied[j], complex_channels=tied[j].complex_channels + extra)
            tied = [g for i, g in enumerate(tied) if i not in drop]
            options.append((tied, polish_plant(omega, frf, tied, **kw)))
            best = min(options, key=lambda o: _score(o[1], o[0], penalty))
            if _score(best[1], best[0], penalty) >= _score(result, groups, penalty):
                break  # distinct after all: the data need them
            groups, result = best
        return groups, result

    bands = [s.band if m.kind == "resonant" else None for m, s in zip(modes, spec_of, strict=True)]

    def keep_roles(groups, result):
        """Listed modes keep the dominant resonance of their bands: where a nuisance pair
        dominates, exchange the two poles — or, for a listed mode on several channels,
        move the pair to the channels that do not have it (:func:`_on_shared_pole`),
        whichever fits better — and keep that unless χ² rises by more than a pair's price.
        """
        for _ in range(n_listed):
            swaps = _swapped(result, groups, n_listed, bands, hold_time, fraction)
            if not swaps:
                break
            swapped = _restart(groups, result)
            moved = _restart(groups, result)
            for j, k in swaps:
                swapped = _exchanged(swapped, j, k, spec_of[j], hold_time)
                others = tuple(c for c in groups[j].channels if c not in groups[k].channels)
                moved = _exchanged(moved, j, k, spec_of[j], hold_time, others or None)
            options = [guarded(swapped)]
            if moved != swapped:
                options.append(guarded(moved))
            trial_groups, trial = min(options, key=lambda o: _score(o[1], o[0], penalty))
            if trial.cost > result.cost + penalty:
                break
            groups, result = trial_groups, trial
        return groups, result

    groups, result = keep_roles(*guarded(start + nuisance))
    problem, x = _problem(omega, frf, groups, result, channels, noise, delay, hold_time, fraction)
    drop = _insignificant(problem, x, n_listed, penalty)
    if drop:  # nuisance pairs that only fit noise (the polish moved them there)
        groups, result = guarded(_restart(groups, result, drop=drop))
    warned = False
    for _ in range(omega.size // 20):  # nuisance pairs while a residual is not white
        problem, x = _problem(
            omega, frf, groups, result, channels, noise, delay, hold_time, fraction
        )
        wanted = _misfit_groups(problem, x, omega, frf, noise)
        extra = _within_room(wanted, groups, room)
        if len(extra) < len(wanted) and not warned:
            _warn_model_form(plant, wanted, extra, groups, nominal)
            warned = True
        if not extra:
            break
        grown = None
        # candidates: the pairs at the misfits, or one pair above the band per channel
        above = [
            ModeGroup(g.channels, *_polar(above_band_pole(omega)), "nuisance")
            for g in {g.channels: g for g in extra}.values()
        ]
        for candidate in (extra, above):
            trial_groups, trial = guarded(_restart(groups, result) + candidate)
            added = len(trial_groups) - len(groups)
            if added > 0 and result.cost - trial.cost > penalty * added:
                grown = trial_groups, trial
                break
        if grown is None:
            break
        groups, result = grown
    if len(groups) > n_listed:  # the growth may have split a listed mode again
        groups, result = keep_roles(groups, result)
    if result.cost > circle_cost:
        warnings.warn(
            f"plant {plant!r}: the joint polish ended at χ² {result.cost:.6g}, above its "
            f"circle-fit start ({circle_cost:.6g}): the guards removed or tied nuisance "
            "pairs that cancelled or duplicated listed modes and the rest could not make up "
            "for them; keeping the circle-fit values (with the nominal fit's other poles)",
            stacklevel=3,
        )
        groups = circle_start + nuisance
        result = polish_plant(omega, frf, groups, max_nfev=1, **kw)
    return result, groups
