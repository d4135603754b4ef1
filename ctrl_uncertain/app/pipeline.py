"""The whole method on one batch: data → modes → models → uncertain model.

:func:`run_pipeline` runs every stage of the paper on a validated
:class:`~ctrl_uncertain.app.config.RunConfig` and returns a :class:`PipelineResult`;
it computes only (no figures, no files): :mod:`ctrl_uncertain.report` writes
them. Every check that can fail is done before the long work starts.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np

from .._resources import check_memory
from ..data import datasets
from ..data.frf import FRFBatch
from ..modal.fit import ModalFit, fit_modal
from ..modal.spec import ModeSpec, check_modes, load_modes
from ..modal.suggest import suggest_modes
from ..reduction import RefinementResult, h2_cost, refine_h2, refine_pointwise
from ..reduction.truncation import balanced_truncation, modal_form
from ..uncertainty import UncertainStateSpace
from .executors import executor_from_config

__all__ = ["PipelineResult", "run_pipeline", "load_batch"]


@dataclass
class PipelineResult:
    """Everything a run produced (read by :mod:`ctrl_uncertain.report`).

    Parameters
    ----------
    config : RunConfig
        The configuration that was run.
    batch : FRFBatch
        The data.
    modes : list of ModeSpec
        The mode table used.
    fit : ModalFit
        Modal fit with fusion as configured (every plant for the fusion route, else
        plant 0 only, for the figures).
    fit_separate : ModalFit
        Fit without fusion (every plant for the truncation route, else plant 0 only).
    models : list of control.StateSpace
        The per-plant models the uncertainty is built from.
    pointwise : list of RefinementResult
        Pointwise refinements, one per plant (empty when off).
    truncation : dict
        Plant 0 of the truncation route: ``full``, ``truncated``, ``refined``.
    comparison : list of dict
        Model-order comparison rows (fusion vs truncation) on the first plants.
    uncertain : UncertainStateSpace
        The uncertain model with the configured number of parameters.
    uncertain_all : UncertainStateSpace
        The same with every direction of variation kept.
    timings : dict
        Seconds per stage.
    """

    config: object
    batch: FRFBatch
    modes: list
    fit: ModalFit
    fit_separate: ModalFit
    models: list
    pointwise: list
    truncation: dict
    comparison: list
    uncertain: UncertainStateSpace
    uncertain_all: UncertainStateSpace
    timings: dict = field(default_factory=dict)

    @property
    def identified(self) -> ModalFit:
        """The fit of every plant the route's models come from."""
        return self.fit_separate if self.config.reduction["route"] == "truncation" else self.fit


def load_batch(data: dict) -> FRFBatch:
    """The batch described by a config's ``[data]`` table.

    Parameters
    ----------
    data : dict
        ``{"files": [...], "format": ...}`` or ``{"synthetic": {...}}``.

    Returns
    -------
    FRFBatch
        The data (several files are joined plant-wise).
    """
    if data.get("synthetic") is not None:
        batch, _ = datasets.dual_stage_hdd(**data["synthetic"])
        return batch
    batches = []
    for k, name in enumerate(data["files"]):
        try:
            batch = FRFBatch.load(
                name,
                format=data.get("format"),
                frequency_unit=data.get("frequency_unit"),
                require_unit=True,
            )
        except ValueError as exc:
            raise ValueError(f"data.files[{k}]: {exc}") from exc
        _check_names(batch, f"data.files[{k}] ({Path(name).name})")
        batches.append(batch)
    try:
        return FRFBatch.concat(batches)
    except ValueError as exc:
        raise ValueError(f"data.files: {exc}") from exc


#: characters a name cannot hold, and why: names travel into python-control signals,
#: channel labels "output/input" and matplotlib text (where "$...$" is math)
_NAME_RULES = {
    "channel": {
        ".": "python-control does not allow '.' in signal names",
        "/": "'/' separates output and input in channel labels",
        "$": "'$' starts math in figure labels",
    },
    "plant": {"$": "'$' starts math in figure labels"},
}


def _check_names(batch: FRFBatch, source: str) -> None:
    """Refuse, before any work, names that would break a later stage."""
    kinds = [("input", n, "channel") for n in batch.inputs]
    kinds += [("output", n, "channel") for n in batch.outputs]
    kinds += [("plant", n, "plant") for n in batch.plants]
    for kind, name, rules in kinds:
        for char, why in _NAME_RULES[rules].items():
            if char in name:
                raise ValueError(
                    f"{source}: {kind} name {name!r} contains {char!r} ({why}); rename it"
                )


