"""File formats of :class:`~ctrl_uncertain.data.frf.FRFBatch`.

Every writer goes to a temporary file in the destination folder and renames it
into place (:func:`os.replace`), so a crash never leaves half a file.

Layouts
-------
``.npz`` (NumPy)
    Keys ``omega`` (L,) rad/s, ``frf`` (P, ny, nu, L) complex, ``inputs``,
    ``outputs``, ``plants`` (string arrays) and ``format`` =
    ``"ctrl_uncertain.FRFBatch/1"``. Read without pickle. Optional key
    ``measurement``: the batch's :class:`~ctrl_uncertain.data.measurement.Measurement`
    as a JSON string (absent when the batch has none; older files load as before).
``.mat`` (MATLAB, via :mod:`scipy.io`)
    The same names; strings are cell arrays of char, ``measurement`` a char
    array of JSON.
``.csv``
    An optional first line ``# measurement: {JSON}`` (written only when the
    batch has a measurement), one header line, then one row per frequency. The first column is the
    frequency with its unit in the header, ``omega [rad/s]`` or ``frequency [Hz]``;
    then two columns per plant/output/input, named ``PLANT|OUTPUT|INPUT|re`` and
    ``PLANT|OUTPUT|INPUT|im``. Numbers are written with 17 significant digits
    (exact round trip in rad/s). Names must not contain ``|`` or ``,``.
``.uff`` / ``.unv`` (Universal File Format type 58, needs :mod:`pyuff`)
    One binary double-precision record per plant/output/input, abscissa in Hz;
    ``id1`` = ``ctrl_uncertain FRFBatch``, ``id2``..``id4`` = plant, output and
    input names, ``load_case_id`` = plant number, ``rsp_node`` / ``ref_node`` =
    output / input number (1-based). Frequencies come back as ``2*pi*f``, which
    can differ from the saved rad/s values in the last bit. Type 58 has no
    natural field for the measurement settings: :func:`save` drops them with a
    warning, and a UFF file always loads with ``measurement=None``.
"""

from __future__ import annotations

import csv
import io
import os
import warnings
import zipfile
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..atomic import atomic_path, atomic_write
from .measurement import Measurement

if TYPE_CHECKING:
    from .frf import FRFBatch

__all__ = ["FORMAT_TAG", "read", "write"]

FORMAT_TAG = "ctrl_uncertain.FRFBatch/1"
_SUFFIXES = {".npz": "npz", ".mat": "mat", ".csv": "csv", ".uff": "uff", ".unv": "uff"}
_REQUIRED = ("omega", "frf", "inputs", "outputs", "plants")
_CSV_MEASUREMENT = "# measurement:"


def _format_of(path: Path, format: str | None) -> str:  # noqa: A002
    if format is not None:
        if format not in set(_SUFFIXES.values()):
            raise ValueError(f"format: unknown format {format!r}; use npz, mat, csv or uff")
        return format
    try:
        return _SUFFIXES[path.suffix.lower()]
    except KeyError:
        raise ValueError(
            f"path: cannot tell the format of {str(path)!r} from its suffix; "
            "use .npz, .mat, .csv, .uff or pass format="
        ) from None


def write(batch: FRFBatch, path: str | PathLike, *, format: str | None = None) -> None:  # noqa: A002
    """Write ``batch`` to ``path`` (see the module docstring for layouts).

    :meth:`FRFBatch.save <ctrl_uncertain.data.frf.FRFBatch.save>` calls this.

    Parameters
    ----------
    batch : FRFBatch
        Data to write.
    path : str or path-like
        Destination file.
    format : {"npz", "mat", "csv", "uff"}, optional
        Force a format instead of using the suffix.
    """
    path = Path(path)
    fmt = _format_of(path, format)
    writer = {"npz": _save_npz, "mat": _save_mat, "csv": _save_csv, "uff": _save_uff}[fmt]
    writer(batch, path)


