"""The Universal File Format (type 58) layout of an FRF batch (see :mod:`.formats`).

One binary double-precision record per plant/output/input, abscissa in Hz;
``id1`` = ``ctrl_uncertain FRFBatch``, ``id2``..``id4`` = plant, output and input
names, ``id5`` = ``records=N`` (the record count, so a truncated file is refused),
``load_case_id`` = plant number, ``rsp_node`` / ``ref_node`` = output / input number
(1-based). Needs :mod:`pyuff`. Type 58 has no natural field for the measurement
settings: :func:`save_uff` drops them with a warning.

A file is refused, never loaded in part, when it is truncated (fewer records than
its ``id5`` count, or a plant lacking a channel), when a record repeats a
plant/output/input, or when a record's length disagrees with its point count.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..atomic import atomic_path
from ._file_fields import batch_fields

if TYPE_CHECKING:
    from .frf import FRFBatch

__all__ = ["load_uff", "save_uff"]

_ID = "ctrl_uncertain FRFBatch"
_COUNT = "records="


def _pyuff():
    try:
        import pyuff
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ValueError(
            "UFF files need the optional package pyuff: pip install 'ctrl_uncertain[uff]'"
        ) from exc
    return pyuff


def save_uff(batch: FRFBatch, path: Path) -> None:
    """Write ``batch`` as UFF type-58 records (abscissa in Hz).

    Parameters
    ----------
    batch : FRFBatch
        Data to write (its measurement settings are dropped, with a warning).
    path : pathlib.Path
        Destination file.
    """
    pyuff = _pyuff()
    if batch.measurement is not None:
        warnings.warn(
            f"batch: UFF type 58 has no field for the measurement settings; "
            f"{batch.measurement} is not written (save as .npz, .mat or .csv to keep it)",
            stacklevel=4,
        )
    count = batch.n_plants * batch.n_outputs * batch.n_inputs
    records = []
    for p, plant in enumerate(batch.plants):
        for i, out in enumerate(batch.outputs):
            for j, inp in enumerate(batch.inputs):
                records.append(
                    pyuff.prepare_58(
                        binary=1,
                        id1=_ID,
                        id2=plant,
                        id3=out,
                        id4=inp,
                        id5=f"{_COUNT}{count}",
                        func_type=4,
                        load_case_id=p + 1,
                        rsp_node=i + 1,
                        rsp_dir=1,
                        ref_node=j + 1,
                        ref_dir=1,
                        data=np.asarray(batch.frf[p, i, j], dtype=complex),
                        x=np.asarray(batch.freq_hz),
                        abscissa_spec_data_type=18,
                        abscissa_axis_units_lab="Hz",
                        ordinate_spec_data_type=1,
                        orddenom_spec_data_type=1,
                        z_axis_spec_data_type=0,
                    )
                )
    with atomic_path(path, ".uff") as tmp:
        os.unlink(tmp)  # pyuff refuses to overwrite; it writes the temp name itself
        uff = pyuff.UFF(str(tmp))
        # pyuff >= 2.6 names it write_datasets (write_sets is deprecated there)
        getattr(uff, "write_datasets", uff.write_sets)(records, mode="add")


def _names(sets: list[dict], ours: bool) -> list[tuple[str, str, str]]:
    if ours:
        return [(s["id2"].strip(), s["id3"].strip(), s["id4"].strip()) for s in sets]
    # foreign file: name channels by node/direction, one plant per load case
    return [
        (
            f"case{int(s['load_case_id'])}",
            f"{int(s['rsp_node'])}{int(s['rsp_dir']):+d}",
            f"{int(s['ref_node'])}{int(s['ref_dir']):+d}",
        )
        for s in sets
    ]


def _check_complete(sets: list[dict], names, ours: bool) -> None:
    seen = {}
    for k, name in enumerate(names):
        if name in seen:
            raise ValueError(
                f"UFF records {seen[name] + 1} and {k + 1} are both plant/output/input "
                f"{'/'.join(name)}; refusing to guess which one holds the data"
            )
        seen[name] = k
    if ours:
        declared = {str(s.get("id5", "")).strip() for s in sets}
        counts = {d[len(_COUNT) :] for d in declared if d.startswith(_COUNT)}
        if len(counts) == 1 and counts != {str(len(sets))}:
            raise ValueError(
                f"UFF file is incomplete (truncated?): {len(sets)} of {counts.pop()} records"
            )
    for k, s in enumerate(sets):
        n_x, n_data = np.size(s["x"]), np.size(s["data"])
        declared = int(s.get("num_pts", n_data))
        if not n_x == n_data == declared:
            raise ValueError(
                f"UFF record {k + 1} ({'/'.join(names[k])}) is truncated or corrupt: "
                f"{n_data} values, {n_x} frequencies, {declared} declared"
            )


def load_uff(path: Path) -> tuple[dict, str]:
    """Read UFF type-58 records into the fields of a batch.

    Parameters
    ----------
    path : pathlib.Path
        Source file.

    Returns
    -------
    fields : dict
        Keyword arguments of ``FRFBatch``, ``omega`` in Hz.
    unit : str
        ``"Hz"`` (type 58 abscissae are in Hz).

    Raises
    ------
    ValueError
        If the file is unreadable, holds no type-58 record, is incomplete, repeats a
        record, or its records use different frequency grids.
    """
    pyuff = _pyuff()
    try:
        uff = pyuff.UFF(str(path))
        sets = getattr(uff, "read_datasets", uff.read_sets)()
    except Exception as exc:  # noqa: BLE001 - pyuff raises bare Exception on bad files
        raise ValueError(f"corrupt or unreadable UFF file ({exc})") from exc
    if isinstance(sets, dict):
        sets = [sets]
    sets = [s for s in sets if int(s.get("type", 0)) == 58]
    if not sets:
        raise ValueError("UFF file holds no type-58 function records")
    ours = all(str(s.get("id1", "")).strip() == _ID for s in sets)
    names = _names(sets, ours)
    _check_complete(sets, names, ours)
    plants = list(dict.fromkeys(n[0] for n in names))
    outputs = list(dict.fromkeys(n[1] for n in names))
    inputs = list(dict.fromkeys(n[2] for n in names))
    freq = np.asarray(sets[0]["x"], dtype=float)
    frf = np.full((len(plants), len(outputs), len(inputs), freq.size), np.nan, complex)
    for s, (plant, out, inp) in zip(sets, names, strict=True):
        if not np.array_equal(np.asarray(s["x"], dtype=float), freq):
            raise ValueError(f"UFF record {plant}/{out}/{inp} uses a different frequency grid")
        frf[plants.index(plant), outputs.index(out), inputs.index(inp)] = s["data"]
    missing = np.argwhere(np.isnan(frf.real).all(axis=-1))
    if missing.size:
        p, i, j = missing[0]
        raise ValueError(
            f"UFF file lacks the record of plant {plants[p]!r}, output {outputs[i]!r}, "
            f"input {inputs[j]!r} (incomplete or truncated file)"
        )
    fields = batch_fields(freq, frf, inputs=inputs, outputs=outputs, plants=plants)
    return fields, "Hz"
