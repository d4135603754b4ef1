"""Lazy, chunked storage of FRF batches larger than memory.

An :class:`FRFStore` describes a batch of plants on disk and loads only the
plants asked for. It reads either of two layouts:

Folder of files
    Any files :meth:`FRFBatch.load <ctrl_uncertain.data.frf.FRFBatch.load>` reads
    (``.npz``, ``.mat``, ``.csv``, ``.uff``/``.unv``), one or a few plants per
    file, in the order of the sorted file names (hidden files, starting with
    ``.``, are skipped). Opening the store reads every file once to learn its
    plant names and grid (for ``.npz`` only the small header arrays are read,
    not the FRFs); all files must share grid, channel names and measurement
    settings.
Chunked store (written by :meth:`FRFStore.write`)
    A folder of ``.npz`` chunk files, each a regular :class:`FRFBatch` file
    (``chunk-000000.npz``, ...), plus a small JSON manifest ``frfstore.json``
    holding the format tag, ``omega`` (rad/s, written with :func:`repr` digits so
    it round-trips exactly), the channel names, the plant names, the measurement
    settings (:class:`~ctrl_uncertain.data.measurement.Measurement` JSON, or null),
    the chunk boundaries and the list of files. Opening reads the manifest and
    cross-checks it against the small header arrays of every chunk (grid, names,
    measurement; not the FRFs); chunk paths must name files inside the folder.

Why ``.npz`` chunks and not zarr
--------------------------------
The unit of work is a chunk of whole plants (every frequency of every channel
of a few dozen drives, a few MB): exactly what one ``.npz`` file holds, and what
a worker process reads in one call without any extra dependency. Zarr would add
byte-range reads of single frequencies or channels, cloud object stores and
compression codecs; none of these is needed by the per-plant pipeline (a plant
is always read whole), while it would add a dependency with a 2→3 format break
in its recent history. Each chunk being a plain ``FRFBatch`` file also means any
chunk can be opened by hand with ``FRFBatch.load``. Should byte-range reads from
object stores become necessary, a zarr layout can be added behind the same
:class:`FRFStore` API (``len``, ``plants``, ``omega``, ``chunks``,
``load_chunk``, ``[p]``).

Writing is atomic at the level of the whole store: chunks and manifest go to a
staging folder beside the destination, which replaces it only when complete
(:func:`ctrl_uncertain.atomic.staged_folder`); only an empty folder or a store is
ever replaced.

Memory use is bounded by the chunk: :meth:`FRFStore.chunks` yields one
:class:`FRFBatch` at a time, and :func:`ctrl_uncertain.data.parallel.map_plants`
(hence :func:`ctrl_uncertain.fit_modal`) sends workers only the file names and
plant ranges of their chunk, which they read themselves.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from os import PathLike
from pathlib import Path

import numpy as np

from ..atomic import atomic_write, staged_folder
from .frf import FRFBatch
from .measurement import Measurement
from .store_chunks import (
    MANIFEST_NAME,
    STORE_TAG,
    check_chunk_size,
    concatenate,
    measurement_from_text,
    npz_header,
    number_list,
    plain_name,
    read_manifest,
    store_files,
    string_tuple,
    write_chunks,
)

__all__ = ["FRFStore", "StoreSlice", "MANIFEST_NAME"]

_READABLE = (".npz", ".mat", ".csv", ".uff", ".unv")


@dataclass(frozen=True)
class _Part:
    """One file on disk: plants ``[start, stop)`` of the store."""

    path: str
    start: int
    stop: int


@dataclass(frozen=True)
class StoreSlice:
    """A picklable reference to consecutive plants of a store (no data).

    Workers receive this instead of the FRFs and read the files themselves.

    Parameters
    ----------
    pieces : tuple of (str, int, int)
        ``(file, first, stop)``: plants ``first:stop`` (indices inside the file)
        of each file, in order.
    plants : tuple of str
        Expected plant names, checked on load (detects files changed on disk).
    start : int
        Store index of the first plant.
    """

    pieces: tuple[tuple[str, int, int], ...]
    plants: tuple[str, ...]
    start: int

    def __len__(self) -> int:
        return len(self.plants)

    def load(self) -> FRFBatch:
        """Read the plants from disk.

        Returns
        -------
        FRFBatch
            The plants, in store order.

        Raises
        ------
        ValueError
            If a file is missing or corrupt, or holds other plants than when the
            store was opened.
        """
        batches = [_read(Path(path))[first:stop] for path, first, stop in self.pieces]
        batch = concatenate(batches)
        if batch.plants != self.plants:
            raise ValueError(
                f"store: files changed on disk; expected plants {list(self.plants[:3])}..., "
                f"found {list(batch.plants[:3])}..."
            )
        return batch


def _read(path: Path) -> FRFBatch:
    """Read one file (the single place where the store touches FRF data)."""
    return FRFBatch.load(path)


def _header(path: Path) -> tuple:
    """``(omega, inputs, outputs, plants, measurement)`` of one file."""
    if path.suffix.lower() == ".npz":
        return npz_header(path)
    batch = _read(path)
    return np.asarray(batch.omega), batch.inputs, batch.outputs, batch.plants, batch.measurement


class FRFStore:
    """A batch of plants on disk, read lazily chunk by chunk.

    Parameters
    ----------
    path : str or path-like
        A folder: either a chunked store written by :meth:`write` (it holds
        ``frfstore.json``) or a folder of FRF files (see the module docstring).

    Raises
    ------
    ValueError
        If the folder does not exist, holds no readable file, the manifest is
        corrupt, or the files disagree in grid or channel names or repeat a plant
        name (the message names the file).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import ctrl_uncertain as cu
    >>> from ctrl_uncertain.data import FRFStore
    >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=5, n_freq=50)
    >>> folder = pathlib.Path(tempfile.mkdtemp()) / "drives"
    >>> store = FRFStore.write(batch, folder, chunk_size=2)
    >>> len(store), store.n_chunks, [len(c) for c in store.chunks()]
    (5, 3, [2, 2, 1])
    >>> store[3].equals(batch[3])
    True
    """

    def __init__(self, path: str | PathLike) -> None:
        folder = Path(path)
        if not folder.is_dir():
            raise ValueError(f"path: no such folder {str(folder)!r}")
        self._path = folder
        manifest = folder / MANIFEST_NAME
        if manifest.is_file():
            self._open_manifest(manifest)
        else:
            self._open_folder(folder)
        self._omega.setflags(write=False)

    # ------------------------------------------------------------------ opening
    def _open_manifest(self, manifest: Path) -> None:
        doc = read_manifest(manifest)
        try:
            self._omega = np.asarray(number_list(doc["omega"], "omega"), dtype=float)
            self._inputs = string_tuple(doc["inputs"], "inputs")
            self._outputs = string_tuple(doc["outputs"], "outputs")
            self._plants = string_tuple(doc["plants"], "plants")
            self._measurement = measurement_from_text(doc.get("measurement"))
            if not isinstance(doc["chunks"], list):
                raise ValueError("chunks is not a list")
            self._parts = tuple(self._part(c) for c in doc["chunks"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{manifest}: incomplete or invalid manifest ({exc})") from exc
        stops = [0] + [part.stop for part in self._parts]
        if [part.start for part in self._parts] != stops[:-1] or stops[-1] != len(self._plants):
            raise ValueError(f"{manifest}: chunk boundaries do not cover the plants")
        self._chunked = True
        self._cross_check(manifest)

    def _part(self, chunk) -> _Part:
        """One chunk entry of the manifest: a plain file name inside the store folder."""
        if not isinstance(chunk, dict):
            raise ValueError(f"chunk entry {chunk!r} is not a table")
        name = chunk["file"]
        if not isinstance(name, str) or not plain_name(name):
            raise ValueError(f"chunk file {name!r} is not a file name inside the store folder")
        path = self._path / name
        if not path.resolve().is_relative_to(self._path.resolve()):
            raise ValueError(f"chunk file {name!r} points outside the store folder")
        start, stop = chunk["start"], chunk["stop"]
        if not all(isinstance(v, int) and not isinstance(v, bool) for v in (start, stop)):
            raise ValueError(f"chunk {name!r}: start and stop must be integers")
        return _Part(str(path), start, stop)

    def _cross_check(self, manifest: Path) -> None:
        """The manifest agrees with every chunk (headers only, no FRF data read)."""
        for part in self._parts:
            w, ins, outs, names, meas = _header(Path(part.path))
            name = Path(part.path).name
            if not np.array_equal(w, self._omega):
                raise ValueError(f"{manifest}: omega differs from that of chunk {name}")
            if (ins, outs) != (self._inputs, self._outputs):
                raise ValueError(
                    f"{manifest}: channels {list(self._outputs)}/{list(self._inputs)} differ "
                    f"from chunk {name}'s {list(outs)}/{list(ins)}"
                )
            if names != self._plants[part.start : part.stop]:
                raise ValueError(
                    f"{manifest}: plants {part.start}:{part.stop} differ from those of chunk "
                    f"{name} ({list(names[:3])}...)"
                )
            if meas != self._measurement:
                raise ValueError(f"{manifest}: measurement differs from that of chunk {name}")

    def _open_folder(self, folder: Path) -> None:
        files = sorted(
            f
            for f in folder.iterdir()
            if f.is_file() and f.suffix.lower() in _READABLE and not f.name.startswith(".")
        )
        if not files:
            raise ValueError(
                f"path: folder {str(folder)!r} holds no {MANIFEST_NAME} and no FRF file "
                f"({', '.join(_READABLE)})"
            )
        parts, plants, seen = [], [], {}
        omega = inputs = outputs = measurement = None
        for f in files:
            w, ins, outs, names, meas = _header(f)
            if omega is None:
                omega, inputs, outputs, measurement = w, ins, outs, meas
            elif not np.array_equal(w, omega):
                raise ValueError(f"{f.name}: frequency grid differs from {files[0].name}")
            elif (ins, outs) != (inputs, outputs):
                raise ValueError(
                    f"{f.name}: channels {outs}/{ins} differ from {files[0].name} "
                    f"({outputs}/{inputs})"
                )
            elif meas != measurement:
                raise ValueError(
                    f"{f.name}: measurement {meas} differs from {files[0].name}'s {measurement}"
                )
            for name in names:
                if name in seen:
                    raise ValueError(f"{f.name}: plant {name!r} already in {seen[name]}")
                seen[name] = f.name
            parts.append(_Part(str(f), len(plants), len(plants) + len(names)))
            plants.extend(names)
        self._omega, self._inputs, self._outputs = omega, inputs, outputs
        self._measurement = measurement
        self._plants, self._parts, self._chunked = tuple(plants), tuple(parts), False

    # ------------------------------------------------------------------ properties
    @property
    def path(self) -> Path:
        """The store's folder."""
        return self._path

    @property
    def omega(self) -> np.ndarray:
        """Frequencies in rad/s, shape (L,), read-only."""
        return self._omega

    @property
    def inputs(self) -> tuple[str, ...]:
        """Input names."""
        return self._inputs

    @property
    def outputs(self) -> tuple[str, ...]:
        """Output names."""
        return self._outputs

    @property
    def plants(self) -> tuple[str, ...]:
        """Plant names, in store order."""
        return self._plants

    @property
    def measurement(self) -> Measurement | None:
        """Sampled-data measurement settings shared by every plant (None: continuous)."""
        return self._measurement

    @property
    def n_plants(self) -> int:
        """Number of plants."""
        return len(self._plants)

    @property
    def n_chunks(self) -> int:
        """Number of stored chunks (files)."""
        return len(self._parts)

    @property
    def chunk_bounds(self) -> tuple[tuple[int, int], ...]:
        """``(start, stop)`` plant range of every stored chunk (file)."""
        return tuple((part.start, part.stop) for part in self._parts)

    @property
    def chunked(self) -> bool:
        """True for a store written by :meth:`write`, False for a folder of files."""
        return self._chunked

    def __len__(self) -> int:
        return len(self._plants)

    def __repr__(self) -> str:
        kind = "chunked store" if self._chunked else "folder of files"
        return (
            f"FRFStore({str(self._path)!r}, {kind}: {self.n_plants} plants in "
            f"{self.n_chunks} files, outputs={list(self._outputs)}, "
            f"inputs={list(self._inputs)}, {self._omega.size} frequencies)"
        )

    # ------------------------------------------------------------------ reading
    def plant_index(self, plant) -> int:
        """Index of a plant given by name or index.

        Parameters
        ----------
        plant : int or str
            Plant index (negative counts from the end) or name.

        Returns
        -------
        int
            The plant's index.

        Raises
        ------
        ValueError
            If the name is unknown or the index out of range.
        """
        n = self.n_plants
        if isinstance(plant, (int, np.integer)) and not isinstance(plant, bool):
            k = int(plant)
            if not -n <= k < n:
                raise ValueError(f"plant: index {k} out of range for {n} plants")
            return k % n
        if isinstance(plant, str):
            if not hasattr(self, "_names"):
                self._names = {name: k for k, name in enumerate(self._plants)}
            if plant not in self._names:
                raise ValueError(f"plant: unknown name {plant!r}")
            return self._names[plant]
        raise ValueError(f"plant: expected a name or an integer index, got {plant!r}")

    def slice(self, start: int, stop: int) -> StoreSlice:
        """A picklable reference to plants ``start:stop``, without reading them.

        Parameters
        ----------
        start : int
            First plant index (0 <= start < stop).
        stop : int
            One past the last plant index (<= ``len(store)``).

        Returns
        -------
        StoreSlice
            Call :meth:`StoreSlice.load` to read the plants.

        Raises
        ------
        ValueError
            If the range is empty or outside the store.
        """
        start, stop = int(start), int(stop)
        if not 0 <= start < stop <= self.n_plants:
            raise ValueError(
                f"start, stop: need 0 <= start < stop <= {self.n_plants}, got {start}, {stop}"
            )
        pieces = tuple(
            (part.path, max(start, part.start) - part.start, min(stop, part.stop) - part.start)
            for part in self._parts
            if part.start < stop and part.stop > start
        )
        return StoreSlice(pieces, self._plants[start:stop], start)

    def load_range(self, start: int, stop: int) -> FRFBatch:
        """Read plants ``start:stop``.

        Parameters
        ----------
        start : int
            First plant index.
        stop : int
            One past the last plant index.

        Returns
        -------
        FRFBatch
            Those plants.
        """
        return self.slice(start, stop).load()

    def load_chunk(self, k: int) -> FRFBatch:
        """Read stored chunk (file) ``k``.

        Parameters
        ----------
        k : int
            Chunk index, ``0 <= k < n_chunks`` (negative counts from the end).

        Returns
        -------
        FRFBatch
            The plants of that chunk.

        Raises
        ------
        ValueError
            If ``k`` is out of range or the file is unreadable.
        """
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
            raise ValueError(f"k: expected an integer chunk index, got {k!r}")
        if not -self.n_chunks <= k < self.n_chunks:
            raise ValueError(f"k: chunk {k} out of range for {self.n_chunks} chunks")
        part = self._parts[int(k)]
        return self.load_range(part.start, part.stop)

    def ranges(self, chunk_size: int | None = None) -> list[tuple[int, int]]:
        """Plant ranges of the chunks :meth:`chunks` yields.

        Parameters
        ----------
        chunk_size : int, optional
            Plants per chunk; ``None`` gives the stored chunks (files).

        Returns
        -------
        list of (int, int)
            ``(start, stop)`` per chunk.

        Raises
        ------
        ValueError
            If ``chunk_size`` is not a positive integer.
        """
        if chunk_size is None:
            return list(self.chunk_bounds)
        size = check_chunk_size(chunk_size)
        return [(s, min(s + size, self.n_plants)) for s in range(0, self.n_plants, size)]

    def chunks(self, chunk_size: int | None = None) -> Iterator[FRFBatch]:
        """Iterate over the plants, one chunk in memory at a time.

        Parameters
        ----------
        chunk_size : int, optional
            Plants per chunk; ``None`` gives the stored chunks (one file each).

        Yields
        ------
        FRFBatch
            Consecutive chunks, in store order.
        """
        for start, stop in self.ranges(chunk_size):
            yield self.load_range(start, stop)

    def __getitem__(self, key) -> FRFBatch:
        """Read plants: an index or name gives a one-plant batch, a slice or list a subset."""
        if isinstance(key, slice):
            idx = list(range(self.n_plants))[key]
        elif isinstance(key, (list, tuple, np.ndarray)):
            idx = [self.plant_index(k) for k in key]
        else:
            idx = [self.plant_index(key)]
        if not idx:
            raise ValueError("plant selection is empty")
        batches, k = [], 0
        while k < len(idx):  # runs of consecutive indices are read in one go
            j = k
            while j + 1 < len(idx) and idx[j + 1] == idx[j] + 1:
                j += 1
            batches.append(self.load_range(idx[k], idx[j] + 1))
            k = j + 1
        return concatenate(batches)

    def to_batch(self) -> FRFBatch:
        """Read every plant into one in-memory batch.

        Returns
        -------
        FRFBatch
            The whole store (only for stores that fit in memory).
        """
        return self.load_range(0, self.n_plants)

    # ------------------------------------------------------------------ writing
    @classmethod
    def write(
        cls,
        batches: FRFBatch | Iterable[FRFBatch],
        path: str | PathLike,
        chunk_size: int | None = None,
        *,
        overwrite: bool = False,
    ) -> FRFStore:
        """Write batches to a chunked store, atomically.

        The batches are consumed one at a time (a generator producing chunks keeps
        memory bounded) and re-cut into chunks of ``chunk_size`` plants.

        Parameters
        ----------
        batches : FRFBatch or iterable of FRFBatch
            The plants, all on the same grid with the same channel names; plant
            names must be unique across all batches.
        path : str or path-like
            Destination folder; it must not exist (or be empty) unless
            ``overwrite=True``. Its parent folder must exist.
        chunk_size : int, optional
            Plants per chunk file; ``None`` writes each given batch as one chunk.
        overwrite : bool, optional
            Replace an existing store at ``path`` (only a store: a folder whose
            manifest lists every file in it; any other folder is refused).

        Returns
        -------
        FRFStore
            The written store, opened.

        Raises
        ------
        ValueError
            If no plant is given, the batches disagree in grid or channels, a plant
            name repeats, ``chunk_size`` is not a positive integer, ``path``
            exists and ``overwrite`` is False, or ``path`` holds something other
            than a store. Nothing is left at ``path`` then.
        """
        dest = Path(path)
        size = None if chunk_size is None else check_chunk_size(chunk_size)
        if not dest.parent.is_dir():
            raise ValueError(f"path: parent folder {str(dest.parent)!r} does not exist")
        if dest.exists() and not dest.is_dir():
            raise ValueError(f"path: {str(dest)!r} exists and is not a folder")
        if dest.exists() and not overwrite and any(dest.iterdir()):
            raise ValueError(f"path: {str(dest)!r} exists; pass overwrite=True to replace it")
        if isinstance(batches, FRFBatch):
            batches = [batches]
        # a folder is replaced only if it is empty or a store (its manifest lists it all)
        with staged_folder(dest, MANIFEST_NAME, STORE_TAG, listed=store_files) as tmp:
            meta = write_chunks(batches, tmp, size)
            with atomic_write(tmp / MANIFEST_NAME, "w") as (handle, _):
                json.dump(meta, handle)
        return cls(dest)
