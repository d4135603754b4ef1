"""File formats of :class:`~ctrl_uncertain.data.frf.FRFBatch`.

Every writer goes to a temporary file in the destination folder and renames it
into place (:func:`os.replace`), so a crash never leaves half a file. Every reader
refuses a file it cannot read completely, with a one-line message naming the file
and the problem, before it allocates more memory than is available.

Layouts
-------
``.npz`` (NumPy)
    Keys ``omega`` (L,), ``omega_unit`` (``"rad/s"``; ``"Hz"`` is also read),
    ``frf`` (P, ny, nu, L) complex, ``inputs``, ``outputs``, ``plants`` (string
    arrays) and ``format`` = ``"ctrl_uncertain.FRFBatch/1"``. Read without pickle.
    Optional key ``measurement``: the batch's
    :class:`~ctrl_uncertain.data.measurement.Measurement` as a JSON string (absent
    when the batch has none; older files load as before).
``.mat`` (MATLAB v7 or older, via :mod:`scipy.io`; v7.3 is HDF5 and refused)
    The same names; strings are cell arrays of char, ``measurement`` a char
    array of JSON. ``frf`` must have the (P, ny, nu, L) layout; singleton axes
    dropped by MATLAB are restored when that is unambiguous.
``.csv``
    See :mod:`.formats_csv`: a header with the frequency unit, two columns per
    plant/output/input.
``.uff`` / ``.unv`` (Universal File Format type 58, needs :mod:`pyuff`)
    See :mod:`.formats_uff`: one record per plant/output/input, abscissa in Hz.
    Frequencies come back as ``2*pi*f``, which can differ from the saved rad/s
    values in the last bit; the measurement settings are not stored.

Frequency units
---------------
Files the package writes store their unit. A ``.npz`` or ``.mat`` file without
``omega_unit`` (written by hand or by an older version) is read in the unit given
by ``frequency_unit``; without it, as rad/s with a warning when the grid looks like
Hz (:func:`looks_like_hz`), or refused with ``require_unit=True`` (the command line).
"""

from __future__ import annotations

import math
import zipfile
import zlib
from os import PathLike
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._resources import check_memory
from ..atomic import atomic_write
from ._file_fields import (
    _UNITS,
    UNIT_KEY,
    batch_fields,
    frequency_vector,
    looks_like_hz,
    measurement_of,
    stored_unit,
    text_of,
    to_rad_s,
)

if TYPE_CHECKING:
    from .frf import FRFBatch

__all__ = ["FORMAT_TAG", "UNIT_KEY", "looks_like_hz", "read", "write"]

FORMAT_TAG = "ctrl_uncertain.FRFBatch/1"
_SUFFIXES = {".npz": "npz", ".mat": "mat", ".csv": "csv", ".uff": "uff", ".unv": "uff"}
_REQUIRED = ("omega", "frf", "inputs", "outputs", "plants")
_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")
_NPY_MAGIC = b"\x93NUMPY"
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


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
    from . import formats_csv, formats_uff

    writer = {
        "npz": _save_npz,
        "mat": _save_mat,
        "csv": formats_csv.save_csv,
        "uff": formats_uff.save_uff,
    }[fmt]
    writer(batch, path)


def read(
    path: str | PathLike,
    *,
    format: str | None = None,  # noqa: A002
    frequency_unit: str | None = None,
    require_unit: bool = False,
) -> dict:
    """Read the fields of a batch from ``path``.

    :meth:`FRFBatch.load <ctrl_uncertain.data.frf.FRFBatch.load>` builds the batch
    from them (and validates it).

    Parameters
    ----------
    path : str or path-like
        Source file.
    format : {"npz", "mat", "csv", "uff"}, optional
        Force a format instead of using the suffix.
    frequency_unit : {"Hz", "rad/s"}, optional
        Unit of the frequencies of a file that does not store it (``.npz`` or
        ``.mat`` written by hand or by an older version); it must agree with the
        file's own unit where it has one.
    require_unit : bool, optional
        Refuse a file without a stored unit when ``frequency_unit`` is not given
        (the command line does). Otherwise such a file is read as rad/s, with a
        warning if its grid looks like Hz (round numbers in Hz, not in rad/s).

    Returns
    -------
    dict
        Keyword arguments of :class:`~ctrl_uncertain.data.frf.FRFBatch`: ``omega``
        (rad/s), ``frf``, ``inputs``, ``outputs``, ``plants``, ``measurement``.

    Raises
    ------
    ValueError
        If the file does not exist, is corrupt, lacks a required field, holds
        arrays that do not fit in memory, or its unit is unknown or disagrees with
        ``frequency_unit`` (the message names the file).
    """
    path = Path(path)
    fmt = _format_of(path, format)
    if frequency_unit is not None and (
        not isinstance(frequency_unit, str) or frequency_unit.lower() not in _UNITS
    ):
        raise ValueError(f"frequency_unit: expected 'Hz' or 'rad/s', got {frequency_unit!r}")
    if not path.is_file():
        raise ValueError(f"path: no such file {str(path)!r}")
    from . import formats_csv, formats_uff

    reader = {
        "npz": _load_npz,
        "mat": _load_mat,
        "csv": formats_csv.load_csv,
        "uff": formats_uff.load_uff,
    }[fmt]
    try:
        if path.stat().st_size == 0:
            raise ValueError("the file is empty")
        fields, stored = reader(path)
        fields["omega"] = to_rad_s(fields["omega"], stored, frequency_unit, require_unit)
    except ValueError as exc:
        raise ValueError(f"{path.name}: {exc}") from exc
    except OSError as exc:
        raise ValueError(f"{path.name}: cannot read ({exc.strerror or exc})") from exc
    return fields


