"""ctrl_uncertain: parametric uncertainty identification for batches of plants.

From a batch of measured frequency responses of nominally identical plants to a
low-order state-space model with a small, minimally conservative set of real
uncertain parameters, ready for robust H2 synthesis (python-control companion).
Equation numbers in docstrings refer to the reference paper (see README).

The stage packages, in the order data flow through them:

* :mod:`ctrl_uncertain.data` — FRF batches, file formats, lazy store, measurement
  settings, synthetic datasets (§II.A);
* :mod:`ctrl_uncertain.modal` — mode tables, nominal curve, circle fits, fusion,
  polish, modal models (eqs. 1-10);
* :mod:`ctrl_uncertain.reduction` — pointwise and H2 refinement, balanced truncation,
  H2 norms (eqs. 11-31);
* :mod:`ctrl_uncertain.uncertainty` — characterisation, dimension reduction and the
  uncertain model (eqs. 32-46);
* :mod:`ctrl_uncertain.robust` — robust H2 analysis and synthesis (beyond the paper);

with :mod:`ctrl_uncertain.linalg` (scaling, balancing, gramian solves) and
:mod:`ctrl_uncertain.atomic` (atomic writes) below them, and
:mod:`ctrl_uncertain.plotting`, :mod:`ctrl_uncertain.report` and
:mod:`ctrl_uncertain.app` (pipeline, configuration, command line) above them.
"""

import sys

from . import _moved, robust
from .app.executors import executor_from_config
from .data import FRFBatch, FRFStore, Measurement, datasets, map_plants
from .modal import (
    ModalFit,
    ModalModel,
    ModalStateSpace,
    Mode,
    ModeSpec,
    check_modes,
    fit_modal,
    load_modes,
    modes_table,
    save_modes,
    suggest_modes,
)
from .modal.nominal import NominalFit, fit_nominal
from .reduction import (
    RefinementResult,
    balanced_truncation,
    h2_cost,
    h2_norm,
    hankel_singular_values,
    modal_form,
    refine_h2,
    refine_pointwise,
)
from .robust import (
    GuaranteedBound,
    RobustH2Analysis,
    RobustH2Result,
    SampledH2Analysis,
    SampledProblem,
    TrackFollowingWeights,
    guaranteed_h2_bound,
    nominal_h2syn,
    robust_h2_analysis,
    robust_h2syn,
    sampled_h2_analysis,
    sampled_problem,
    track_following_problem,
)
from .uncertainty import (
    Characterization,
    DimensionReduction,
    DiscretizationError,
    ScalarCharacterization,
    UncertainStateSpace,
    VectorialCharacterization,
    c2d_delay,
    c2d_exact,
    c2d_uncertain,
    characterize,
    discretization_error,
    lft,
    reduce_dimension,
    scalar_characterization,
    vectorial_characterization,
)

# the public ``ctrl_uncertain.datasets`` module path (DESIGN.md) is the data stage's
sys.modules[__name__ + ".datasets"] = datasets
_moved.install()


def __getattr__(name: str):
    # ``ctrl_uncertain.refine`` etc. as attributes: the deprecated aliases of _moved
    if f"{__name__}.{name}" in _moved.MOVED:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__version__ = "0.1.0"

__all__ = [
    "Characterization",
    "DimensionReduction",
    "DiscretizationError",
    "FRFBatch",
    "FRFStore",
    "GuaranteedBound",
    "ModalFit",
    "ModalModel",
    "ModalStateSpace",
    "Mode",
    "Measurement",
    "ModeSpec",
    "NominalFit",
    "RefinementResult",
    "RobustH2Analysis",
    "RobustH2Result",
    "SampledH2Analysis",
    "SampledProblem",
    "ScalarCharacterization",
    "TrackFollowingWeights",
    "UncertainStateSpace",
    "VectorialCharacterization",
    "balanced_truncation",
    "c2d_delay",
    "c2d_exact",
    "c2d_uncertain",
    "characterize",
    "check_modes",
    "datasets",
    "discretization_error",
    "fit_modal",
    "executor_from_config",
    "fit_nominal",
    "guaranteed_h2_bound",
    "h2_cost",
    "h2_norm",
    "hankel_singular_values",
    "lft",
    "load_modes",
    "map_plants",
    "modal_form",
    "modes_table",
    "nominal_h2syn",
    "reduce_dimension",
    "refine_h2",
    "refine_pointwise",
    "robust",
    "robust_h2_analysis",
    "robust_h2syn",
    "sampled_h2_analysis",
    "sampled_problem",
    "save_modes",
    "scalar_characterization",
    "suggest_modes",
    "track_following_problem",
    "vectorial_characterization",
]
