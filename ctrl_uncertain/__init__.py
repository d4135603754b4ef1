"""ctrl_uncertain: parametric uncertainty identification for batches of plants.

From a batch of measured frequency responses of nominally identical plants to a
low-order state-space model with a small, minimally conservative set of real
uncertain parameters, ready for robust H2 synthesis (python-control companion).
Equation numbers in docstrings refer to the reference paper (see README).
"""

from . import datasets, robust
from .frf import FRFBatch
from .h2 import h2_norm
from .measurement import Measurement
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
from .nominal import NominalFit, fit_nominal
from .parallel import executor_from_config, map_plants
from .reduce import balanced_truncation, hankel_singular_values, modal_form
from .refine import RefinementResult, h2_cost, refine_h2, refine_pointwise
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
from .store import FRFStore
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
