"""The paper's estimate of one plant's listed modes: circle fits and fusion (eqs. 2–10).

Per listed mode and channel, on dense points of the nominal curve (§II.B) around the
pole the mode claims on this plant (:mod:`ctrl_uncertain.modal.poles`), so the band
follows the plant. The SDOF assumption behind the circle (one mode plus a constant)
is made true before the fit rather than assumed: the terms of the nominal fit's other
poles inside the mode's band (unlisted neighbours) are subtracted from the curve, so a
second resonance in the band is fitted together with the mode, not into it. Modes on
several channels are fused (eqs. 7–10). On sampled data the curve is that of the data
with the hold divided out; a mode declared as an alias is mapped to its continuous pole
(eq. A1) and its modal constant is the projection of the arc on the ZOH image of a unit
mode there (eqs. Z1–Z2).
"""

from __future__ import annotations

import functools
import warnings

import numpy as np

from ..modal_sum import continuous_pole, zoh_basis
from .circle import CircleFit, circle_fit_mode, fit_circle, rigid_body_constant
from .fusion import fuse_circle_fits, tangential_variance
from .model import Mode
from .poles import claim, plant_band

__all__: list[str] = []

_N_DENSE = 2000  # dense nominal points per band (§II.B: "arbitrary density")


def channel_label(outputs, inputs, c) -> str:
    """``"output/input"`` of channel c."""
    return f"{outputs[c[0]]}/{inputs[c[1]]}"


def isolated_curve(nominal, keep: int, band):
    """The nominal curve minus the terms of its other poles inside ``band``."""
    wn = np.abs(nominal.poles)
    drop = [i for i in range(wn.size) if i != keep and band[0] <= wn[i] <= band[1]]

    def curve(omega):
        return nominal(omega) - nominal.terms(omega, drop)

    return curve


def _own_resonance(dense, own, plain, data_omega) -> CircleFit | None:
    """Circle fit of the claimed nominal pole's own term, if that term dominates the
    nominal curve at its peak (larger than all the other terms together there), else
    None."""
    try:
        fit = circle_fit_mode(dense, own(dense), data_omega=data_omega)
    except ValueError:
        return None
    at = np.array([fit.wn])
    term, total = own(at)[0], plain(at)[0]
    return fit if abs(term) > abs(total - term) else None


def _circle(name, dense, curve, plain, data_omega, where, widen: bool, own=None) -> CircleFit:
    """Circle fit of the isolated curve, once the plain nominal curve shows a resonance.

    The band must hold a resonance of the nominal curve itself (its sweep rate peaking
    inside, the paper's check; else ValueError, naming the mode) — or the term of the
    nominal pole the mode claims (``own``) must dominate the curve at its peak: a
    resonance too damped for its sweep rate to stand out of the curve's trend (seen: an
    alias image of apparent ζ = 0.17 on the PZT, 99 % of the curve at its peak, the sweep
    rate falling across the band) is circle-fitted on its own term, with a warning. The
    circle is then fitted to the curve with the band's other resonances taken out; if
    its arc cannot be (the subtracted neighbours distort it), the plain curve's fit is
    kept, with a warning.
    """
    fallback = None
    with warnings.catch_warnings(record=True) as caught_plain:
        warnings.simplefilter("always")
        try:
            plain_fit = circle_fit_mode(dense, plain(dense), data_omega=data_omega)
        except ValueError as exc:
            plain_fit = None if own is None else _own_resonance(dense, own, plain, data_omega)
            if plain_fit is None:
                raise ValueError(f"mode {name!r} ({where}): {exc}") from exc
            fallback = exc
    if fallback is not None:
        warnings.warn(
            f"mode {name!r} ({where}): the nominal curve's sweep rate shows no resonance in "
            f"the band ({fallback}); circle fitted to the term of the nominal pole the mode "
            "claims, which dominates the curve there",
            stacklevel=5,
        )
        return plain_fit
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fit = circle_fit_mode(dense, curve(dense), data_omega=data_omega)
        except ValueError as exc:
            fit, fallback, caught = plain_fit, exc, caught_plain
    if fallback is not None:
        warnings.warn(
            f"mode {name!r} ({where}): no circle fits the curve with the band's other "
            f"resonances taken out ({fallback}); circle fitted to the nominal curve as is",
            stacklevel=5,
        )
    for w in caught:
        text = str(w.message)
        if not widen:  # the band ends at a neighbour or the data: widening cannot help
            text = text.replace("; widen the band", " (the band cannot be wider here)")
        warnings.warn(f"mode {name!r} ({where}): {text}", stacklevel=5)
    return fit


def _diag(fit: CircleFit) -> dict:
    return {
        "arc_span_deg": float(np.degrees(fit.arc_span)),
        "circle_residual": fit.residual,
        "n_points": int(fit.omega.size),
        "n_data_points": fit.n_data_points,
        "circle": fit,
    }


def _alias_b0(fit: CircleFit, wn, zeta, hold_time, fraction=0.0) -> float:
    """Modal constant of the continuous mode behind an aliased arc (eqs. Z1–Z2; ZD with
    the fraction ε of the known delay, which turns the alias's arc)."""
    z = np.exp(1j * fit.omega * hold_time)
    x = fit.omega * hold_time
    hold = np.exp(-0.5j * x) * np.sinc(x / (2.0 * np.pi))  # the data had the hold divided out
    unit = zoh_basis(z, [wn], [zeta], hold_time, fraction)[0][0] / hold
    centre, _ = fit_circle(unit)
    u, g = unit - centre, fit.points - fit.center
    return float(np.real(np.vdot(u, g)) / np.real(np.vdot(u, u)))


