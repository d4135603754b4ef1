"""Modal identification of every plant of a batch (paper §II.B–III.A).

Per plant: nominal curve of every used channel (§II.B) → circle fit of every
mode on dense nominal points (eqs. 2–5) → data fusion of modes listed on
several channels (eqs. 7–10) → feedthrough by least squares → optional joint
polish of all modes (:mod:`ctrl_uncertain.modal.polish`).

Sampled data (``batch.measurement`` with a ``sample_time``, see
:mod:`ctrl_uncertain.data.measurement`): the nominal and circle fits run on the data
with the hold and delay divided out approximately (the ZOH's own response
``e^{−jωT/2} sin(ωT/2)/(ωT/2)``; aliasing is left in), which is accurate well
below the Nyquist frequency; the joint polish then fits the exact ZOH image of
the continuous modal sum (eqs. Z1–Z4 of :mod:`~ctrl_uncertain.modal.polish`),
so the identified ωn, ζ and modal constants are those of the continuous plant.
The known delay (``Measurement.delay``) is that of the held input, τ = d h + ε: the
data are fitted with it removed (``F e^{jωτ}``) by the exactly sampled images times
``e^{jωτ}``, in which the fraction ε sits inside the hold, also for D (eq. ZD of
:mod:`ctrl_uncertain.modal_sum`; exact, eq. M1 of :mod:`ctrl_uncertain.data.measurement`).
With a multirate hold (``hold_divisions=N``, eq. M2) every hold model uses the
hold time ``h = T/N`` (``Measurement.hold_time``); the data stay below π/T.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import replace

import numpy as np

from ..data.frf import FRFBatch
from ..data.noise import estimate_noise
from ..data.parallel import map_plants
from ..data.store import FRFStore
from ..modal_sum import delay_factor
from ..zoh_delay import delay_fraction
from ._sampled import _hold_response, _zoh_modal_response
from .circle import CircleFit
from .fit_result import ModalFit
from .fusion import FusedMode
from .model import ModalModel, Mode, NuisanceTerm, register_identification
from .nominal import fit_nominal
from .plant_circle import channel_label, circle_modes, claims_of_plant
from .plant_polish import polish_modes
from .quality import check_delay, check_exported
from .spec import ModeSpec, check_modes
from .warped import WarpedNominal, warp

__all__ = ["ModalFit", "fit_modal", "fit_plant"]

_NOISE_FLOOR = float(np.sqrt(np.finfo(float).eps))


def _channel_label(batch: FRFBatch, c: tuple[int, int]) -> str:
    return channel_label(batch.outputs, batch.inputs, c)


def _nominal_fits(omega, frf, checked, noise, hold_time=None, fraction=0.0) -> dict:
    """Nominal curve of every used channel, order by whiteness against its noise level.

    Sampled data (``hold_time``): fitted in the Tustin variable on the warped grid
    (:mod:`ctrl_uncertain.modal.warped`), where they are exactly rational — with a
    delay fraction ε once the factor ``z^{ε/h − 1}`` of eq. ZD is divided out (the
    data are then ``C (zI − Φ)⁻¹ (Γ₀ z + Γ₁) + D``, rational in z; the rigid body's
    1/w term is ``(h/2 − ε)/w``, i.e. ``rigid_hold = 2ε − h``).
    """
    used = sorted({c for _, chans in checked for c in chans})
    grid = omega if hold_time is None else warp(omega, hold_time)
    rigid_hold = 0.0 if hold_time is None else hold_time
    if fraction:
        frf = frf / delay_factor(np.exp(1j * omega * hold_time), hold_time, fraction)
        rigid_hold = 2.0 * fraction - hold_time
    fits = {}
    for c in used:
        anchors = [
            0.5 * (spec.band[0] + spec.band[1])
            for spec, chans in checked
            if c in chans and spec.kind == "resonant"
        ]
        if hold_time is not None:
            anchors = list(warp(anchors, hold_time))
        rigid = any(c in chans and spec.kind == "rigid" for spec, chans in checked)
        fit = fit_nominal(
            grid, frf[c], anchors=anchors, rigid=rigid, noise=noise[c], rigid_hold=rigid_hold
        )
        fits[c] = fit if hold_time is None else WarpedNominal(fit, hold_time, fraction)
    return fits


def _feedthrough(omega, frf, modes, channels, hold_time=None, fraction=0.0) -> np.ndarray:
    """D per channel: weighted least-squares constant of F − Σ modes (1/|F| weights).

    For sampled data the modes enter through their exact ZOH image at the hold
    time; D itself is unchanged by the hold, but seen as ``D z^{ε/h − 1}`` through a
    delay fraction ε (eq. ZD of :mod:`ctrl_uncertain.modal_sum`).
    """
    ny, nu = frf.shape[:2]
    tmp = ModalModel(tuple(modes), np.zeros((ny, nu)), ("",) * nu, ("",) * ny)
    col = np.ones(omega.size)
    if hold_time is None:
        rest = frf - tmp.frequency_response(omega)
    else:
        rest = frf - _zoh_modal_response(tmp, omega, hold_time, nuisance=False, fraction=fraction)
        col = delay_factor(np.exp(1j * omega * hold_time), hold_time, fraction)
    d = np.zeros((ny, nu))
    for c in channels:
        w2 = 1.0 / np.maximum(np.abs(frf[c]), np.finfo(float).tiny) ** 2
        # argmin Σ w²|r − d q|² over real d, |q| = 1: d = Σ w² Re(q̄ r) / Σ w²
        d[c] = np.sum(w2 * (np.conj(col) * rest[c]).real) / np.sum(w2)
    return d


def _polish(batch, p, checked, modes, nominal, claims, noise, delay, measurement, known=0.0):
    sampled = measurement is not None and measurement.sampled
    result, groups = polish_modes(
        batch.omega,
        batch.frf[p],
        checked,
        modes,
        nominal,
        claims,
        noise,
        delay=delay,
        hold_time=measurement.hold_time if sampled else None,
        sample_time=measurement.sample_time if sampled else None,
        hold_divisions=measurement.hold_divisions if sampled else 1,
        plant=batch.plants[p],
        known_delay=known if sampled else 0.0,
    )
    polished, tied = [], []
    for k, m in enumerate(modes):
        res = np.zeros_like(m.residues)
        for c, b in result.coefficients[k].items():
            if isinstance(b, tuple):  # complex residue: b0 and an s-term on the same pole
                tied.append(NuisanceTerm(c, float(result.wn[k]), float(result.zeta[k]),
                                         (b[0], 0.0)))  # fmt: skip
                b = b[1]
            res[c] = b
        diag = dict(m.diagnostics)
        diag["circle_fit"] = {"wn": m.wn, "zeta": m.zeta, "residues": m.residues}
        polished.append(
            Mode(m.name, float(result.wn[k]), float(result.zeta[k]), res, m.kind, diag)
        )
    terms = list(tied)
    for k in range(len(modes), len(groups)):
        for c, (a, b) in result.coefficients[k].items():
            terms.append(NuisanceTerm(c, float(result.wn[k]), float(result.zeta[k]), (a, b)))
    return polished, tuple(terms), result


def fit_plant(
    batch: FRFBatch,
    p: int,
    modes: Sequence[ModeSpec],
    *,
    fuse: bool = True,
    polish: bool = True,
    delay: bool | float = False,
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
    delay : bool or float, optional
        ``False``: no delay in the model form (a delay in the data is then reported
        as a misfit with a delay estimate) — except that the delay of
        ``batch.measurement``, when set, is removed as a known delay; ``True``: the
        polish fits a pure delay τ common to all channels (``G(s) e^{-sτ}``); a
        number: a known delay in s, removed from the data (``F e^{+jωτ}``) before
        any fit. On sampled data a known delay (the measurement's or a number) is that
        of the held input: its fraction of a hold period enters the ZOH images (eq. M1
        of :mod:`ctrl_uncertain.data.measurement`); a fitted one (``True``) stays a
        pure delay outside the hold.

    Returns
    -------
    model : ModalModel
        The plant's model: the CONTINUOUS modes, also for sampled data
        (``batch.measurement.sample_time`` set: the polish fits their exact ZOH
        image at the hold time, see :mod:`~ctrl_uncertain.modal.polish`;
        ``hold_divisions`` > 1: at ``T/N``, eq. M2). ``model.delay`` is the
        known plus fitted delay.
    nominal : dict
        Channel → nominal fit.

    Raises
    ------
    ValueError
        If the mode table does not fit the data or ``delay`` is invalid.
    """
    measurement = batch.measurement
    h = None if measurement is None else measurement.hold_time
    known_delay = _known_delay(measurement, delay)
    if known_delay or not isinstance(delay, bool):
        compensated = batch.frf[p] * np.exp(1j * batch.omega * known_delay)
        batch = FRFBatch(
            batch.omega,
            compensated,
            batch.inputs,
            batch.outputs,
            [batch.plants[p]],
            measurement=measurement,
        )
        p = 0
        if not isinstance(delay, bool):
            delay = False
    checked = check_modes(modes, batch)
    omega, frf = batch.omega, batch.frf[p]
    # sampled: the known delay is that of the held input; its fraction of a hold period
    # enters every image (eq. M1 of ctrl_uncertain.data.measurement, eq. ZD of modal_sum)
    frac = delay_fraction(h, known_delay)
    # data-only noise level per channel (ctrl_uncertain.data.noise): no model can bias it
    used = sorted({c for _, chans in checked for c in chans})
    # (at least √eps: below that, exact data differ from any fit by rounding only)
    noise = {c: max(float(estimate_noise(frf[c], omega)), _NOISE_FLOOR) for c in used}
    # nominal fit in the Tustin variable on sampled data; circle fits on the data with
    # the hold divided out (approximate)
    start = frf if h is None else frf / _hold_response(omega, h)
    nominal = _nominal_fits(omega, frf, checked, noise, h, frac)
    claims = claims_of_plant(checked, nominal, omega, batch.plants[p])
    names = (batch.inputs, batch.outputs)
    found = circle_modes(
        omega, start, checked, nominal, claims, fuse, names, batch.plants[p], h, frac
    )
    terms, fitted_delay, fit_feed = (), 0.0, None
    if polish:
        found, terms, result = _polish(
            batch, p, checked, found, nominal, claims, noise, delay, measurement, known_delay
        )
        fitted_delay, fit_feed = result.delay, result.feedthrough
    feed = _feedthrough(omega, frf, found, used, h, frac)
    model = ModalModel(
        tuple(found),
        feed,
        batch.inputs,
        batch.outputs,
        batch.plants[p],
        nuisance=terms,
        delay=fitted_delay + known_delay,
        nuisance_feedthrough=fit_feed,
        noise=_noise_table(noise, frf.shape[:2]),
    )
    if polish:
        _report_delay(model, omega, fitted=delay)
        if delay is False and h is None:
            check_delay(claims, nominal, omega, batch.plants[p])
        labels = {c: _channel_label(batch, c) for c in used}
        check_exported(
            model, omega, frf, noise, labels, hold_time=h, fitted_delay=delay, fraction=frac
        )
    return model, nominal


