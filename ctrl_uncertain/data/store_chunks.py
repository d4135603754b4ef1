"""The chunked layout of an :class:`~ctrl_uncertain.data.store.FRFStore` on disk.

How a store is laid out in files: the JSON manifest, ``.npz`` chunks of plants, and
reading a chunk's header (grid, names, measurement) without its FRF data. The store
module holds the lazy reader; writes go to a staging folder that replaces the
destination (:func:`ctrl_uncertain.atomic.staged_folder`) only if that is absent,
empty or a store (its manifest lists every file in it).
"""

from __future__ import annotations

import json
import zipfile
import zlib
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ._file_fields import UNIT_KEY, stored_unit, text_of, to_rad_s
from .formats import FORMAT_TAG as _BATCH_TAG
from .formats import check_npz
from .frf import FRFBatch
from .measurement import Measurement

STORE_TAG = "ctrl_uncertain.FRFStore/1"
#: File name of the manifest of a chunked store.
MANIFEST_NAME = "frfstore.json"


_NAME_KEYS = ("inputs", "outputs", "plants")


def concatenate(batches: list[FRFBatch]) -> FRFBatch:
    return batches[0] if len(batches) == 1 else FRFBatch.concat(batches)


def measurement_from_text(text) -> Measurement | None:
    """Measurement settings from their JSON text (None or empty: none)."""
    text = "" if text is None else str(text)
    return Measurement.from_json(text) if text else None


def npz_header(path: Path) -> tuple:
    """Grid (rad/s) and names of an FRFBatch ``.npz`` file without reading its FRFs."""
    try:
        check_npz(path)
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in ("omega", "frf", "inputs", "outputs", "plants") if k not in data]
            if missing:
                raise ValueError(f"not an FRFBatch npz file: missing {missing}")
            tag = text_of(data["format"]) if "format" in data else _BATCH_TAG
            if tag != _BATCH_TAG:
                raise ValueError(f"unexpected format tag {tag!r}")
            names = [tuple(str(v) for v in np.atleast_1d(data[k])) for k in _NAME_KEYS]
            measurement = measurement_from_text(
                data["measurement"] if "measurement" in data else None
            )
            stored = stored_unit({UNIT_KEY: data[UNIT_KEY]} if UNIT_KEY in data else {})
            omega = to_rad_s(data["omega"], stored, None, False)
            return (omega, *names, measurement)
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error) as exc:
        raise ValueError(f"{path.name}: corrupt or unreadable npz file ({exc})") from exc
    except ValueError as exc:
        raise ValueError(f"{path.name}: {exc}") from exc


def read_manifest(path: Path) -> dict:
    """The JSON manifest of a store (ValueError naming the file if corrupt or foreign)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ValueError(f"{path}: corrupt manifest ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("format") != STORE_TAG:
        raise ValueError(f"{path}: not an FRFStore manifest (format tag missing)")
    return doc


def plain_name(name: str) -> bool:
    """``name`` is a bare file name: no folder part, not ``.`` or ``..``."""
    return name not in ("", ".", "..") and Path(name).name == name and "\\" not in name


def string_tuple(value, key: str) -> tuple[str, ...]:
    """A manifest entry that must be a list of strings."""
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{key} is not a list of strings")
    return tuple(value)


def number_list(value, key: str) -> list:
    """A manifest entry that must be a list of numbers."""
    if not isinstance(value, list) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in value
    ):
        raise ValueError(f"{key} is not a list of numbers")
    return value


def store_files(folder: Path) -> set[str] | None:
    """The files a chunked store consists of, from its manifest (None: not a store)."""
    try:
        doc = read_manifest(folder / MANIFEST_NAME)
        files = {MANIFEST_NAME} | {c["file"] for c in doc["chunks"]}
    except (ValueError, KeyError, TypeError):
        return None
    return {f for f in files if isinstance(f, str) and plain_name(f)}


def check_chunk_size(chunk_size) -> int:
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)):
        raise ValueError(f"chunk_size: expected a positive integer, got {chunk_size!r}")
    if chunk_size < 1:
        raise ValueError(f"chunk_size: expected a positive integer, got {chunk_size}")
    return int(chunk_size)


def write_chunks(batches: Iterable[FRFBatch], folder: Path, size: int | None) -> dict:
    """Re-cut ``batches`` into chunk files in ``folder``; return the manifest."""
    ref, plants, seen, chunks = None, [], set(), []
    pending: list[FRFBatch] = []

    def flush(parts: list[FRFBatch]) -> None:
        batch = concatenate(parts)
        name = f"chunk-{len(chunks):06d}.npz"
        batch.save(folder / name)
        start = sum(c["stop"] - c["start"] for c in chunks)
        chunks.append({"file": name, "start": start, "stop": start + batch.n_plants})

    for k, batch in enumerate(batches):
        if not isinstance(batch, FRFBatch):
            raise ValueError(f"batches[{k}]: expected an FRFBatch, got {type(batch).__name__}")
        if ref is None:
            ref = batch
        elif not np.array_equal(batch.omega, ref.omega):
            raise ValueError(f"batches[{k}]: frequency grid differs from batches[0]")
        elif (batch.inputs, batch.outputs) != (ref.inputs, ref.outputs):
            raise ValueError(f"batches[{k}]: channel names differ from batches[0]")
        elif batch.measurement != ref.measurement:
            raise ValueError(f"batches[{k}]: measurement settings differ from batches[0]")
        for name in batch.plants:
            if name in seen:
                raise ValueError(f"batches[{k}]: plant name {name!r} repeated")
            seen.add(name)
        plants.extend(batch.plants)
        if size is None:
            flush([batch])
            continue
        pending.append(batch)
        held = sum(b.n_plants for b in pending)
        while held >= size:
            whole = concatenate(pending)
            flush([whole[:size]])
            pending = [whole[size:]] if held > size else []
            held -= size
    if pending:
        flush(pending)
    if ref is None:
        raise ValueError("batches: no plant given")
    return {
        "format": STORE_TAG,
        "omega": [float(w) for w in ref.omega],
        "inputs": list(ref.inputs),
        "outputs": list(ref.outputs),
        "plants": plants,
        "measurement": None if ref.measurement is None else ref.measurement.to_json(),
        "chunk_size": size if size is not None else max(c["stop"] - c["start"] for c in chunks),
        "chunks": chunks,
        # every file of the store: only a folder holding these alone is replaced
        "files": [c["file"] for c in chunks],
    }
