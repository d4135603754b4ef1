"""The CSV layout of an :class:`~ctrl_uncertain.data.frf.FRFBatch` (see :mod:`.formats`).

An optional first line ``# measurement: {JSON}``, one header line, then one row per
frequency: the frequency with its unit in the header (``omega [rad/s]`` or
``frequency [Hz]``), then two columns per plant/output/input named
``PLANT|OUTPUT|INPUT|re`` and ``PLANT|OUTPUT|INPUT|im``. Files are UTF-8; a byte
order mark (Excel's "CSV UTF-8") is accepted, and spaces around the ``|``-separated
parts of a header are ignored. Errors name the row (and line) and the column.
"""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._resources import check_memory
from ..atomic import atomic_write
from ._file_fields import batch_fields, measurement_of

if TYPE_CHECKING:
    from .frf import FRFBatch

__all__ = ["load_csv", "save_csv"]

_MEASUREMENT = "# measurement:"
_UNIT_HEADERS = {"omega[rad/s]": "rad/s", "frequency[rad/s]": "rad/s"}
_UNIT_HEADERS.update({"frequency[hz]": "Hz", "f[hz]": "Hz"})
# parsing holds every value as a Python float in a list (about 32 bytes) before the
# array: about 2 bytes of memory per byte of a file of 17-digit numbers, with margin 4
_MEMORY_PER_BYTE = 4.0


def _check_name(name: str) -> str:
    if any(c in name for c in '|,\n\r"') or name != name.strip():
        raise ValueError(
            f"batch: name {name!r} cannot be written to CSV (contains | , a quote or a "
            "line break, or starts or ends with a space)"
        )
    return name


def save_csv(batch: FRFBatch, path: Path) -> None:
    """Write ``batch`` as CSV (17 significant digits: exact round trip in rad/s).

    Parameters
    ----------
    batch : FRFBatch
        Data to write.
    path : pathlib.Path
        Destination file.
    """
    header = ["omega [rad/s]"]
    columns = [np.asarray(batch.omega)]
    for p, plant in enumerate(batch.plants):
        for i, out in enumerate(batch.outputs):
            for j, inp in enumerate(batch.inputs):
                stem = "|".join(_check_name(n) for n in (plant, out, inp))
                header += [f"{stem}|re", f"{stem}|im"]
                columns += [batch.frf[p, i, j].real, batch.frf[p, i, j].imag]
    table = np.column_stack(columns)
    with atomic_write(path, "w", encoding="utf-8") as (handle, _):
        if batch.measurement is not None:
            handle.write(f"{_MEASUREMENT} {batch.measurement.to_json()}\n")
        writer = csv.writer(handle)
        writer.writerow(header)
        buffer = io.StringIO()
        np.savetxt(buffer, table, delimiter=",", fmt="%.17g")
        handle.write(buffer.getvalue())


def _text(path: Path) -> str:
    check_memory(_MEMORY_PER_BYTE * path.stat().st_size, "parsing the CSV file")
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            return handle.read()
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"not a UTF-8 text file (byte {exc.start}: {exc.reason}); save it as CSV UTF-8"
        ) from exc


def _numbers(rows: list[list[str]], header: list[str], first_line: int) -> np.ndarray:
    """The data rows as floats; errors name the row, its line in the file and the column."""
    width = len(header)
    for r, row in enumerate(rows):
        if len(row) != width:
            raise ValueError(
                f"CSV row {r + 1} (line {first_line + r}) has {len(row)} values, but the "
                f"header has {width} columns"
            )
    try:
        return np.array(rows, dtype=float).reshape(len(rows), width)
    except ValueError:
        pass  # find the cell, for the message
    for r, row in enumerate(rows):
        for c, cell in enumerate(row):
            try:
                float(cell)
            except ValueError:
                raise ValueError(
                    f"CSV row {r + 1} (line {first_line + r}), column {c + 1} "
                    f"({header[c]!r}): {cell!r} is not a number"
                ) from None
    raise ValueError("CSV data are not numbers")  # pragma: no cover - found above


