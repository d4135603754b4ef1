"""Reduction stage: refine and reduce modal models (paper §§III.B, IV).

* :mod:`.pointwise` — B, C by weighted least squares against FRF data (eqs. 11-21);
* :mod:`.truncation` — balanced truncation via slycot and the canonical modal form,
  continuous and discrete (§IV);
* :mod:`.h2_refinement` — B̂, Ĉ by closed-form gramian steps against a full model
  (eqs. 22-31);
* :mod:`.h2` — H2 norms and gramians at HDD scale (eqs. 28-29), continuous and discrete;
* :mod:`.refinement` — the result type both refinements return.
"""

from .h2 import controllability_gramian, h2_norm, observability_gramian
from .h2_refinement import h2_cost, refine_h2
from .pointwise import refine_pointwise
from .refinement import RefinementResult
from .truncation import balanced_truncation, hankel_singular_values, modal_form

__all__ = [
    "RefinementResult",
    "balanced_truncation",
    "controllability_gramian",
    "h2_cost",
    "h2_norm",
    "hankel_singular_values",
    "modal_form",
    "observability_gramian",
    "refine_h2",
    "refine_pointwise",
]
