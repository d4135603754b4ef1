"""Modal identification of every plant of a batch (paper §II.B–III.A).

Per plant: nominal curve of every used channel (§II.B) → circle fit of every
mode on dense nominal points (eqs. 2–5) → data fusion of modes listed on
several channels (eqs. 7–10) → feedthrough by least squares → optional joint
polish of all modes (:mod:`ctrl_uncertain.modal.polish`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits
from tqdm.auto import tqdm

from ..frf import FRFBatch
from ..nominal import NominalFit, fit_nominal
from .circle import CircleFit, circle_fit_mode, rigid_body_constant
from .fusion import fuse_circle_fits, tangential_variance
from .model import ModalModel, Mode, NuisanceTerm
from .polish import ModeGroup, polish_plant
from .spec import ModeSpec, check_modes

__all__ = ["ModalFit", "fit_modal", "fit_plant"]

_N_DENSE = 2000  # dense nominal points per band (§II.B: "arbitrary density")
_MAX_NUISANCE = 3  # per channel; more free poles degrade the fit (notes/findings.md)


@dataclass(frozen=True)
class ModalFit:
    """Modal models of every plant of a batch.

    Parameters
    ----------
    models : tuple of ModalModel
        One per plant, in batch order, all with the same modes in the same order.
    modes : tuple of ModeSpec
        The mode table used.
    fuse : bool
        Whether shared modes were fused.
    polish : bool
        Whether the joint polish was applied.
    nominal : tuple of dict
        Per plant, channel → :class:`~ctrl_uncertain.nominal.NominalFit`.
    """

    models: tuple[ModalModel, ...]
    modes: tuple[ModeSpec, ...]
    fuse: bool
    polish: bool
    nominal: tuple[dict, ...] = field(default=(), repr=False)

    def parameters(self) -> tuple[list[str], np.ndarray]:
        """Parameter names and the (plants × parameters) table.

        Returns
        -------
        names : list of str
            See :meth:`ModalModel.parameters`.
        table : ndarray, shape (n_plants, n_parameters)
            One row per plant.

        Raises
        ------
        ValueError
            If the plants' parameter lists differ (a mode absent on some plant).
        """
        names, rows = None, []
        for model in self.models:
            n, v = model.parameters()
            if names is None:
                names = n
            elif n != names:
                raise ValueError(f"models: plant {model.name!r} has different parameters")
            rows.append(v)
        return names, np.array(rows)

    def statespaces(self) -> list:
        """Canonical modal realization of every plant (eq. 6).

        Returns
        -------
        list of ModalStateSpace
            One per plant.
        """
        return [m.to_statespace() for m in self.models]


def _channel_label(batch: FRFBatch, c: tuple[int, int]) -> str:
    return f"{batch.outputs[c[0]]}/{batch.inputs[c[1]]}"


def _nominal_fits(batch, p, checked) -> dict:
    used = sorted({c for _, chans in checked for c in chans})
    fits = {}
    for c in used:
        anchors = [
            0.5 * (max(spec.band[0], batch.omega[0]) + min(spec.band[1], batch.omega[-1]))
            for spec, chans in checked
            if c in chans and spec.kind == "resonant"
        ]
        rigid = any(c in chans and spec.kind == "rigid" for spec, chans in checked)
        fits[c] = fit_nominal(batch.omega, batch.frf[p][c], anchors=anchors, rigid=rigid)
    return fits


def _circle(spec, c, omega_dense, nominal, batch, where) -> CircleFit:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            fit = circle_fit_mode(omega_dense, nominal(omega_dense), data_omega=batch.omega)
        except ValueError as exc:
            raise ValueError(f"mode {spec.name!r} ({where}): {exc}") from exc
    for w in caught:
        warnings.warn(f"mode {spec.name!r} ({where}): {w.message}", stacklevel=4)
    return fit


def _diag(fit: CircleFit) -> dict:
    return {
        "arc_span_deg": float(np.degrees(fit.arc_span)),
        "circle_residual": fit.residual,
        "n_points": int(fit.omega.size),
        "n_data_points": fit.n_data_points,
        "circle": fit,
    }


def _circle_modes(batch, p, checked, nominal, fuse) -> list[Mode]:
    ny, nu = batch.n_outputs, batch.n_inputs
    omega, frf = batch.omega, batch.frf[p]
    modes = []
    for spec, chans in checked:
        lo, hi = max(spec.band[0], omega[0]), min(spec.band[1], omega[-1])
        in_band = (omega >= lo) & (omega <= hi)
        if spec.kind == "rigid":
            res = np.zeros((ny, nu))
            for c in chans:
                res[c], _ = rigid_body_constant(omega[in_band], frf[c][in_band])
            modes.append(Mode(spec.name, 0.0, 0.0, res, "rigid"))
            continue
        dense = np.linspace(lo, hi, _N_DENSE)
        where = f"plant {batch.plants[p]!r}"
        fits = {c: _circle(spec, c, dense, nominal[c], batch, where) for c in chans}
        if fuse and len(chans) > 1:
            variances = [
                tangential_variance(frf[c][in_band], nominal[c](omega[in_band]), fits[c].center)
                for c in chans
            ]
            fused = fuse_circle_fits([fits[c] for c in chans], variances)
            res = np.zeros((ny, nu))
            for c, b0 in zip(chans, fused.b0, strict=True):
                res[c] = b0
            diag = {_channel_label(batch, c): _diag(fits[c]) for c in chans}
            diag["fusion_weights"] = dict(
                zip([_channel_label(batch, c) for c in chans], fused.weights, strict=True)
            )
            diag["fused"] = fused
            modes.append(Mode(spec.name, fused.wn, fused.zeta, res, "resonant", diag))
        else:
            for c in chans:
                res = np.zeros((ny, nu))
                res[c] = fits[c].b0
                name = spec.name if len(chans) == 1 else f"{spec.name}[{_channel_label(batch, c)}]"
                diag = {_channel_label(batch, c): _diag(fits[c])}
                modes.append(Mode(name, fits[c].wn, fits[c].zeta, res, "resonant", diag))
    return modes


def _feedthrough(omega, frf, modes, channels) -> np.ndarray:
    """D per channel: weighted least-squares constant of F − Σ modes (1/|F| weights)."""
    ny, nu = frf.shape[:2]
    tmp = ModalModel(tuple(modes), np.zeros((ny, nu)), ("",) * nu, ("",) * ny)
    rest = frf - tmp.frequency_response(omega)
    d = np.zeros((ny, nu))
    for c in channels:
        w2 = 1.0 / np.maximum(np.abs(frf[c]), np.finfo(float).tiny) ** 2
        d[c] = np.sum(w2 * rest[c].real) / np.sum(w2)  # argmin Σ w²|r − d|² over real d
    return d


def _nuisance_groups(omega, checked, nominal: dict[tuple, NominalFit]) -> list[ModeGroup]:
    """Nominal-fit poles not matched to a listed mode, plus pairs above the band."""
    groups = []
    for c, fit in nominal.items():
        bands = [spec.band for spec, chans in checked if c in chans and spec.kind == "resonant"]
        wn, zeta = fit.pole_pairs()
        matched = set()
        for lo, hi in bands:
            inside = np.flatnonzero((wn >= lo) & (wn <= hi))
            if inside.size:
                centre = 0.5 * (lo + hi)
                matched.add(int(inside[np.argmin(np.abs(wn[inside] - centre))]))
        lowest = min((b[0] for b in bands), default=omega[0])
        top = max((b[1] for b in bands), default=omega[-1])
        keep = [
            k
            for k in range(wn.size)
            if k not in matched
            and wn[k] > lowest
            and not any(lo <= wn[k] <= hi for lo, hi in bands)
            and zeta[k] < 1.0
        ]
        above = [k for k in keep if wn[k] > top]
        others = [k for k in keep if wn[k] <= top]
        chosen = [(wn[k], zeta[k]) for k in sorted(above, key=lambda k: wn[k])]
        for factor in (1.3, 2.0):
            if len(chosen) >= 2:
                break
            chosen.append((factor * omega[-1], 0.05))
        chosen += [(wn[k], zeta[k]) for k in others]
        for w, z in chosen[:_MAX_NUISANCE]:
            groups.append(ModeGroup((c,), float(w), float(max(z, 1e-4)), "nuisance"))
    return groups


def _polish(batch, p, checked, modes, nominal):
    groups = [
        ModeGroup(tuple(map(tuple, np.argwhere(m.residues != 0))), m.wn, m.zeta, m.kind)
        for m in modes
    ]
    nuisance = _nuisance_groups(batch.omega, checked, nominal)
    result = polish_plant(batch.omega, batch.frf[p], groups + nuisance, channels=list(nominal))
    polished = []
    for k, m in enumerate(modes):
        res = np.zeros_like(m.residues)
        for c, b in result.coefficients[k].items():
            res[c] = b
        diag = dict(m.diagnostics)
        diag["circle_fit"] = {"wn": m.wn, "zeta": m.zeta, "residues": m.residues}
        polished.append(
            Mode(m.name, float(result.wn[k]), float(result.zeta[k]), res, m.kind, diag)
        )
    terms = []
    for k in range(len(modes), len(modes) + len(nuisance)):
        for c, (a, b) in result.coefficients[k].items():
            terms.append(NuisanceTerm(c, float(result.wn[k]), float(result.zeta[k]), (a, b)))
    return polished, tuple(terms), result


def fit_plant(
    batch: FRFBatch, p: int, modes: Sequence[ModeSpec], *, fuse: bool = True, polish: bool = True
) -> tuple[ModalModel, dict]:
    """Identify the modal model of plant ``p`` (see :func:`fit_modal`).

    Parameters
    ----------
    batch : FRFBatch
        The data.
    p : int
        Plant index.
    modes : sequence of ModeSpec
        Mode table.
    fuse : bool, optional
        Fuse modes listed on several channels.
    polish : bool, optional
        Joint least-squares polish.

    Returns
    -------
    model : ModalModel
        The plant's model.
    nominal : dict
        Channel → nominal fit.
    """
    checked = check_modes(modes, batch)
    nominal = _nominal_fits(batch, p, checked)
    found = _circle_modes(batch, p, checked, nominal, fuse)
    terms = ()
    if polish:
        found, terms, _ = _polish(batch, p, checked, found, nominal)
    feed = _feedthrough(batch.omega, batch.frf[p], found, list(nominal))
    model = ModalModel(
        tuple(found), feed, batch.inputs, batch.outputs, batch.plants[p], nuisance=terms
    )
    _check_quality(batch, p, model, nominal, polish)
    return model, nominal


def _check_quality(batch, p, model, nominal, polished) -> None:
    """Warn when the model misses the data by far more than the noise.

    The nominal fit's relative RMS error estimates the noise. A model that is
    several times worse cannot be explained by noise: typically dynamics outside
    the model form, most often a pure delay (its phase −ωτ is not a modal sum).
    The warning reports a delay estimate from a linear fit of the phase error.
    """
    if not polished:
        return
    response = model.frequency_response(batch.omega, nuisance=True)
    for c, nom in nominal.items():
        data = batch.frf[p][c]
        rel = np.sqrt(np.mean(np.abs(response[c] / data - 1) ** 2))
        if rel <= 3.0 * nom.rms_relative_error + 1e-3:
            continue
        phase = np.unwrap(np.angle(data / response[c]))
        slope = np.polyfit(batch.omega, phase, 1)[0]
        warnings.warn(
            f"plant {batch.plants[p]!r}, channel {_channel_label(batch, c)}: the modal model "
            f"misses the data by {100 * rel:.2g} % RMS, noise is about "
            f"{100 * nom.rms_relative_error:.2g} %; the phase error suggests a pure delay of "
            f"{-slope:.3g} s (remove it from the data, or list the missing modes)",
            stacklevel=3,
        )


def fit_modal(
    batch: FRFBatch,
    modes: Sequence[ModeSpec],
    fuse: bool = True,
    polish: bool = True,
    *,
    progress: bool = True,
) -> ModalFit:
    """Identify the modal model of every plant of a batch (eqs. 1–10).

    Per plant: a nominal vector-fitting curve of every channel used by a mode
    (§II.B); the SDOF circle fit of each resonant mode on dense nominal points
    (eqs. 2–5) — rigid-body modes by least squares on −ω²G; data fusion of modes
    listed on several channels (eqs. 7–10); then, with ``polish=True`` (the
    default), a joint weighted least-squares fit of all modes started from the
    circle-fit values; finally the feedthrough D by least squares.

    Parameters
    ----------
    batch : FRFBatch
        Measured FRFs.
    modes : sequence of ModeSpec
        Mode table (see :func:`~ctrl_uncertain.modal.spec.suggest_modes`).
    fuse : bool, optional
        One common ωn, ζ for a mode listed on several channels (10 states instead
        of 16 on the paper's example). With ``False`` every channel of a mode gets
        its own block, named ``name[output/input]``.
    polish : bool, optional
        Joint least-squares polish; ``False`` returns the paper's circle-fit result.
    progress : bool, optional
        Show a progress bar over plants.

    Returns
    -------
    ModalFit
        Models of every plant.

    Raises
    ------
    ValueError
        If the mode table does not fit the data (see
        :func:`~ctrl_uncertain.modal.spec.check_modes`) or a band holds no
        resonance; the message names the mode.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> batch, truth = cu.datasets.dual_stage_hdd(n_plants=2)
    >>> modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    >>> fit = cu.fit_modal(batch, modes, progress=False)
    >>> fit.models[0].to_statespace().nstates
    10
    """
    if not isinstance(batch, FRFBatch):
        raise ValueError(f"batch: expected an FRFBatch, got {type(batch).__name__}")
    modes = tuple(modes)
    check_modes(modes, batch)
    models, nominals = [], []
    # the per-plant problems are small dense ones: threaded BLAS only adds overhead
    with threadpool_limits(limits=1, user_api="blas"):
        for p in tqdm(range(batch.n_plants), desc="modal fit", disable=not progress, unit="plant"):
            model, nominal = fit_plant(batch, p, modes, fuse=fuse, polish=polish)
            models.append(model)
            nominals.append(nominal)
    return ModalFit(tuple(models), modes, fuse, polish, tuple(nominals))