def _keys(header: list[str]) -> list[tuple[str, str, str, str]]:
    keys = []
    for col, name in enumerate(header[1:], start=2):
        parts = [part.strip() for part in name.split("|")]
        if len(parts) != 4 or parts[3] not in ("re", "im") or not all(parts[:3]):
            raise ValueError(f"CSV column {col} header {name!r} is not PLANT|OUTPUT|INPUT|re/im")
        keys.append(tuple(parts))
    return keys


def load_csv(path: Path) -> tuple[dict, str]:
    """Read a CSV file (see the module docstring).

    Parameters
    ----------
    path : pathlib.Path
        Source file.

    Returns
    -------
    fields : dict
        Keyword arguments of ``FRFBatch``, ``omega`` in the file's unit.
    unit : str
        ``"rad/s"`` or ``"Hz"``, from the header.

    Raises
    ------
    ValueError
        If the file is not UTF-8 text, a header is malformed, a row is ragged or a
        value is not a number (the message names the row, line and column), or a
        column has no partner.
    """
    text = _text(path)
    measurement, first_line = None, 2
    if text.startswith(_MEASUREMENT):
        first, _, text = text.partition("\n")
        measurement = measurement_of(first[len(_MEASUREMENT) :].rstrip("\r"))
        first_line = 3
    rows = list(csv.reader(io.StringIO(text, newline="")))
    while rows and not any(cell.strip() for cell in rows[-1]):
        rows.pop()  # blank lines at the end
    if len(rows) < 2:
        raise ValueError("CSV file needs a header line and at least one data row")
    header = [h.strip() for h in rows[0]]
    unit = _UNIT_HEADERS.get(header[0].lower().replace(" ", ""))
    if unit is None:
        raise ValueError(
            f"first CSV column must be 'omega [rad/s]' or 'frequency [Hz]', got {header[0]!r}"
        )
    table = _numbers(rows[1:], header, first_line)
    keys = _keys(header)
    plants = list(dict.fromkeys(k[0] for k in keys))
    outputs = list(dict.fromkeys(k[1] for k in keys))
    inputs = list(dict.fromkeys(k[2] for k in keys))
    shape = (len(plants), len(outputs), len(inputs), table.shape[0])
    check_memory(16.0 * math.prod(shape), "the FRFs of the CSV file")
    parts = {"re": np.zeros(shape), "im": np.zeros(shape)}
    column = {"re": np.zeros(shape[:3], int), "im": np.zeros(shape[:3], int)}
    for col, (plant, out, inp, part) in enumerate(keys, start=1):
        idx = (plants.index(plant), outputs.index(out), inputs.index(inp))
        if column[part][idx]:
            raise ValueError(f"CSV column {col + 1} {plant}|{out}|{inp}|{part} appears twice")
        column[part][idx] = col + 1
        parts[part][idx] = table[:, col]
    for part, other in (("re", "im"), ("im", "re")):
        lacking = np.argwhere((column[part] > 0) & (column[other] == 0))
        if lacking.size:
            p, i, j = lacking[0]
            col = column[part][p, i, j]
            raise ValueError(
                f"CSV column {col} {header[col - 1]!r} has no matching "
                f"'{plants[p]}|{outputs[i]}|{inputs[j]}|{other}' column"
            )
    if not (column["re"] > 0).all():
        p, i, j = np.argwhere(column["re"] == 0)[0]
        raise ValueError(
            f"CSV file lacks the columns of plant {plants[p]!r}, output {outputs[i]!r}, "
            f"input {inputs[j]!r} (every plant/output/input needs |re and |im columns)"
        )
    frf = parts["re"] + 1j * parts["im"]
    fields = batch_fields(
        table[:, 0], frf, inputs=inputs, outputs=outputs, plants=plants, measurement=measurement
    )
    return fields, unit
