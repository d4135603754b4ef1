"""Input checks shared by the public functions.

Every check raises :class:`ValueError` (or :class:`TypeError`) whose message
names the offending argument, as DESIGN.md requires.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "as_finite_array",
    "check_frequencies",
    "check_positive_int",
    "check_statespace",
]


def as_finite_array(value, name: str, *, dtype=float, ndim: int | None = None) -> np.ndarray:
    """Convert ``value`` to an array of ``dtype`` and check it is finite.

    Parameters
    ----------
    value : array_like
        Input to convert.
    name : str
        Argument name used in error messages.
    dtype : numpy dtype, optional
        Target dtype (``float`` by default, ``complex`` for FRFs).
    ndim : int, optional
        Required number of dimensions.

    Returns
    -------
    numpy.ndarray
        The converted array.
    """
    try:
        arr = np.asarray(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name}: cannot convert to {np.dtype(dtype).name} array ({exc})"
        ) from exc
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-d array, got shape {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        index = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(f"{name}: {int(bad.sum())} non-finite value(s), first at index {index}")
    return arr


def check_frequencies(omega, name: str = "omega", *, min_points: int = 1) -> np.ndarray:
    """Check a frequency grid in rad/s: 1-d, finite, positive, strictly increasing.

    Parameters
    ----------
    omega : array_like
        Frequencies in rad/s.
    name : str, optional
        Argument name used in error messages.
    min_points : int, optional
        Minimum number of frequencies.

    Returns
    -------
    numpy.ndarray
        The frequencies as a float array.
    """
    omega = as_finite_array(omega, name, ndim=1)
    if omega.size < min_points:
        raise ValueError(f"{name}: need at least {min_points} frequencies, got {omega.size}")
    if np.any(omega <= 0):
        first = int(np.argmax(omega <= 0))
        raise ValueError(f"{name}: frequencies must be positive; {name}[{first}] = {omega[first]}")
    steps = np.diff(omega)
    if np.any(steps == 0):
        first = int(np.argmax(steps == 0))
        raise ValueError(
            f"{name}: duplicate frequency {omega[first]} at indices {first} and {first + 1}"
        )
    if np.any(steps < 0):
        first = int(np.argmax(steps < 0))
        raise ValueError(
            f"{name}: frequencies must be strictly increasing; "
            f"{name}[{first + 1}] = {omega[first + 1]} < {name}[{first}] = {omega[first]}"
        )
    return omega


def check_positive_int(value, name: str, *, minimum: int = 1) -> int:
    """Check that ``value`` is an integer not below ``minimum``.

    Parameters
    ----------
    value : int
        Value to check.
    name : str
        Argument name used in error messages.
    minimum : int, optional
        Smallest accepted value.

    Returns
    -------
    int
        The value as a Python int.
    """
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name}: expected an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name}: must be >= {minimum}, got {value}")
    return int(value)


def check_statespace(sys, name: str):
    """Check that ``sys`` is a :class:`control.StateSpace` with finite matrices.

    Parameters
    ----------
    sys : control.StateSpace
        System to check.
    name : str
        Argument name used in error messages.

    Returns
    -------
    control.StateSpace
        The same system.
    """
    import control

    if not isinstance(sys, control.StateSpace):
        raise TypeError(f"{name}: expected a control.StateSpace, got {type(sys).__name__}")
    for label in ("A", "B", "C", "D"):
        if not np.all(np.isfinite(getattr(sys, label))):
            raise ValueError(f"{name}: matrix {label} has non-finite entries")
    return sys
