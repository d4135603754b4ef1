"""Data stage: measured FRF batches and where they come from (paper §II.A, Fig. 1).

* :mod:`.frf` — :class:`FRFBatch`, the batch ``frf[plant, output, input, frequency]``;
* :mod:`.formats` — its file layouts (``.npz``, ``.mat``, ``.csv``, ``.uff``);
* :mod:`.store` — :class:`FRFStore`, a lazy folder of drives read chunk by chunk
  (:mod:`.store_chunks`: its on-disk layout);
* :mod:`.measurement` — :class:`Measurement`, the sampled-data settings (hold, delay);
* :mod:`.parallel` — :func:`map_plants`, per-plant work over a batch or store;
* :mod:`.datasets` — synthetic batches with their true modal parameters.
"""

from . import datasets
from .frf import FRFBatch
from .measurement import Measurement, zoh_response
from .parallel import PlantResults, map_plants
from .store import FRFStore, StoreSlice

__all__ = [
    "FRFBatch",
    "FRFStore",
    "Measurement",
    "PlantResults",
    "StoreSlice",
    "datasets",
    "map_plants",
    "zoh_response",
]