def read(path: str | PathLike, *, format: str | None = None) -> dict:  # noqa: A002
    """Read the fields of a batch from ``path``.

    :meth:`FRFBatch.load <ctrl_uncertain.data.frf.FRFBatch.load>` builds the batch
    from them (and validates it).

    Parameters
    ----------
    path : str or path-like
        Source file.
    format : {"npz", "mat", "csv", "uff"}, optional
        Force a format instead of using the suffix.

    Returns
    -------
    dict
        Keyword arguments of :class:`~ctrl_uncertain.data.frf.FRFBatch`: ``omega``,
        ``frf``, ``inputs``, ``outputs``, ``plants``, ``measurement``.

    Raises
    ------
    ValueError
        If the file does not exist, is corrupt or lacks a required field.
    """
    path = Path(path)
    fmt = _format_of(path, format)
    if not path.is_file():
        raise ValueError(f"path: no such file {str(path)!r}")
    reader = {"npz": _load_npz, "mat": _load_mat, "csv": _load_csv, "uff": _load_uff}[fmt]
    try:
        return reader(path)
    except ValueError as exc:
        raise ValueError(f"{path.name}: {exc}") from exc


# ---------------------------------------------------------------------------- npz
def _payload(batch: FRFBatch) -> dict:
    payload = {
        "omega": np.asarray(batch.omega),
        "frf": np.asarray(batch.frf),
        "inputs": np.array(batch.inputs, dtype=str),
        "outputs": np.array(batch.outputs, dtype=str),
        "plants": np.array(batch.plants, dtype=str),
    }
    if batch.measurement is not None:
        payload["measurement"] = np.array(batch.measurement.to_json())
    return payload


def _measurement_of(text) -> Measurement | None:
    """Parse a stored measurement JSON string (None / empty: no measurement)."""
    if text is None:
        return None
    text = str(text).strip()
    if not text:
        return None
    try:
        return Measurement.from_json(text)
    except ValueError as exc:
        raise ValueError(f"invalid measurement field ({exc})") from exc


def _save_npz(batch: FRFBatch, path: Path) -> None:
    with atomic_write(path) as (handle, _):
        np.savez(handle, format=np.array(FORMAT_TAG), **_payload(batch))


def _batch_fields(omega, frf, *, inputs, outputs, plants, measurement=None) -> dict:
    """The keyword arguments of ``FRFBatch`` (the class validates them)."""
    return {
        "omega": omega,
        "frf": frf,
        "inputs": inputs,
        "outputs": outputs,
        "plants": plants,
        "measurement": measurement,
    }


def _from_fields(fields: dict, source: str) -> dict:
    missing = [k for k in _REQUIRED if k not in fields]
    if missing:
        raise ValueError(f"not an FRFBatch {source} file: missing field(s) {missing}")
    return _batch_fields(
        np.ravel(fields["omega"]),
        fields["frf"],
        inputs=list(fields["inputs"]),
        outputs=list(fields["outputs"]),
        plants=list(fields["plants"]),
        measurement=_measurement_of(fields.get("measurement")),
    )


def _load_npz(path: Path) -> dict:
    try:
        with np.load(path, allow_pickle=False) as data:
            fields = {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, OSError, EOFError) as exc:
        raise ValueError(f"corrupt or unreadable npz file ({exc})") from exc
    tag = str(fields.pop("format", FORMAT_TAG))
    if tag != FORMAT_TAG:
        raise ValueError(f"unexpected format tag {tag!r}, expected {FORMAT_TAG!r}")
    for key in ("inputs", "outputs", "plants"):
        if key in fields:
            fields[key] = [str(v) for v in np.atleast_1d(fields[key])]
    return _from_fields(fields, "npz")


# ---------------------------------------------------------------------------- mat
def _save_mat(batch: FRFBatch, path: Path) -> None:
    import scipy.io

    payload = _payload(batch)
    for key in ("inputs", "outputs", "plants"):
        cell = np.empty(len(payload[key]), dtype=object)
        cell[:] = list(payload[key])
        payload[key] = cell
    payload["format"] = FORMAT_TAG
    with atomic_write(path) as (handle, _):
        scipy.io.savemat(handle, payload, do_compression=True)


def _cell_strings(value) -> list[str]:
    flat = np.asarray(value, dtype=object).ravel()
    return [str(np.asarray(v).ravel()[0]) if np.size(v) else "" for v in flat]


