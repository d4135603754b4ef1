"""ctrl_uncertain: parametric uncertainty identification for batches of plants.

From a batch of measured frequency responses of nominally identical plants to a
low-order state-space model with a small, minimally conservative set of real
uncertain parameters, ready for robust H2 synthesis (python-control companion).
"""

from . import datasets
from .frf import FRFBatch

__version__ = "0.1.0"

__all__ = ["FRFBatch", "datasets"]