def _noise_table(noise: dict, shape) -> np.ndarray:
    """Channel → noise level as an (ny, nu) table, 0 on unused channels."""
    table = np.zeros(shape)
    for c, sigma in noise.items():
        table[c] = sigma
    return table


def _report_delay(model, omega, fitted) -> None:
    """Warn about a fitted pure delay whose phase at the top exceeds 0.01 rad."""
    top = omega[-1]
    if fitted and abs(model.delay) * top > 1e-2:
        warnings.warn(
            f"plant {model.name!r}: the data show a pure delay of {model.delay:.4g} s "
            f"({np.degrees(model.delay * top):.3g} deg of phase at {top / (2 * np.pi):.4g} Hz);"
            " the modes were fitted with it, the state-space model leaves it out "
            "(ModalModel.delay)",
            stacklevel=3,
        )


def _without_dense_points(diag: dict) -> dict:
    """Diagnostics minus the circle-fit and fusion objects (they hold the dense points)."""
    return {
        k: _without_dense_points(v) if isinstance(v, dict) else v
        for k, v in diag.items()
        if not isinstance(v, (CircleFit, FusedMode))
    }


def _fit_modal_task(batch, p, modes, fuse, polish, delay, diagnostics) -> tuple[ModalModel, dict]:
    """Worker of :func:`fit_modal` (module level: picklable); light models if asked."""
    model, nominal = fit_plant(batch, p, modes, fuse=fuse, polish=polish, delay=delay)
    if not diagnostics:
        modes_light = tuple(
            replace(m, diagnostics=_without_dense_points(m.diagnostics)) for m in model.modes
        )
        model = replace(model, modes=modes_light)
    return model, nominal


