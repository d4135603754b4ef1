"""Figures of the paper (Figs. 1-10); every function returns its matplotlib figure.

Computing modules never import this package; it only reads their results.
"""

from .bode import uncertain_bode_plot
from .data import plot_batch
from .modal import plot_circle_fit, plot_modal_fit, plot_sweep_rates
from .reduction import plot_pointwise_refinement, plot_reduction
from .uncertainty import (
    min_area_parallelogram,
    plot_characterization_2d,
    plot_cost_curve,
    plot_uncertain_bode,
    plot_uncertain_bode_comparison,
)

__all__ = [
    "min_area_parallelogram",
    "plot_batch",
    "plot_characterization_2d",
    "plot_circle_fit",
    "plot_cost_curve",
    "plot_modal_fit",
    "plot_pointwise_refinement",
    "plot_reduction",
    "plot_sweep_rates",
    "plot_uncertain_bode",
    "plot_uncertain_bode_comparison",
    "uncertain_bode_plot",
]
