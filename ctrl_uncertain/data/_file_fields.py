"""What an FRF batch file holds: the batch's fields, stored strings, the frequency unit.

Shared by the readers and writers of :mod:`.formats`, :mod:`.formats_csv` and
:mod:`.formats_uff` (and the chunk headers of a store).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .measurement import Measurement

__all__: list[str] = []

#: key of the stored frequency unit in .npz and .mat files ("rad/s", or "Hz")
UNIT_KEY = "omega_unit"
_UNITS = {"rad/s": 1.0, "hz": 2.0 * math.pi}


def batch_fields(omega, frf, *, inputs, outputs, plants, measurement=None) -> dict:
    """The keyword arguments of ``FRFBatch`` (the class validates them)."""
    return {
        "omega": omega,
        "frf": frf,
        "inputs": inputs,
        "outputs": outputs,
        "plants": plants,
        "measurement": measurement,
    }


def measurement_of(text) -> Measurement | None:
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


def _round(value: float, digits: int = 3) -> bool:
    """``value`` has at most ``digits`` significant digits."""
    return value > 0 and abs(value - float(f"{value:.{digits - 1}e}")) <= 1e-9 * value


def looks_like_hz(omega) -> bool:
    """A grid whose ends are round numbers, while the ends of ``omega / 2π`` are not.

    Frequency grids are set up in Hz (analyser lines, sweep limits): a grid in
    rad/s then has ``omega / 2π`` round, one stored in Hz has ``omega`` round.

    Parameters
    ----------
    omega : array_like
        Stored frequencies (unit unknown).

    Returns
    -------
    bool
        True when the grid is more likely in Hz than in rad/s.
    """
    ends = np.asarray(omega, dtype=float).ravel()[[0, -1]]
    return all(_round(v) for v in ends) and not all(_round(v / (2 * math.pi)) for v in ends)


def to_rad_s(omega, stored: str | None, unit: str | None, require: bool):
    omega = frequency_vector(omega)
    if stored is not None and unit is not None and stored.lower() != unit.lower():
        raise ValueError(
            f"the file stores its frequencies in {stored}, but frequency_unit = {unit!r}"
        )
    unit = stored or unit
    if unit is None:
        if require:
            raise ValueError(
                "the file does not store the unit of its frequencies; say it with "
                "frequency_unit = 'Hz' or 'rad/s' (command line: --frequency-unit)"
            )
        if omega.size and np.all(omega > 0) and looks_like_hz(omega):
            warnings.warn(
                f"frequencies without a stored unit are read as rad/s, but their grid "
                f"({omega[0]:g} to {omega[-1]:g}) looks like Hz; pass frequency_unit='Hz' "
                "(or 'rad/s' to confirm)",
                stacklevel=4,
            )
        unit = "rad/s"
    return omega * _UNITS[unit.lower()]


def frequency_vector(omega) -> np.ndarray:
    """The stored frequencies as a 1-d real array: a row or column vector is fine."""
    arr = np.asarray(omega)
    if np.iscomplexobj(arr):
        raise ValueError("omega is complex; frequencies must be real")
    if arr.ndim > 1 and sum(d > 1 for d in arr.shape) > 1:
        raise ValueError(f"omega has shape {arr.shape}; expected a vector of frequencies")
    try:
        return np.array(arr, dtype=float).ravel()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"omega is not numeric ({exc})") from exc


def stored_unit(fields: dict) -> str | None:
    if UNIT_KEY not in fields:
        return None
    unit = text_of(fields.pop(UNIT_KEY))
    if unit.lower() not in _UNITS:
        raise ValueError(f"{UNIT_KEY} = {unit!r}; expected 'rad/s' or 'Hz'")
    return unit


def text_of(value) -> str:
    """A stored string: a 0-d str array, a MATLAB char array or a cell of one."""
    flat = np.asarray(value, dtype=object).ravel()
    if flat.size == 0:
        return ""
    item = flat[0]
    if isinstance(item, np.ndarray):
        return text_of(item)
    return str(item)