def _check_before_fit(config, batch: FRFBatch, modes) -> None:
    """Everything about the run that can be known before the first fit."""
    if batch.n_plants < 2:
        raise ValueError(
            f"data: {batch.n_plants} plant; the uncertain model needs at least two plants"
        )
    for m in modes:
        if "$" in m.name:
            raise ValueError(f"modes: mode name {m.name!r} contains '$' (math in figure labels)")
    red = config.reduction
    if red["route"] == "truncation":
        # unfused, every channel of a mode is its own 2-state block; the rigid-body
        # (marginal) states cannot be truncated
        full = sum(2 * len(m.channels) for m in modes)
        rigid = sum(2 * len(m.channels) for m in modes if m.kind == "rigid")
        if red["order"] > full:
            raise ValueError(
                f"config: reduction.order = {red['order']} exceeds the {full} states of the "
                "unfused modal model of this mode table"
            )
        if red["order"] < rigid:
            raise ValueError(
                f"config: reduction.order = {red['order']} is below the {rigid} rigid-body "
                "states, which balanced truncation keeps"
            )
    samples = config.output["samples"]
    # Figs. 9-10: the (samples, ny, nu, L) complex responses and one line of L points
    # (x and y, float) per sample and channel
    nbytes = samples * batch.n_outputs * batch.n_inputs * batch.n_freq * (16.0 + 16.0)
    check_memory(nbytes, f"config: output.samples = {samples}")


def _n_params(config, n_plants: int):
    k = config.uncertainty["n_params"]
    if isinstance(k, int) and k > n_plants - 1:
        raise ValueError(
            f"config: uncertainty.n_params = {k} is larger than possible: {n_plants} plants "
            f"span at most {n_plants - 1} directions of variation"
        )
    return k


def _pointwise_all(models, batch):
    """Pointwise refinement (eqs. 11–21) of every plant; structural zeros stay zero."""
    results = [refine_pointwise(sys, batch[p]) for p, sys in enumerate(models)]
    return [r.sys for r in results], results


def _truncate(full, order, weight, h2_refine):
    truncated = balanced_truncation(full, order)
    refined = refine_h2(full, truncated, weights=weight).sys if h2_refine else truncated
    return truncated, modal_form(refined)


def _pointwise_error(sys, data) -> float:
    """RMS relative error of a model against one plant's data (J^p with 1/|F|, normalised)."""
    resp = control.frequency_response(sys, data.omega).complex
    resp = resp.reshape(data.frf.shape[1:])
    return float(np.sqrt(np.mean(np.abs(resp / data.frf[0] - 1) ** 2)))


def _h2_or_nan(full, reduced) -> float:
    try:
        return float(h2_cost(full, reduced))
    except ValueError:  # marginal (rigid-body) parts differ: the error is infinite
        return float("nan")


def _bar(kwargs: dict, batch) -> dict:
    """``kwargs`` with the progress bar off for a one-plant batch."""
    return {**kwargs, "progress": kwargs["progress"] and batch.n_plants > 1}


