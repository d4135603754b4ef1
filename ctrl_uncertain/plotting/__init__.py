"""Figures of the paper (Figs. 1-10); every function returns its matplotlib figure.

Computing modules never import this package; it only reads their results.
"""

from .data import plot_batch
from .reduction import plot_pointwise_refinement, plot_reduction
from .uncertainty import (
    plot_characterization_2d,
    plot_cost_curve,
    plot_uncertain_bode,
    plot_uncertain_bode_comparison,
)

__all__ = [
    "plot_batch",
    "plot_characterization_2d",
    "plot_cost_curve",
    "plot_pointwise_refinement",
    "plot_reduction",
    "plot_uncertain_bode",
    "plot_uncertain_bode_comparison",
]