def fit_modal(
    batch: FRFBatch | FRFStore,
    modes: Sequence[ModeSpec],
    fuse: bool = True,
    polish: bool = True,
    *,
    delay: bool | float = False,
    progress: bool = True,
    executor: Executor | None = None,
    chunk_size: int | None = None,
    errors: str = "raise",
    diagnostics: bool = True,
) -> ModalFit:
    """Identify the modal model of every plant of a batch (eqs. 1–10).

    Per plant: a nominal vector-fitting curve of every channel used by a mode
    (§II.B); the SDOF circle fit of each resonant mode on dense nominal points
    (eqs. 2–5) — rigid-body modes by least squares on −ω²G; data fusion of modes
    listed on several channels (eqs. 7–10); then, with ``polish=True`` (the
    default), a joint weighted least-squares fit of all modes started from the
    circle-fit values; finally the feedthrough D by least squares.

    Plants are independent: they are processed in chunks through
    :func:`ctrl_uncertain.data.parallel.map_plants`, serially or on any
    :class:`concurrent.futures.Executor`, with results equal bit for bit.

    Parameters
    ----------
    batch : FRFBatch or FRFStore
        Measured FRFs, in memory or on disk (:class:`~ctrl_uncertain.data.store.FRFStore`:
        each task then reads only its own chunk, so memory is bounded by the
        chunk size).
    modes : sequence of ModeSpec
        Mode table (see :func:`~ctrl_uncertain.modal.spec.suggest_modes`).
    fuse : bool, optional
        One common ωn, ζ for a mode listed on several channels (10 states instead
        of 16 on the paper's example). With ``False`` every channel of a mode gets
        its own block, named ``name[output/input]``.
    polish : bool, optional
        Joint least-squares polish; ``False`` returns the paper's circle-fit result.
    delay : bool or float, optional
        ``False``: no delay in the model form (a delay in the data is then reported
        as a misfit with a delay estimate); ``True``: the polish fits a pure delay τ
        common to all channels (``G(s) e^{-sτ}``); a number: a known delay in s,
        removed from the data (``F e^{+jωτ}``) before any fit (on sampled data: the
        delay of the held input, see :func:`fit_plant`).
    progress : bool, optional
        Show a progress bar over plants (advanced as chunks complete).
    executor : concurrent.futures.Executor, optional
        ``None`` (default) runs in this process; a
        :class:`~concurrent.futures.ProcessPoolExecutor` uses the local cores;
        ``dask.distributed.Client(...).get_executor()`` runs on a Dask cluster
        (see :func:`~ctrl_uncertain.app.executors.executor_from_config`). Not shut down.
    chunk_size : int, optional
        Plants per task; default: the stored chunks of a chunked store, else about
        four tasks per worker, at most 32 plants
        (:func:`~ctrl_uncertain.data.parallel.default_chunk_size`).
    errors : {"raise", "collect"}, optional
        ``"raise"``: a failing plant raises :class:`ValueError` naming its index
        and name, chained to the original error. ``"collect"``: the other plants
        are identified; :attr:`ModalFit.errors` maps failed plant index → message,
        :attr:`ModalFit.models` holds the successful plants only and
        :attr:`ModalFit.plant_indices` says which.
    diagnostics : bool, optional
        Keep the full per-mode diagnostics (with ``False`` the circle-fit and
        fusion objects, which hold the dense points, are dropped from
        ``Mode.diagnostics``, keeping the scalar entries: about 2 kB per plant
        instead of about 280 kB; use it for thousands of plants). Parameters are
        the same either way.

    Returns
    -------
    ModalFit
        Models of every (successful) plant, in plant order.

    Raises
    ------
    ValueError
        If an argument is invalid, the mode table does not fit the data (see
        :func:`~ctrl_uncertain.modal.spec.check_modes`), or, with
        ``errors="raise"``, a plant fails (e.g. a band holds no resonance): the
        message names the plant and the mode.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> batch, truth = cu.datasets.dual_stage_hdd(n_plants=2)
    >>> modes = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    >>> fit = cu.fit_modal(batch, modes, progress=False)
    >>> fit.models[0].to_statespace().nstates
    10

    On the local cores (a Dask client's ``get_executor()`` works the same way):

    >>> from concurrent.futures import ProcessPoolExecutor
    >>> with ProcessPoolExecutor(2) as pool:  # doctest: +SKIP
    ...     fit = cu.fit_modal(batch, modes, executor=pool, progress=False)
    """
    if not isinstance(batch, (FRFBatch, FRFStore)):
        raise ValueError(f"batch: expected an FRFBatch or an FRFStore, got {type(batch).__name__}")
    if not isinstance(diagnostics, bool):
        raise ValueError(f"diagnostics: expected a bool, got {diagnostics!r}")
    if not isinstance(delay, bool) and (
        not isinstance(delay, (int, float, np.integer, np.floating)) or not np.isfinite(delay)
    ):
        raise ValueError(f"delay: expected True, False or a finite delay in s, got {delay!r}")
    if modes is None or isinstance(modes, (str, bytes)) or not hasattr(modes, "__iter__"):
        raise ValueError(
            f"modes: expected a list of ModeSpec (see load_modes, suggest_modes), got {modes!r}"
        )
    modes = tuple(modes)
    checked = check_modes(modes, batch if isinstance(batch, FRFBatch) else batch[0])
    if isinstance(batch, FRFBatch):  # a channel without signal: no mode can be fitted on it
        for i, j in sorted({c for _, chans in checked for c in chans}):
            dead = np.flatnonzero(np.all(batch.frf[:, i, j] == 0, axis=-1))
            if dead.size:
                raise ValueError(
                    f"batch: channel {batch.outputs[i]}/{batch.inputs[j]} has no signal (all "
                    f"zero) in plant(s) {[batch.plants[p] for p in dead[:5]]}; fix the data "
                    "or leave the channel out of the mode table"
                )
    # fit_plant per plant, in chunks; each worker limits BLAS to one thread and
    # drops the heavy diagnostics before sending back (bounded parent memory)
    result = map_plants(
        _fit_modal_task,
        batch,
        args=(modes, fuse, polish, delay, diagnostics),
        executor=executor,
        chunk_size=chunk_size,
        errors=errors,
        progress=progress,
        desc="modal fit",
    )
    models = [model for model, _ in result.values]
    return ModalFit(
        tuple(models),
        modes,
        fuse,
        polish,
        tuple(nominal for _, nominal in result.values),
        plant_indices=result.indices,
        errors=result.errors,
        hold_time=_hold_time(batch),
        known_delay=_known_delay(batch.measurement, delay),
    )


def _known_delay(measurement, delay) -> float:
    """The delay of the held input taken as known: a number given, else the measurement's
    (unless ``delay=True`` fits one)."""
    if not isinstance(delay, bool):
        known = float(delay)
        if not np.isfinite(known):
            raise ValueError(f"delay: expected True, False or a finite delay in s, got {delay!r}")
        return known
    return measurement.delay if delay is False and measurement is not None else 0.0


def _hold_time(batch) -> float | None:
    """Hold time of sampled data (None for continuous-time data or a store without one)."""
    measurement = batch.measurement
    return measurement.hold_time if measurement is not None and measurement.sampled else None


register_identification(fit_modal)
