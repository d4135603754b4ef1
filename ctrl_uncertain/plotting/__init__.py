"""Figures of the paper (Figs. 1-10); every function returns its matplotlib figure.

Computing modules never import this package; it only reads their results.
"""

from .data import plot_batch

__all__ = ["plot_batch"]
