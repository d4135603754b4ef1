"""Batches of measured frequency responses (paper §II.A, Fig. 1).

An :class:`FRFBatch` holds the FRFs of P nominally identical plants on one
frequency grid: ``frf[p, i, j, l]`` is plant p, output i, input j at frequency
``omega[l]`` (rad/s) — python-control's ``(outputs, inputs, frequency)`` order
with the batch axis in front.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from os import PathLike
from pathlib import Path

import control
import numpy as np

from .._validation import check_frequencies
from . import formats
from .measurement import Measurement

__all__ = ["FRFBatch"]

_TWO_PI = 2.0 * np.pi


def _check_omega(omega) -> np.ndarray:
    """A real 1-d grid: complex values are not silently made real, 2-d not flattened."""
    if np.iscomplexobj(omega):
        raise ValueError("omega: frequencies must be real numbers in rad/s, got complex values")
    if np.ndim(omega) != 1:
        raise ValueError(
            f"omega: expected a 1-d array of frequencies, got shape {np.shape(omega)}"
        )
    return check_frequencies(omega, "omega")


def _names(values, count: int, prefix: str, argname: str) -> tuple[str, ...]:
    """Validate (or make) ``count`` unique string names."""
    if values is None:
        width = len(str(max(count - 1, 0)))
        return tuple(f"{prefix}{k:0{width}d}" for k in range(count))
    if isinstance(values, str):
        values = (values,)
    names = tuple(str(v) for v in values)
    if len(names) != count:
        raise ValueError(f"{argname}: expected {count} names, got {len(names)} ({names})")
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise ValueError(f"{argname}: names must be unique; repeated: {dup}")
    if any(not n for n in names):
        raise ValueError(f"{argname}: names must be non-empty strings")
    return names


class FRFBatch:
    """Frequency responses of a batch of plants on a common grid.

    Parameters
    ----------
    omega : array_like, shape (L,)
        Frequencies in rad/s: positive, finite and strictly increasing.
    frf : array_like, shape (P, ny, nu, L) or (ny, nu, L)
        Complex frequency responses; a 3-d array is one plant.
    inputs : sequence of str, optional
        Input (actuator) names, e.g. ``("vcm", "pzt")``. Default ``u0, u1, ...``.
    outputs : sequence of str, optional
        Output names. Default ``y0, y1, ...``.
    plants : sequence of str, optional
        Plant names. Default ``plant00, plant01, ...``.
    measurement : Measurement, optional
        How the data were measured (sample time, hold, delay; see
        :mod:`ctrl_uncertain.data.measurement`). None (default): unknown / continuous.
        Kept by the selection helpers and by every file format except UFF.

    Raises
    ------
    ValueError
        If ``omega`` is not a valid grid, ``frf`` has the wrong shape, cannot be
        converted to complex numbers or holds NaN/inf (the message names the plant,
        channel and frequency index), names are missing or repeated, or
        ``measurement`` is not a :class:`~ctrl_uncertain.data.measurement.Measurement`.

    Examples
    --------
    >>> import numpy as np
    >>> import ctrl_uncertain as cu
    >>> omega = np.linspace(100.0, 1000.0, 5)
    >>> frf = 1.0 / (1j * omega) ** 2 * np.ones((3, 1, 1, 1))
    >>> batch = cu.FRFBatch(omega, frf, inputs=("vcm",), outputs=("y",))
    >>> batch.n_plants, batch[0].n_plants
    (3, 1)
    """

    def __init__(
        self,
        omega,
        frf,
        inputs: Sequence[str] | None = None,
        outputs: Sequence[str] | None = None,
        plants: Sequence[str] | None = None,
        *,
        measurement: Measurement | None = None,
    ) -> None:
        if measurement is not None and not isinstance(measurement, Measurement):
            raise ValueError(
                f"measurement: expected a Measurement or None, got {type(measurement).__name__}"
            )
        omega = _check_omega(omega)
        try:
            data = np.array(frf, dtype=complex)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"frf: cannot convert to a complex array ({exc})") from exc
        if data.ndim == 3:
            data = data[None]
        if data.ndim != 4:
            raise ValueError(
                f"frf: expected shape (plants, outputs, inputs, frequencies), got {data.shape}"
            )
        if data.shape[-1] != omega.size:
            raise ValueError(
                f"frf: last axis has {data.shape[-1]} frequencies but omega has {omega.size}"
            )
        if 0 in data.shape:
            raise ValueError(f"frf: empty array of shape {data.shape}")
        bad = ~np.isfinite(data)
        if bad.any():
            p, i, j, idx = (int(k) for k in np.argwhere(bad)[0])
            raise ValueError(
                f"frf: {int(bad.sum())} non-finite value(s); first at plant {p}, "
                f"output {i}, input {j}, frequency index {idx} (omega = {omega[idx]:g} rad/s)"
            )
        n_plants, ny, nu, _ = data.shape
        self._inputs = _names(inputs, nu, "u", "inputs")
        self._outputs = _names(outputs, ny, "y", "outputs")
        self._plants = _names(plants, n_plants, "plant", "plants")
        omega.setflags(write=False)
        data.setflags(write=False)
        self._omega = omega
        self._frf = data
        self._measurement = measurement

    # ------------------------------------------------------------------ properties
    @property
    def omega(self) -> np.ndarray:
        """Frequencies in rad/s, shape (L,), read-only."""
        return self._omega

    @property
    def freq_hz(self) -> np.ndarray:
        """Frequencies in Hz, shape (L,)."""
        return self._omega / _TWO_PI

    @property
    def frf(self) -> np.ndarray:
        """Complex responses, shape (P, ny, nu, L), read-only."""
        return self._frf

    @property
    def measurement(self) -> Measurement | None:
        """How the data were measured (sample time, hold, delay), or None if unknown."""
        return self._measurement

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
        """Plant names."""
        return self._plants

    @property
    def n_plants(self) -> int:
        """Number of plants P."""
        return self._frf.shape[0]

    @property
    def n_outputs(self) -> int:
        """Number of outputs ny."""
        return self._frf.shape[1]

    @property
    def n_inputs(self) -> int:
        """Number of inputs nu."""
        return self._frf.shape[2]

    @property
    def n_freq(self) -> int:
        """Number of frequencies L."""
        return self._omega.size

    def __len__(self) -> int:
        return self.n_plants

    def __repr__(self) -> str:
        lo, hi = self.freq_hz[[0, -1]]
        return (
            f"FRFBatch({self.n_plants} plants, outputs={list(self.outputs)}, "
            f"inputs={list(self.inputs)}, {self.n_freq} frequencies {lo:.4g}-{hi:.4g} Hz)"
        )

    def _copy_with(self, *, omega=None, frf=None, inputs=None, outputs=None, plants=None):
        return FRFBatch(
            self._omega if omega is None else omega,
            self._frf if frf is None else frf,
            inputs=self._inputs if inputs is None else inputs,
            outputs=self._outputs if outputs is None else outputs,
            plants=self._plants if plants is None else plants,
            measurement=self._measurement,
        )

    # ------------------------------------------------------------------ selection
    def _index(self, key, names: tuple[str, ...], argname: str) -> int:
        """Resolve a name or integer index into ``names``."""
        if isinstance(key, (int, np.integer)) and not isinstance(key, bool):
            k = int(key)
            if not -len(names) <= k < len(names):
                raise ValueError(f"{argname}: index {k} out of range for {len(names)} entries")
            return k % len(names)
        if isinstance(key, str):
            if key not in names:
                raise ValueError(f"{argname}: unknown name {key!r}; known: {list(names)}")
            return names.index(key)
        raise ValueError(f"{argname}: expected a name or an integer index, got {key!r}")

    def plant_index(self, plant) -> int:
        """Index of a plant given by name or index.

        Parameters
        ----------
        plant : int or str
            Plant index or name.

        Returns
        -------
        int
            The plant's index.
        """
        return self._index(plant, self._plants, "plant")

    def channel_index(self, output, input) -> tuple[int, int]:  # noqa: A002 - control naming
        """Indices ``(i, j)`` of an output/input pair given by names or indices.

        Parameters
        ----------
        output : int or str
            Output name or index.
        input : int or str
            Input name or index.

        Returns
        -------
        tuple of int
            ``(output_index, input_index)``.

        Raises
        ------
        ValueError
            If a name is unknown or an index out of range.
        """
        return (
            self._index(output, self._outputs, "output"),
            self._index(input, self._inputs, "input"),
        )

    def __getitem__(self, key) -> FRFBatch:
        """Select plants: an index or name gives a one-plant batch; a slice or list a subset."""
        if isinstance(key, slice):
            idx = list(range(self.n_plants))[key]
        elif isinstance(key, (list, tuple, np.ndarray)):
            idx = [self.plant_index(k) for k in key]
        else:
            idx = [self.plant_index(key)]
        if not idx:
            raise ValueError("plant selection is empty")
        return self._copy_with(frf=self._frf[idx], plants=[self._plants[k] for k in idx])

    def select(self, outputs=None, inputs=None) -> FRFBatch:
        """Keep a subset of channels.

        Parameters
        ----------
        outputs : sequence of (str or int), optional
            Outputs to keep, in the order given. Default: all.
        inputs : sequence of (str or int), optional
            Inputs to keep, in the order given. Default: all.

        Returns
        -------
        FRFBatch
            The batch restricted to those channels.
        """
        out_idx = (
            list(range(self.n_outputs))
            if outputs is None
            else [self._index(o, self._outputs, "outputs") for o in _as_list(outputs)]
        )
        in_idx = (
            list(range(self.n_inputs))
            if inputs is None
            else [self._index(i, self._inputs, "inputs") for i in _as_list(inputs)]
        )
        if not out_idx or not in_idx:
            raise ValueError("select: at least one output and one input must be kept")
        frf = self._frf[:, out_idx][:, :, in_idx]
        return self._copy_with(
            frf=frf,
            outputs=[self._outputs[k] for k in out_idx],
            inputs=[self._inputs[k] for k in in_idx],
        )

    def band(self, lo: float, hi: float, *, hz: bool = False) -> FRFBatch:
        """Keep the frequencies in the closed band ``[lo, hi]``.

        Parameters
        ----------
        lo, hi : float
            Band edges, in rad/s (or Hz with ``hz=True``), ``lo < hi``.
        hz : bool, optional
            Interpret ``lo`` and ``hi`` in Hz.

        Returns
        -------
        FRFBatch
            The batch on the frequencies inside the band.

        Raises
        ------
        ValueError
            If the band is empty, reversed, or holds no measured frequency.
        """
        lo, hi = float(lo), float(hi)
        if not (np.isfinite(lo) and np.isfinite(hi)) or lo >= hi:
            raise ValueError(f"band: need finite lo < hi, got ({lo}, {hi})")
        scale = _TWO_PI if hz else 1.0
        keep = (self._omega >= lo * scale) & (self._omega <= hi * scale)
        if not keep.any():
            unit = "Hz" if hz else "rad/s"
            raise ValueError(
                f"band: ({lo:g}, {hi:g}) {unit} contains no measured frequency; data covers "
                f"{self._omega[0] / scale:g}-{self._omega[-1] / scale:g} {unit}"
            )
        return self._copy_with(omega=self._omega[keep], frf=self._frf[..., keep])

    # ------------------------------------------------------------------ python-control
    def to_frd(self, p=0) -> control.FrequencyResponseData:
        """One plant as a :class:`control.FrequencyResponseData`.

        Parameters
        ----------
        p : int or str, optional
            Plant index or name (default the first).

        Returns
        -------
        control.FrequencyResponseData
            Response data with this batch's channel names, ``name`` = plant name.
        """
        k = self.plant_index(p)
        return control.frd(
            np.array(self._frf[k]),
            np.array(self._omega),
            inputs=list(self._inputs),
            outputs=list(self._outputs),
            name=self._plants[k],
        )

    @classmethod
    def from_frd(
        cls, frds: Iterable[control.FrequencyResponseData], plants: Sequence[str] | None = None
    ) -> FRFBatch:
        """Build a batch from python-control response data on a common grid.

        Parameters
        ----------
        frds : iterable of control.FrequencyResponseData
            One entry per plant, all with the same frequencies and channels.
        plants : sequence of str, optional
            Plant names; default the systems' names.

        Returns
        -------
        FRFBatch
            The batch; channel names are taken from the first system.

        Raises
        ------
        ValueError
            If the list is empty or the systems disagree in frequencies or shape.
        """
        frds = list(frds)
        if not frds:
            raise ValueError("frds: need at least one FrequencyResponseData")
        for k, sys in enumerate(frds):
            if not isinstance(sys, control.FrequencyResponseData):
                raise ValueError(
                    f"frds[{k}]: expected control.FrequencyResponseData, got {type(sys).__name__}"
                )
        omega = np.asarray(frds[0].omega, dtype=float)
        shape = frds[0].frdata.shape
        for k, sys in enumerate(frds[1:], start=1):
            if sys.frdata.shape != shape:
                raise ValueError(f"frds[{k}]: shape {sys.frdata.shape} differs from {shape}")
            if not np.array_equal(np.asarray(sys.omega, dtype=float), omega):
                raise ValueError(f"frds[{k}]: frequency grid differs from frds[0]")
        frf = np.stack([np.asarray(sys.frdata) for sys in frds])
        if plants is None:
            plants = [sys.name for sys in frds]
            if len(set(plants)) != len(plants):
                plants = None
        return cls(
            omega,
            frf,
            inputs=list(frds[0].input_labels),
            outputs=list(frds[0].output_labels),
            plants=plants,
        )

    @classmethod
    def concat(cls, batches: Iterable[FRFBatch]) -> FRFBatch:
        """Join batches measured on the same grid and channels into one.

        Parameters
        ----------
        batches : iterable of FRFBatch
            Batches with identical frequencies, channel names and measurement
            settings; plant names must stay unique.

        Returns
        -------
        FRFBatch
            All plants, in the given order.

        Raises
        ------
        ValueError
            If the list is empty or the grids or channels differ.
        """
        batches = list(batches)
        if not batches:
            raise ValueError("batches: need at least one FRFBatch")
        first = batches[0]
        for k, b in enumerate(batches[1:], start=1):
            if not np.array_equal(b.omega, first.omega):
                raise ValueError(f"batches[{k}]: frequency grid differs from batches[0]")
            if (b.inputs, b.outputs) != (first.inputs, first.outputs):
                raise ValueError(f"batches[{k}]: channels differ from batches[0]")
            if b.measurement != first.measurement:
                raise ValueError(
                    f"batches[{k}]: measurement {b.measurement} differs from batches[0]'s "
                    f"{first.measurement}"
                )
        return cls(
            first.omega,
            np.concatenate([b.frf for b in batches]),
            inputs=first.inputs,
            outputs=first.outputs,
            plants=[name for b in batches for name in b.plants],
            measurement=first.measurement,
        )

    # ------------------------------------------------------------------ I/O
    def save(self, path: str | PathLike, *, format: str | None = None) -> None:  # noqa: A002
        """Write the batch to a file, atomically (temp file, then rename).

        Parameters
        ----------
        path : str or path-like
            Destination; the format follows the suffix (``.npz``, ``.mat``, ``.csv``,
            ``.uff``/``.unv``) unless ``format`` is given.
        format : {"npz", "mat", "csv", "uff"}, optional
            Force a format.

        See Also
        --------
        ctrl_uncertain.data.formats : the file layouts.
        """
        formats.write(self, path, format=format)

    @classmethod
    def load(
        cls,
        path: str | PathLike,
        *,
        format: str | None = None,  # noqa: A002
        frequency_unit: str | None = None,
        require_unit: bool = False,
    ) -> FRFBatch:
        """Read a batch written by :meth:`save` (or by hand in the same layout).

        Parameters
        ----------
        path : str or path-like
            Source file.
        format : {"npz", "mat", "csv", "uff"}, optional
            Force a format instead of guessing from the suffix.
        frequency_unit : {"Hz", "rad/s"}, optional
            Unit of the frequencies of a file that does not store it (a ``.npz`` /
            ``.mat`` written by hand or by an older version); must agree with the
            unit of a file that does.
        require_unit : bool, optional
            Refuse a file without a stored unit unless ``frequency_unit`` is given.
            Default False: such a file is read as rad/s, with a warning when its
            grid looks like Hz.

        Returns
        -------
        FRFBatch
            The batch.

        Raises
        ------
        ValueError
            If the file is corrupt, truncated or of an unsupported version, lacks a
            required field, holds inconsistent or ambiguous data, would not fit in
            memory, or its frequency unit is unknown (see ``require_unit``); the
            message names the file.

        Warns
        -----
        UserWarning
            If a file without a stored unit is read as rad/s but looks like Hz.

        See Also
        --------
        ctrl_uncertain.data.formats : the file layouts.
        """
        fields = formats.read(
            path, format=format, frequency_unit=frequency_unit, require_unit=require_unit
        )
        try:
            return cls(**fields)
        except ValueError as exc:
            raise ValueError(f"{Path(path).name}: {exc}") from exc

    def equals(self, other: FRFBatch) -> bool:
        """Exact equality of grid, data and names.

        Parameters
        ----------
        other : FRFBatch
            Batch to compare with.

        Returns
        -------
        bool
            True when every number and name, and the measurement settings, are
            identical.
        """
        return (
            isinstance(other, FRFBatch)
            and np.array_equal(self._omega, other._omega)
            and np.array_equal(self._frf, other._frf)
            and self._inputs == other._inputs
            and self._outputs == other._outputs
            and self._plants == other._plants
            and self._measurement == other._measurement
        )


def _as_list(value) -> list:
    if isinstance(value, (str, int, np.integer)):
        return [value]
    return list(value)
