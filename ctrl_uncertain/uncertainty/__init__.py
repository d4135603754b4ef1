"""Uncertainty characterisation and the affine uncertain state-space model (paper §V).

Re-exports the public names of :mod:`.characterize` (eqs. 32–46),
:mod:`.uss` (``UncertainStateSpace``) and :mod:`.lft` (exact LFT, batched
frequency responses); :mod:`.io` is used through ``UncertainStateSpace.save``,
``load`` and ``to_mat``.

Note: the functions ``characterize`` and ``lft`` share their names with the
submodules ``characterize.py`` and ``lft.py``; after this package is imported the
attributes are the functions, so reach the modules with
``importlib.import_module("ctrl_uncertain.uncertainty.lft")`` (``from
ctrl_uncertain.uncertainty.lft import ...`` works as usual).
"""

from .characterize import (
    Characterization,
    DimensionReduction,
    ScalarCharacterization,
    VectorialCharacterization,
    characterize,
    reduce_dimension,
    scalar_characterization,
    vectorial_characterization,
)
from .lft import batch_frequency_response, factor_basis, lft, uss_to_lft
from .uss import UncertainStateSpace

__all__ = [
    "Characterization",
    "DimensionReduction",
    "ScalarCharacterization",
    "UncertainStateSpace",
    "VectorialCharacterization",
    "batch_frequency_response",
    "characterize",
    "factor_basis",
    "lft",
    "reduce_dimension",
    "scalar_characterization",
    "uss_to_lft",
    "vectorial_characterization",
]