def run_pipeline(config, *, progress: bool = True) -> PipelineResult:
    """Run the paper's method end to end on one configuration.

    Stages: load the data; mode table (file or :func:`suggest_modes`); modal fit
    (§II–III.A); route ``fusion`` (fused models, eqs. 7–10) or ``truncation``
    (unfused models → balanced truncation → H2 refinement, §IV) → optional
    pointwise refinement (eqs. 11–21); uncertain model with the configured
    number of parameters and with all of them (§V).

    Parameters
    ----------
    config : RunConfig
        Validated configuration (:func:`ctrl_uncertain.app.config.load_config`).
    progress : bool, optional
        Show progress bars.

    Returns
    -------
    PipelineResult
        Every intermediate result.

    Raises
    ------
    ValueError
        If the data, mode table or settings do not fit together; raised before the
        long work whenever it can be known then.
    """
    timings = {}
    t0 = time.perf_counter()
    batch = load_batch(config.data)
    modes: list[ModeSpec] = (
        load_modes(config.modes["file"]) if config.modes["file"] else suggest_modes(batch)
    )
    check_modes(modes, batch)
    _check_before_fit(config, batch, modes)
    k = _n_params(config, batch.n_plants)
    ident, red = config.identification, config.reduction
    weight = None
    if red["weight_lowpass_hz"] > 0:
        weight = control.tf([1.0], [1.0 / (2 * np.pi * red["weight_lowpass_hz"]), 1.0])
    timings["load"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    truncation_route = red["route"] == "truncation"
    with executor_from_config(config.compute) as executor:
        kwargs = {"polish": ident["polish"], "progress": progress, "executor": executor}
        kwargs["delay"] = ident["delay"]
        # the route's models come from every plant; the other fit only from plant 0 (figures)
        fused_batch = batch[0] if truncation_route else batch
        # a progress bar only for the fit of every plant: the one-plant fit for the
        # figures takes about a second and its "0/1" bar read as a second, stuck run
        fit = fit_modal(fused_batch, modes, fuse=ident["fuse"], **_bar(kwargs, fused_batch))
        separate_batch = batch if truncation_route else batch[0]
        fit_separate = fit_modal(separate_batch, modes, fuse=False, **_bar(kwargs, separate_batch))
    timings["modal fit"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    truncation = {}
    if truncation_route:
        models = []
        for p, full in enumerate(fit_separate.statespaces()):
            truncated, reduced = _truncate(full, red["order"], weight, red["h2_refine"])
            models.append(reduced)
            if p == 0:
                truncation = {"full": full, "truncated": truncated, "refined": reduced}
    else:
        models = fit.statespaces()
        full = fit_separate.models[0].to_statespace()
        order = models[0].nstates
        if order < full.nstates:
            truncated, reduced = _truncate(full, order, weight, red["h2_refine"])
            truncation = {"full": full, "truncated": truncated, "refined": reduced}
    pointwise: list[RefinementResult] = []
    if red["pointwise"]:
        models, pointwise = _pointwise_all(models, batch)
    # channel names travel with the models into the uncertain model and its figures
    models = [
        control.ss(m.A, m.B, m.C, m.D, inputs=list(batch.inputs), outputs=list(batch.outputs))
        for m in models
    ]
    timings["reduction"] = time.perf_counter() - t0

    comparison = _comparison(batch, fit, fit_separate, truncation, models)

    t0 = time.perf_counter()
    uncertain_all = UncertainStateSpace.from_models(models, n_params=None)
    if k == "all":
        uncertain = uncertain_all
    else:
        if k == "auto":
            curve = uncertain_all.characterization.reduction.cost_curve
            target = config.uncertainty["auto_fraction"] * curve[0]
            k = int(np.argmax(curve <= target))
        k = min(k, uncertain_all.n_params)
        uncertain = UncertainStateSpace.from_models(models, n_params=k)
    timings["uncertainty"] = time.perf_counter() - t0
    return PipelineResult(
        config,
        batch,
        list(modes),
        fit,
        fit_separate,
        models,
        pointwise,
        truncation,
        comparison,
        uncertain,
        uncertain_all,
        timings,
    )


def _comparison(batch, fit, fit_separate, truncation, models) -> list[dict]:
    """Fusion vs truncation on plant 0: states, H2 error to the full model, fit error."""
    data = batch[0]
    full = fit_separate.models[0].to_statespace()
    rows = [
        {
            "model": "circle fits, no fusion (full)",
            "states": full.nstates,
            "h2_error": 0.0,
            "fit_error": _pointwise_error(full, data),
        },
    ]
    fused = fit.models[0].to_statespace()
    if fused.nstates < full.nstates:
        rows.append(
            {
                "model": "data fusion (§III)",
                "states": fused.nstates,
                "h2_error": _h2_or_nan(full, fused),
                "fit_error": _pointwise_error(fused, data),
            }
        )
    if truncation:
        for label, key in (
            ("balanced truncation (§IV)", "truncated"),
            ("truncation + H2 refinement", "refined"),
        ):
            sys = truncation[key]
            rows.append(
                {
                    "model": label,
                    "states": sys.nstates,
                    "h2_error": _h2_or_nan(full, sys),
                    "fit_error": _pointwise_error(sys, data),
                }
            )
    rows.append(
        {
            "model": "final model (used for uncertainty)",
            "states": models[0].nstates,
            "h2_error": _h2_or_nan(full, models[0]),
            "fit_error": _pointwise_error(models[0], data),
        }
    )
    return rows