def _load_mat(path: Path) -> dict:
    import scipy.io

    try:
        data = scipy.io.loadmat(path, squeeze_me=False)
    except (OSError, ValueError, TypeError, zipfile.BadZipFile) as exc:
        raise ValueError(f"corrupt or unreadable mat file ({exc})") from exc
    fields = {k: v for k, v in data.items() if not k.startswith("__")}
    if "format" in fields and _cell_strings(fields["format"])[0] != FORMAT_TAG:
        raise ValueError(f"unexpected format tag, expected {FORMAT_TAG!r}")
    for key in ("inputs", "outputs", "plants"):
        if key in fields:
            fields[key] = _cell_strings(fields[key])
    if "measurement" in fields:
        fields["measurement"] = _cell_strings(fields["measurement"])[0]
    if "frf" in fields:
        frf = np.asarray(fields["frf"])
        n = len(fields.get("plants", [])), len(fields.get("outputs", []))
        # MATLAB drops trailing singleton dimensions: restore (P, ny, nu, L)
        shape = (n[0], n[1], len(fields.get("inputs", [])), np.size(fields.get("omega", [])))
        if frf.size == int(np.prod(shape)) and frf.shape != shape:
            frf = frf.reshape(shape)
        fields["frf"] = frf
    return _from_fields(fields, "mat")


# ---------------------------------------------------------------------------- csv
def _check_csv_name(name: str) -> str:
    if "|" in name or "," in name or "\n" in name:
        raise ValueError(f"batch: name {name!r} cannot be written to CSV (contains | or ,)")
    return name


def _save_csv(batch: FRFBatch, path: Path) -> None:
    header = ["omega [rad/s]"]
    columns = [np.asarray(batch.omega)]
    for p, plant in enumerate(batch.plants):
        for i, out in enumerate(batch.outputs):
            for j, inp in enumerate(batch.inputs):
                stem = "|".join(_check_csv_name(n) for n in (plant, out, inp))
                header += [f"{stem}|re", f"{stem}|im"]
                columns += [batch.frf[p, i, j].real, batch.frf[p, i, j].imag]
    table = np.column_stack(columns)
    with atomic_write(path, "w") as (handle, _):
        if batch.measurement is not None:
            handle.write(f"{_CSV_MEASUREMENT} {batch.measurement.to_json()}\n")
        writer = csv.writer(handle)
        writer.writerow(header)
        buffer = io.StringIO()
        np.savetxt(buffer, table, delimiter=",", fmt="%.17g")
        handle.write(buffer.getvalue())


def _load_csv(path: Path) -> dict:
    with open(path, newline="") as handle:
        text = handle.read()
    measurement = None
    if text.startswith(_CSV_MEASUREMENT):
        first, _, text = text.partition("\n")
        measurement = _measurement_of(first[len(_CSV_MEASUREMENT) :].rstrip("\r"))
    rows = list(csv.reader(io.StringIO(text, newline="")))
    if len(rows) < 2:
        raise ValueError("CSV file needs a header line and at least one data row")
    header = [h.strip() for h in rows[0]]
    unit = header[0].lower().replace(" ", "")
    if unit in ("omega[rad/s]", "frequency[rad/s]"):
        scale = 1.0
    elif unit in ("frequency[hz]", "f[hz]"):
        scale = 2.0 * np.pi
    else:
        raise ValueError(
            f"first CSV column must be 'omega [rad/s]' or 'frequency [Hz]', got {header[0]!r}"
        )
    try:
        table = np.array([[float(x) for x in row] for row in rows[1:] if row], dtype=float)
    except ValueError as exc:
        raise ValueError(f"non-numeric value in CSV data ({exc})") from exc
    if table.shape[1] != len(header):
        raise ValueError(f"CSV rows have {table.shape[1]} values but {len(header)} headers")
    keys = []
    for col, name in enumerate(header[1:], start=1):
        parts = name.split("|")
        if len(parts) != 4 or parts[3] not in ("re", "im"):
            raise ValueError(f"CSV column {col} header {name!r} is not PLANT|OUTPUT|INPUT|re/im")
        keys.append(tuple(parts))
    plants = list(dict.fromkeys(k[0] for k in keys))
    outputs = list(dict.fromkeys(k[1] for k in keys))
    inputs = list(dict.fromkeys(k[2] for k in keys))
    shape = (len(plants), len(outputs), len(inputs), table.shape[0])
    parts = {"re": np.zeros(shape), "im": np.zeros(shape)}
    filled = {"re": np.zeros(shape[:3], bool), "im": np.zeros(shape[:3], bool)}
    for col, (plant, out, inp, part) in enumerate(keys, start=1):
        idx = (plants.index(plant), outputs.index(out), inputs.index(inp))
        if filled[part][idx]:
            raise ValueError(f"CSV column {plant}|{out}|{inp}|{part} appears twice")
        filled[part][idx] = True
        parts[part][idx] = table[:, col]
    if not (filled["re"].all() and filled["im"].all()):
        raise ValueError("CSV file lacks some re/im columns (every plant/output/input needs both)")
    frf = parts["re"] + 1j * parts["im"]
    return _batch_fields(
        table[:, 0] * scale,
        frf,
        inputs=inputs,
        outputs=outputs,
        plants=plants,
        measurement=measurement,
    )