# ---------------------------------------------------------------------------- npz
def _payload(batch: FRFBatch) -> dict:
    payload = {
        "omega": np.asarray(batch.omega),
        UNIT_KEY: np.array("rad/s"),
        "frf": np.asarray(batch.frf),
        "inputs": np.array(batch.inputs, dtype=str),
        "outputs": np.array(batch.outputs, dtype=str),
        "plants": np.array(batch.plants, dtype=str),
    }
    if batch.measurement is not None:
        payload["measurement"] = np.array(batch.measurement.to_json())
    return payload


def _save_npz(batch: FRFBatch, path: Path) -> None:
    with atomic_write(path) as (handle, _):
        np.savez(handle, format=np.array(FORMAT_TAG), **_payload(batch))


def _from_fields(fields: dict, source: str) -> dict:
    missing = [k for k in _REQUIRED if k not in fields]
    if missing:
        raise ValueError(f"not an FRFBatch {source} file: missing field(s) {missing}")
    return batch_fields(
        fields["omega"],
        fields["frf"],
        inputs=list(fields["inputs"]),
        outputs=list(fields["outputs"]),
        plants=list(fields["plants"]),
        measurement=measurement_of(fields.get("measurement")),
    )


def check_npz(path: Path) -> None:
    """Refuse what is not a zip of ``.npy`` arrays, or would not fit in memory.

    Reads only the zip directory and the ``.npy`` headers: the shape and type of
    every array say what loading allocates (a small compressed file can expand to
    gigabytes).

    Parameters
    ----------
    path : pathlib.Path
        The file.

    Raises
    ------
    ValueError
        If the file is not an npz archive (a single ``.npy`` array, random bytes,
        a truncated zip) or its arrays need more memory than is available.
    """
    with open(path, "rb") as handle:
        magic = handle.read(8)
    if magic.startswith(_NPY_MAGIC):
        raise ValueError(
            "is a single NumPy array (.npy), not an npz archive of named arrays "
            "(omega, frf, inputs, outputs, plants)"
        )
    if not magic.startswith(_ZIP_MAGIC):
        raise ValueError("is not an npz archive (a zip of .npy arrays): corrupt or another format")
    nbytes = 0
    try:
        with zipfile.ZipFile(path) as archive:
            for info in archive.infolist():
                with archive.open(info) as member:
                    nbytes += _npy_bytes(member, info)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, OSError) as exc:
        raise ValueError(f"corrupt or unreadable npz file ({exc})") from exc
    check_memory(nbytes, "the arrays of the file")


def _npy_bytes(member, info: zipfile.ZipInfo) -> int:
    fmt = np.lib.format
    try:
        version = fmt.read_magic(member)
        reader = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}
        if version not in reader:
            return info.file_size
        shape, _, dtype = reader[version](member)
    except ValueError as exc:
        raise ValueError(f"member {info.filename!r} is not a .npy array ({exc})") from exc
    return int(np.prod(shape, dtype=float)) * dtype.itemsize


