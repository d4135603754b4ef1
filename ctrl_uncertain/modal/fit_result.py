"""The result of a batch identification: every plant's modal model (paper §III.A).

:class:`ModalFit` holds the models that :func:`~ctrl_uncertain.modal.fit.fit_modal`
identified, their parameter table (the input of the uncertainty characterisation,
eq. 33) and the export of state-space models with the nuisance terms matched to one
structure over the batch (:mod:`ctrl_uncertain.modal.common`, issue 15).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..zoh_delay import delay_fraction
from .common import fitted_data, match_nuisance
from .model import ModalModel
from .spec import ModeSpec

__all__ = ["ModalFit"]


@dataclass(frozen=True)
class ModalFit:
    """Modal models of every plant of a batch.

    Parameters
    ----------
    models : tuple of ModalModel
        One per successfully identified plant, in batch order, all with the same
        modes in the same order.
    modes : tuple of ModeSpec
        The mode table used.
    fuse : bool
        Whether shared modes were fused.
    polish : bool
        Whether the joint polish was applied.
    nominal : tuple of dict
        Per model, channel → :class:`~ctrl_uncertain.modal.nominal.NominalFit`.
    plant_indices : tuple of int, optional
        Batch index of the plant of each model; default ``0, 1, ...`` (every
        plant). Differs from that only when plants failed with
        ``errors="collect"``.
    errors : dict of int to str, optional
        Failed plant index → ``"ExceptionType: message"`` (see
        :func:`fit_modal`); empty when every plant was identified.
    hold_time : float, optional
        Hold time of sampled data (``Measurement.hold_time``), ``None`` for
        continuous-time data: the models' nuisance terms then stand for ZOH images.
    known_delay : float, optional
        The delay of the held input taken as known in the fit (s; the measurement's
        or the number given as ``delay``): its fraction of a hold period sits inside
        the ZOH images (eq. ZD of :mod:`ctrl_uncertain.modal_sum`).

    Notes
    -----
    Uncertainty characterisation needs only the parameter table, not the FRFs
    (nor the nominal fits): ``names, V = fit.parameters()`` then
    ``cu.characterize(V)``. For thousands of plants, fit with
    ``diagnostics=False`` to keep the models small.
    """

    models: tuple[ModalModel, ...]
    modes: tuple[ModeSpec, ...]
    fuse: bool
    polish: bool
    nominal: tuple[dict, ...] = field(default=(), repr=False)
    plant_indices: tuple[int, ...] = ()
    errors: dict[int, str] = field(default_factory=dict)
    hold_time: float | None = None
    known_delay: float = 0.0

    def __post_init__(self) -> None:
        if not self.plant_indices:
            object.__setattr__(self, "plant_indices", tuple(range(len(self.models))))
        elif len(self.plant_indices) != len(self.models):
            raise ValueError(
                f"plant_indices: {len(self.plant_indices)} indices for {len(self.models)} models"
            )

    @property
    def delay_fraction(self) -> float:
        """Fraction ε (s) of the known delay within a hold period (0 for continuous data)."""
        return delay_fraction(self.hold_time, self.known_delay)

    def parameters(self) -> tuple[list[str], np.ndarray]:
        """Parameter names and the (plants × parameters) table.

        Returns
        -------
        names : list of str
            See :meth:`ModalModel.parameters`.
        table : ndarray, shape (n_models, n_parameters)
            One row per model (plant ``plant_indices[k]`` for row k). This is all
            :func:`~ctrl_uncertain.uncertainty.characterize` needs.

        Raises
        ------
        ValueError
            If there is no model, or the plants' parameter lists differ (a mode
            absent on some plant).
        """
        if not self.models:
            raise ValueError("models: no plant was identified (see ModalFit.errors)")
        names, rows = None, []
        for model in self.models:
            n, v = model.parameters()
            if names is None:
                names = n
            elif n != names:
                raise ValueError(f"models: plant {model.name!r} has different parameters")
            rows.append(v)
        return names, np.array(rows)

    def statespaces(self, nuisance: bool | str | None = None, data=None) -> list:
        """Canonical modal realization of every plant (eq. 6), one common structure.

        Parameters
        ----------
        nuisance : {None, False, True, "spread", "certain"}, optional
            Export the nuisance terms (the unlisted, out-of-band and, on sampled data,
            aliased modes the joint polish found beside the listed ones) as states.
            They are matched across the plants by channel and pole
            (:func:`~ctrl_uncertain.modal.common.match_nuisance`: mutual nearest
            neighbours; a group found in at most half the plants is dropped with a
            warning, one found in a majority is filled with its batch median where
            absent), so every plant has the same structure. ``True`` or
            ``"spread"``: each plant keeps its own terms (their batch spread becomes
            uncertainty in ``UncertainStateSpace.from_models``); ``"certain"``:
            every plant gets the batch median of each term; ``False``: the listed
            modes only (the paper's model, with the in-band ``feedthrough``).
            ``None`` (default): ``"spread"`` for sampled data — there the listed
            modes alone miss the aliased resonances and designs on them are
            unstable on the true plants — and ``False`` for continuous-time data,
            where the terms lie above or at the edge of the band (the paper's
            10-state model; ask for ``"spread"`` to reproduce the data to the noise
            over the whole band, see :func:`~ctrl_uncertain.uncertainty.unmodelled_bound`).
        data : FRFBatch, optional
            The batch this fit came from: then every matched term the data show above
            the noise is kept and each plant's nuisance numerators and constant are
            re-fitted to its own data at the common poles (linear least squares), so
            that every exported model reproduces its data (recommended).

        Returns
        -------
        list of ModalStateSpace
            One per model.

        Raises
        ------
        ValueError
            If ``nuisance`` is not one of the options.
        """
        if nuisance is None:
            nuisance = "spread" if self.hold_time is not None else False
        if nuisance is True:
            nuisance = "spread"
        if nuisance is False:
            return [m.to_statespace() for m in self.models]
        if nuisance not in ("spread", "certain"):
            raise ValueError(
                f"nuisance: expected None, False, True, 'spread' or 'certain', got {nuisance!r}"
            )
        models = self.common_models(nuisance, data)
        return [m.to_statespace(nuisance=True) for m in models]

    def common_models(self, nuisance: str = "spread", data=None) -> list[ModalModel]:
        """The models with their nuisance terms matched to one structure (see :meth:`statespaces`).

        Parameters
        ----------
        nuisance : {"spread", "certain"}, optional
            Each plant's own matched terms, or the batch median of each.
        data : FRFBatch, optional
            The batch this fit came from (see :meth:`statespaces`).

        Returns
        -------
        list of ModalModel
            One per model, all with the same nuisance terms (channel, order).

        Raises
        ------
        ValueError
            If ``nuisance`` is not one of the options or there is no model.
        """
        if nuisance not in ("spread", "certain"):
            raise ValueError(f"nuisance: expected 'spread' or 'certain', got {nuisance!r}")
        if not self.models:
            raise ValueError("models: no plant was identified (see ModalFit.errors)")
        pair = None if data is None else fitted_data(self, data)
        models, _ = match_nuisance(
            self.models, self.hold_time, spread=nuisance == "spread", data=pair,
            fraction=self.delay_fraction,
        )  # fmt: skip
        return models