# ---------------------------------------------------------------------------- uff
_UFF_ID = "ctrl_uncertain FRFBatch"


def _pyuff():
    try:
        import pyuff
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ValueError(
            "UFF files need the optional package pyuff: pip install 'ctrl_uncertain[uff]'"
        ) from exc
    return pyuff


def _save_uff(batch: FRFBatch, path: Path) -> None:
    pyuff = _pyuff()
    if batch.measurement is not None:
        warnings.warn(
            f"batch: UFF type 58 has no field for the measurement settings; "
            f"{batch.measurement} is not written (save as .npz, .mat or .csv to keep it)",
            stacklevel=3,
        )
    records = []
    for p, plant in enumerate(batch.plants):
        for i, out in enumerate(batch.outputs):
            for j, inp in enumerate(batch.inputs):
                records.append(
                    pyuff.prepare_58(
                        binary=1,
                        id1=_UFF_ID,
                        id2=plant,
                        id3=out,
                        id4=inp,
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
        pyuff.UFF(str(tmp)).write_sets(records, mode="add")


def _load_uff(path: Path) -> dict:
    pyuff = _pyuff()
    try:
        sets = pyuff.UFF(str(path)).read_sets()
    except Exception as exc:  # noqa: BLE001 - pyuff raises bare Exception on bad files
        raise ValueError(f"corrupt or unreadable UFF file ({exc})") from exc
    if isinstance(sets, dict):
        sets = [sets]
    sets = [s for s in sets if int(s.get("type", 0)) == 58]
    if not sets:
        raise ValueError("UFF file holds no type-58 function records")
    names = [(s["id2"].strip(), s["id3"].strip(), s["id4"].strip()) for s in sets]
    ours = all(s["id1"].strip() == _UFF_ID for s in sets)
    if not ours:
        # foreign file: name channels by node/direction, one plant per load case
        names = [
            (
                f"case{int(s['load_case_id'])}",
                f"{int(s['rsp_node'])}{int(s['rsp_dir']):+d}",
                f"{int(s['ref_node'])}{int(s['ref_dir']):+d}",
            )
            for s in sets
        ]
    plants = list(dict.fromkeys(n[0] for n in names))
    outputs = list(dict.fromkeys(n[1] for n in names))
    inputs = list(dict.fromkeys(n[2] for n in names))
    freq = np.asarray(sets[0]["x"], dtype=float)
    frf = np.full((len(plants), len(outputs), len(inputs), freq.size), np.nan, complex)
    for s, (plant, out, inp) in zip(sets, names, strict=True):
        if not np.array_equal(np.asarray(s["x"], dtype=float), freq):
            raise ValueError(f"UFF record {plant}/{out}/{inp} uses a different frequency grid")
        frf[plants.index(plant), outputs.index(out), inputs.index(inp)] = s["data"]
    if np.isnan(frf.real).any():
        raise ValueError("UFF file lacks some plant/output/input records")
    return _batch_fields(2.0 * np.pi * freq, frf, inputs=inputs, outputs=outputs, plants=plants)
