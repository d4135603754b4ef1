"""Uncertainty characterisation and the affine uncertain state-space model (paper §V).

Re-exports the public names of :mod:`.characterize` (scalar and vectorial
characterisation, the §V.C methodology: eqs. 32–38, 44–46), :mod:`.reduction`
(SVD dimensionality reduction, eqs. 39–43), :mod:`.uss` (``UncertainStateSpace``),
:mod:`.lft` (exact LFT), :mod:`.sampling` (batched frequency responses of
sampled realisations), :mod:`.discretize` (exact and affine ZOH discretisation
with a computation delay, issue 9) and :mod:`.discretize_error` (the affine model's
error) and :mod:`.unmodelled` (the measured residual of the design models, its batch
bound, the small-gain margin against it and an effort weight from it); :mod:`.io` is
used through ``UncertainStateSpace.save``, ``load`` and ``to_mat``.

Note: the functions ``characterize`` and ``lft`` share their names with the
submodules ``characterize.py`` and ``lft.py``; after this package is imported the
attributes are the functions, so reach the modules with
``importlib.import_module("ctrl_uncertain.uncertainty.lft")`` (``from
ctrl_uncertain.uncertainty.lft import ...`` works as usual). The other submodules
(``reduction``, ``sampling``, ``uss``, ``io``) are not shadowed.
"""

from .characterize import (
    Characterization,
    ScalarCharacterization,
    VectorialCharacterization,
    characterize,
    scalar_characterization,
    vectorial_characterization,
)
from .discretize import c2d_delay, c2d_exact, c2d_uncertain
from .discretize_error import DiscretizationError, discretization_error
from .lft import factor_basis, lft, uss_to_lft
from .reduction import DimensionReduction, reduce_dimension
from .sampling import batch_frequency_response
from .unmodelled import UnmodelledBound, unmodelled_bound, with_effort_weight
from .uss import UncertainStateSpace

__all__ = [
    "Characterization",
    "DimensionReduction",
    "DiscretizationError",
    "ScalarCharacterization",
    "UncertainStateSpace",
    "UnmodelledBound",
    "VectorialCharacterization",
    "batch_frequency_response",
    "c2d_delay",
    "c2d_exact",
    "c2d_uncertain",
    "characterize",
    "discretization_error",
    "factor_basis",
    "lft",
    "reduce_dimension",
    "scalar_characterization",
    "unmodelled_bound",
    "uss_to_lft",
    "vectorial_characterization",
    "with_effort_weight",
]