def _load_npz(path: Path) -> tuple[dict, str | None]:
    check_npz(path)
    fields = {}
    try:
        with np.load(path, allow_pickle=False) as data:
            for key in data.files:
                try:
                    fields[key] = data[key]
                except ValueError as exc:
                    if "allow_pickle" not in str(exc):
                        raise
                    raise ValueError(
                        f"field {key!r} holds Python objects (pickle), which are never "
                        "loaded: store plain numeric and string arrays"
                    ) from None
    except (zipfile.BadZipFile, OSError, EOFError, zlib.error, NotImplementedError) as exc:
        raise ValueError(f"corrupt or unreadable npz file ({exc})") from exc
    tag = text_of(fields.pop("format", FORMAT_TAG))
    if tag != FORMAT_TAG:
        raise ValueError(f"unexpected format tag {tag!r}, expected {FORMAT_TAG!r}")
    stored = stored_unit(fields)
    for key in ("inputs", "outputs", "plants"):
        if key in fields:
            fields[key] = [str(v) for v in np.atleast_1d(fields[key])]
    return _from_fields(fields, "npz"), stored


# ---------------------------------------------------------------------------- mat
def _save_mat(batch: FRFBatch, path: Path) -> None:
    import scipy.io

    payload = _payload(batch)
    for key in ("inputs", "outputs", "plants"):
        cell = np.empty(len(payload[key]), dtype=object)
        cell[:] = list(payload[key])
        payload[key] = cell
    payload["format"] = FORMAT_TAG
    payload[UNIT_KEY] = "rad/s"
    with atomic_write(path) as (handle, _):
        scipy.io.savemat(handle, payload, do_compression=True)


def _cell_strings(value) -> list[str]:
    flat = np.asarray(value, dtype=object).ravel()
    return [text_of(v) for v in flat]


def _check_mat(path: Path) -> None:
    """MATLAB v7.3 is HDF5; otherwise refuse what does not fit in memory (before reading)."""
    import scipy.io

    with open(path, "rb") as handle:
        head = handle.read(128)
        handle.seek(512)
        hdf5 = handle.read(8) == _HDF5_MAGIC
    if hdf5 or b"MATLAB 7.3" in head:
        raise ValueError(
            "MATLAB v7.3 (HDF5) files are not supported: save with -v7 "
            "(save('file.mat', ..., '-v7'))"
        )
    try:
        variables = scipy.io.whosmat(path)
    except Exception as exc:  # noqa: BLE001 - scipy raises many types on corrupt files
        raise ValueError(f"corrupt or unreadable mat file ({type(exc).__name__}: {exc})") from exc
    # complex double at most: 16 bytes per element
    nbytes = sum(16.0 * math.prod(shape) for _, shape, _ in variables)
    check_memory(nbytes, "the variables of the file")


def _load_mat(path: Path) -> tuple[dict, str | None]:
    import scipy.io

    _check_mat(path)
    try:
        data = scipy.io.loadmat(path, squeeze_me=False)
    except Exception as exc:  # noqa: BLE001 - scipy raises many types on corrupt files
        raise ValueError(f"corrupt or unreadable mat file ({type(exc).__name__}: {exc})") from exc
    fields = {k: v for k, v in data.items() if not k.startswith("__")}
    if "format" in fields:
        tag = text_of(fields["format"])
        if tag != FORMAT_TAG:
            raise ValueError(f"unexpected format tag {tag!r}, expected {FORMAT_TAG!r}")
    stored = stored_unit(fields)
    for key in ("inputs", "outputs", "plants"):
        if key in fields:
            fields[key] = _cell_strings(fields[key])
    if "measurement" in fields:
        fields["measurement"] = text_of(fields["measurement"])
    if "frf" in fields and all(k in fields for k in _REQUIRED):
        fields["frf"] = _mat_frf(fields)
    return _from_fields(fields, "mat"), stored


def _mat_frf(fields: dict) -> np.ndarray:
    """``frf`` in the documented (P, ny, nu, L) layout, or a ValueError.

    MATLAB drops trailing singleton dimensions and tools squeeze others, so a
    shape that differs from (P, ny, nu, L) only by singleton axes is accepted —
    unless two of the axes have the same length, when a transposed array cannot
    be told apart: then only the exact layout is.
    """
    frf = np.asarray(fields["frf"])
    n_freq = frequency_vector(fields["omega"]).size
    expected = (
        len(fields["plants"]),
        len(fields["outputs"]),
        len(fields["inputs"]),
        n_freq,
    )
    if frf.shape == expected:
        return frf
    wanted = [d for d in expected if d != 1]
    if [d for d in frf.shape if d != 1] == wanted and len(set(wanted)) == len(wanted):
        return frf.reshape(expected)
    labels = "(plants, outputs, inputs, frequencies)"
    if sorted(frf.shape) == sorted(expected) or [d for d in frf.shape if d != 1] == wanted:
        raise ValueError(
            f"frf has shape {frf.shape}, ambiguous or transposed for {labels} = {expected}; "
            "save it exactly in that layout"
        )
    raise ValueError(
        f"frf has shape {frf.shape}, but {labels} = {expected} from the names and omega"
    )