def _resonant(spec, chans, claims, omega, frf, nominal, fuse, ny, nu, names, where, h, frac=0.0):
    """Circle-fit (and fused) modes of one listed resonant mode."""
    inputs, outputs = names
    label = {c: channel_label(outputs, inputs, c) for c in chans}
    lo, hi = claims["band"]
    dense = np.linspace(lo, hi, _N_DENSE)
    # "widen the band" only helps where the table's band (not the plant's own ± 3ζ, a
    # neighbour or the end of the data) cut the arc
    eps = 1e-9
    widen = (lo <= spec.band[0] * (1 + eps) and spec.band[0] > omega[0] * (1 + eps)) or (
        hi >= spec.band[1] * (1 - eps) and spec.band[1] < omega[-1] * (1 - eps)
    )
    fits = {
        c: _circle(
            spec.name,
            dense,
            isolated_curve(nominal[c], claims[c].index, spec.band),
            nominal[c],
            omega,
            where,
            widen,
            own=functools.partial(nominal[c].terms, indices=[claims[c].index]),
        )
        for c in chans
    }

    def physical(fit_wn, fit_zeta, fit, b0):
        if not spec.alias:
            return fit_wn, fit_zeta, b0
        wn, zeta = continuous_pole(fit_wn, fit_zeta, spec.alias, h)
        return wn, zeta, _alias_b0(fit, wn, zeta, h, frac)

    in_band = (omega >= lo) & (omega <= hi)
    if fuse and len(chans) > 1:
        variances = [
            tangential_variance(frf[c][in_band], nominal[c](omega[in_band]), fits[c].center)
            if in_band.sum() >= 2
            else 1.0
            for c in chans
        ]
        fused = fuse_circle_fits([fits[c] for c in chans], variances)
        res = np.zeros((ny, nu))
        wn = zeta = None
        for c, b0 in zip(chans, fused.b0, strict=True):
            wn, zeta, res[c] = physical(fused.wn, fused.zeta, fits[c], b0)
        diag = {label[c]: _diag(fits[c]) for c in chans}
        diag["fusion_weights"] = dict(zip(label.values(), fused.weights, strict=True))
        diag["fused"] = fused
        diag["plant_band"] = (lo, hi)
        diag["spec"] = spec.name
        return [Mode(spec.name, wn, zeta, res, "resonant", diag)]
    out = []
    for c in chans:
        res = np.zeros((ny, nu))
        wn, zeta, res[c] = physical(fits[c].wn, fits[c].zeta, fits[c], fits[c].b0)
        name = spec.name if len(chans) == 1 else f"{spec.name}[{label[c]}]"
        diag = {label[c]: _diag(fits[c]), "plant_band": (lo, hi), "spec": spec.name}
        out.append(Mode(name, wn, zeta, res, "resonant", diag))
    return out


def circle_modes(
    omega, frf, checked, nominal, claims, fuse, names, plant, hold_time=None, fraction=0.0
) -> list[Mode]:
    """Circle-fit modes of one plant (eqs. 2–10), bands following its nominal poles.

    Parameters
    ----------
    omega : ndarray
        Frequencies, rad/s.
    frf : ndarray, shape (ny, nu, L)
        The data (hold divided out on sampled data).
    checked : list
        ``check_modes`` output.
    nominal : dict
        Channel → NominalFit.
    claims : dict
        Mode name → {channel: Claim, "band": (lo, hi)}.
    fuse : bool
        Fuse modes on several channels.
    names : (inputs, outputs)
        Channel names.
    plant : str
        Plant name for messages.
    hold_time : float, optional
        Hold time of sampled data (aliased modes).
    fraction : float, optional
        Fractional part ε (s) of the known delay of sampled data (the aliases' images,
        eq. ZD of :mod:`ctrl_uncertain.modal_sum`); default 0.

    Returns
    -------
    list of Mode
        In table order (a non-fused shared mode gives one mode per channel).
    """
    ny, nu = frf.shape[:2]
    where = f"plant {plant!r}"
    out = []
    for spec, chans in checked:
        if spec.kind == "rigid":
            in_band = (omega >= spec.band[0]) & (omega <= spec.band[1])
            res = np.zeros((ny, nu))
            for c in chans:
                res[c], _ = rigid_body_constant(omega[in_band], frf[c][in_band])
            out.append(Mode(spec.name, 0.0, 0.0, res, "rigid"))
            continue
        out += _resonant(
            spec, chans, claims[spec.name], omega, frf, nominal, fuse, ny, nu, names, where,
            hold_time, fraction,
        )  # fmt: skip
    return out


def claims_of_plant(checked, nominal, omega, plant) -> dict:
    """Claims of every listed resonant mode (and its plant band); ValueError if none."""
    out: dict = {}
    for spec, chans in checked:
        if spec.kind != "resonant":
            continue
        per = {}
        for c in chans:
            got = claim(spec, c, nominal[c], omega)
            if got is None:
                raise ValueError(
                    f"mode {spec.name!r} (plant {plant!r}): the nominal fit has no resonance "
                    f"inside the band {spec.band_hz[0]:.6g}-{spec.band_hz[1]:.6g} Hz on "
                    f"channel {c}: no resonance inside the band"
                )
            per[c] = got
        out[spec.name] = per
    for spec, chans in checked:
        if spec.kind != "resonant":
            continue
        per = out[spec.name]
        lead = max(chans, key=lambda c: per[c].prominence)
        others = [
            out[o.name][lead].wn
            for o, oc in checked
            if o.kind == "resonant" and o.name != spec.name and lead in oc
        ]
        per["band"] = plant_band(spec, per[lead], others, omega)
    return out
