"""Mode specifications: which modes to fit, in which band, on which channels (paper §II).

The paper leaves two decisions to the designer: which modes are identified (§II.B) and
which of them are shared by several FRFs, so that data fusion gives them one common ωn and
ζ (§III.A). A :class:`ModeSpec` records both for one mode: a frequency band (rad/s) that
must hold the mode's peak for *every* plant of the batch (``notes/findings.md``, "Across a
batch"), and the (output, input) channels in which the mode is seen. :func:`check_modes`
validates a list of them against a batch before any fit; :func:`load_modes` /
:func:`save_modes` read and write it, :func:`modes_table` prints it. A first draft is
proposed from the data by :func:`~ctrl_uncertain.modal.suggest.suggest_modes`.

Mode file layout (TOML)::

    unit = "Hz"                  # "Hz" or "rad/s" (default "rad/s"); applies to all bands

    [[mode]]                     # one table per mode
    name = "rigid"
    band = [100, 1500]
    channels = [["y", "vcm"]]
    kind = "rigid"               # optional: "resonant" (default) or "rigid"

    [[mode]]
    name = "torsion1"
    band = [5600, 6600]
    channels = [["y", "vcm"], ["y", "pzt"]]   # (output, input): names or 0-based indices

    [[mode]]
    name = "stiff"
    band = [5000, 8000]          # where its image appears in sampled data
    channels = [["y", "pzt"]]
    alias = 1                    # optional: image of a mode above Nyquist (ModeSpec.alias)

Keys other than these are errors (a typo must not be ignored silently).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validation import check_positive_int
from ..atomic import atomic_write
from ..data.frf import FRFBatch

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["ModeSpec", "check_modes", "load_modes", "save_modes", "modes_table"]

_TWO_PI = 2.0 * np.pi
_KINDS = ("resonant", "rigid")
_UNITS = {"hz": _TWO_PI, "rad/s": 1.0}
_MODE_KEYS = ("name", "band", "channels", "kind", "alias")


def _is_index(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def _seq(value) -> bool:
    return isinstance(value, (Sequence, np.ndarray)) and not isinstance(value, (str, bytes))


def _hz(band) -> str:
    return f"{band[0] / _TWO_PI:.6g}-{band[1] / _TWO_PI:.6g} Hz"


def _check_batch(batch) -> None:
    if not isinstance(batch, FRFBatch):
        raise ValueError(f"batch: expected an FRFBatch, got {type(batch).__name__}")


def _mode_list(modes) -> list[ModeSpec]:
    """Validate a non-empty list of ModeSpec."""
    if isinstance(modes, ModeSpec) or not isinstance(modes, Iterable):
        raise ValueError(f"modes: expected a list of ModeSpec, got {type(modes).__name__}")
    modes = list(modes)
    if not modes:
        raise ValueError("modes: the list is empty")
    for k, m in enumerate(modes):
        if not isinstance(m, ModeSpec):
            raise ValueError(f"modes[{k}]: expected a ModeSpec, got {type(m).__name__}")
    return modes


@dataclass(frozen=True)
class ModeSpec:
    """One mode to identify: its band and the channels that show it.

    Parameters
    ----------
    name : str
        Non-empty mode name, unique within a mode list.
    band : tuple of float
        ``(lo, hi)`` in rad/s with ``0 <= lo < hi`` finite; ``lo = 0`` only for a rigid mode.
        The band must hold the mode's peak for every plant of the batch.
    channels : sequence of (output, input)
        Non-empty; each entry a pair of names or 0-based indices. Several channels mark a
        mode for data fusion (common ωn, ζ; own b0 per channel, paper eqs. 7-10).
    kind : {"resonant", "rigid"}, optional
        ``b0 / (s² + 2ζωn s + ωn²)`` or the rigid-body ``b0 / s²``.
    alias : int, optional
        0 (default): an ordinary mode, its natural frequency inside the band. ``n >= 1``
        (sampled data only, ``batch.measurement.sample_time`` set): the band holds the
        image of a continuous mode above the Nyquist frequency of the hold, whose damped
        frequency lies in ``(n π/h, (n + 1) π/h)`` (h the hold time): the mode is fitted
        and exported as that continuous mode (eq. A1 of
        :mod:`ctrl_uncertain.modal_sum`).

    Raises
    ------
    ValueError
        If any field is invalid; the message names the mode.

    Examples
    --------
    >>> from ctrl_uncertain.modal.spec import ModeSpec
    >>> m = ModeSpec("sway", band=(2 * 3.1416 * 14e3, 2 * 3.1416 * 15.7e3),
    ...              channels=[("y", "vcm"), ("y", "pzt")])
    >>> [round(f) for f in m.band_hz], m.kind
    ([14000, 15700], 'resonant')
    """

    name: str
    band: tuple[float, float]
    channels: tuple[tuple[str | int, str | int], ...]
    kind: str = "resonant"
    alias: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise ValueError(f"mode name: expected a non-empty string, got {self.name!r}")
        who = f"mode {self.name!r}"
        if self.kind not in _KINDS:
            raise ValueError(f"{who}: kind must be one of {_KINDS}, got {self.kind!r}")
        band = self.band
        if not (_seq(band) and len(band) == 2 and all(_is_number(b) for b in band)):
            raise ValueError(f"{who}: band must be a pair of numbers (lo, hi), got {band!r}")
        lo, hi = float(band[0]), float(band[1])
        if not (math.isfinite(lo) and math.isfinite(hi)) or not 0.0 <= lo < hi:
            raise ValueError(f"{who}: band must satisfy 0 <= lo < hi, finite; got {band!r}")
        if lo == 0.0 and self.kind != "rigid":
            raise ValueError(f"{who}: band starts at 0, allowed only for a rigid mode")
        if not _is_index(self.alias) or self.alias < 0:
            raise ValueError(f"{who}: alias must be an integer >= 0, got {self.alias!r}")
        if self.alias and self.kind != "resonant":
            raise ValueError(f"{who}: only a resonant mode can be an alias")
        object.__setattr__(self, "alias", int(self.alias))
        chans = self.channels
        if not _seq(chans) or len(chans) == 0:
            raise ValueError(f"{who}: channels must be a non-empty list of pairs, got {chans!r}")
        for k, ch in enumerate(chans):
            if not (
                _seq(ch) and len(ch) == 2 and all(isinstance(c, str) or _is_index(c) for c in ch)
            ):
                raise ValueError(
                    f"{who}: channels[{k}] must be (output, input) names or indices, got {ch!r}"
                )
        pairs = tuple(tuple(c if isinstance(c, str) else int(c) for c in ch) for ch in chans)
        if len(set(pairs)) != len(pairs):
            raise ValueError(f"{who}: channels repeated in {pairs}")
        object.__setattr__(self, "band", (lo, hi))
        object.__setattr__(self, "channels", pairs)

    @property
    def band_hz(self) -> tuple[float, float]:
        """The band in Hz, ``(lo, hi)``."""
        return (self.band[0] / _TWO_PI, self.band[1] / _TWO_PI)

    def resolve(self, batch: FRFBatch) -> tuple[tuple[int, int], ...]:
        """Channel indices ``(i, j)`` in ``batch`` for each of the mode's channels.

        Parameters
        ----------
        batch : FRFBatch
            The batch whose output and input names resolve the channels.

        Returns
        -------
        tuple of tuple of int
            ``((output_index, input_index), ...)`` in the order of :attr:`channels`.

        Raises
        ------
        ValueError
            If a channel is unknown in ``batch`` or two entries are the same channel.

        Examples
        --------
        >>> import ctrl_uncertain as cu
        >>> from ctrl_uncertain.modal.spec import ModeSpec
        >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=2)
        >>> ModeSpec("m", (3.7e4, 3.9e4), [("y", "pzt"), (0, 0)]).resolve(batch)
        ((0, 1), (0, 0))
        """
        _check_batch(batch)
        out = []
        for ch in self.channels:
            try:
                out.append(batch.channel_index(*ch))
            except ValueError as exc:
                raise ValueError(f"mode {self.name!r}: channel {ch!r}: {exc}") from exc
        if len(set(out)) != len(out):
            raise ValueError(f"mode {self.name!r}: channels {self.channels} repeat a channel")
        return tuple(out)


def check_modes(
    modes: Iterable[ModeSpec], batch: FRFBatch, *, min_points: int = 8
) -> list[tuple[ModeSpec, tuple[tuple[int, int], ...]]]:
    """Validate a mode list against a batch before any fit.

    Checks, reporting every problem at once: duplicate names; unknown channels; a band
    entirely outside the measured range (a band partly outside is clipped to it); fewer than
    ``min_points`` measured frequencies in the (clipped) band; two resonant modes sharing a
    channel whose bands overlap (touching is allowed); more than one rigid mode on a channel;
    an aliased mode (``alias >= 1``) on data without a sample time.
    Whether a band really holds a resonance is left to the circle fit.

    Parameters
    ----------
    modes : iterable of ModeSpec
        The modes, in any order.
    batch : FRFBatch
        The measured batch.
    min_points : int, optional
        Fewest measured frequencies a band must hold.

    Returns
    -------
    list of (ModeSpec, tuple of (int, int))
        Each mode with its band clipped to the data range, and its channel indices.

    Raises
    ------
    ValueError
        Naming every offending mode, or the argument if ``modes``, ``batch`` or
        ``min_points`` is invalid.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> from ctrl_uncertain.modal.spec import ModeSpec, check_modes
    >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=2)
    >>> [(m.name, ch) for m, ch in check_modes([ModeSpec("m", (3.7e4, 3.9e4), [(0, 1)])], batch)]
    [('m', ((0, 1),))]
    """
    _check_batch(batch)
    min_points = check_positive_int(min_points, "min_points")
    modes = _mode_list(modes)
    names = [m.name for m in modes]
    problems = [
        f"mode {n!r}: name used {names.count(n)} times"
        for n in sorted(set(names))
        if names.count(n) > 1
    ]
    omega = batch.omega
    w0, w1 = float(omega[0]), float(omega[-1])
    out = []
    for m in modes:
        try:
            chans = m.resolve(batch)
        except ValueError as exc:
            problems.append(str(exc))
            continue
        lo, hi = m.band
        clipped = (max(lo, w0), min(hi, w1))
        n_in = int(np.count_nonzero((omega >= clipped[0]) & (omega <= clipped[1])))
        if hi < w0 or lo > w1:
            problems.append(
                f"mode {m.name!r}: band {_hz(m.band)} outside the data {_hz((w0, w1))}"
            )
        elif m.alias and (batch.measurement is None or not batch.measurement.sampled):
            problems.append(
                f"mode {m.name!r}: alias={m.alias} needs sampled data "
                "(batch.measurement with a sample_time)"
            )
        elif n_in < min_points:
            problems.append(
                f"mode {m.name!r}: band holds {n_in} measured frequencies, need "
                f"at least min_points={min_points}"
            )
        else:
            out.append((m if clipped == (lo, hi) else dataclasses.replace(m, band=clipped), chans))
    for a, (ma, ca) in enumerate(out):
        for mb, cb in out[a + 1 :]:
            shared = sorted(set(ca) & set(cb))
            if not shared or ma.name == mb.name:
                continue
            where = ", ".join(f"{batch.outputs[i]}/{batch.inputs[j]}" for i, j in shared)
            if ma.kind == mb.kind == "rigid":
                problems.append(f"modes {ma.name!r} and {mb.name!r}: two rigid modes on {where}")
            elif ma.kind == mb.kind and ma.band[0] < mb.band[1] and mb.band[0] < ma.band[1]:
                problems.append(
                    f"modes {ma.name!r} and {mb.name!r}: bands overlap on {where} "
                    f"({_hz(ma.band)} and {_hz(mb.band)})"
                )
    if problems:
        raise ValueError(f"modes: {len(problems)} problem(s): " + "; ".join(problems))
    return out


# --------------------------------------------------------------------------- TOML files


def load_modes(path: str | os.PathLike) -> list[ModeSpec]:
    """Read a mode list from a TOML file.

    The file holds an optional top-level ``unit`` (``"Hz"`` or ``"rad/s"``, default
    ``"rad/s"``, applied to every band) and one ``[[mode]]`` table per mode with keys
    ``name`` (string), ``band`` (``[lo, hi]``), ``channels`` (list of ``[output, input]``,
    names or 0-based indices) and optionally ``kind`` (``"resonant"`` or ``"rigid"``) and
    ``alias`` (an integer, :attr:`ModeSpec.alias`)::

        unit = "Hz"
        [[mode]]
        name = "torsion1"
        band = [5600, 6600]
        channels = [["y", "vcm"], ["y", "pzt"]]
        kind = "resonant"

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    list of ModeSpec
        The modes in file order, bands in rad/s.

    Raises
    ------
    ValueError
        Naming the file (and the mode's index, name and key) if the file is missing or not
        valid TOML, a key is missing, unknown or of the wrong type, or the unit is unknown.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from ctrl_uncertain.modal.spec import load_modes
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "m.toml"
    >>> _ = f.write_text('unit = "Hz"\\n[[mode]]\\nname = "a"\\nband = [1, 2]\\n'
    ...                  'channels = [["y", "u"]]\\n')
    >>> [round(b, 3) for b in load_modes(f)[0].band]
    [6.283, 12.566]
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise ValueError(f"{path}: no such mode file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read mode file ({exc})") from exc
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path}: invalid TOML ({exc})") from exc
    unknown = sorted(set(doc) - {"unit", "mode"})
    if unknown:
        raise ValueError(f"{path}: unknown top-level key(s) {unknown}; allowed: unit, mode")
    unit = doc.get("unit", "rad/s")
    if not isinstance(unit, str) or unit.lower() not in _UNITS:
        raise ValueError(f"{path}: key 'unit' must be 'Hz' or 'rad/s', got {unit!r}")
    scale = _UNITS[unit.lower()]
    tables = doc.get("mode")
    if not isinstance(tables, list) or not tables:
        raise ValueError(f"{path}: no [[mode]] tables")
    modes = []
    for k, table in enumerate(tables):
        label = f"{path}: mode[{k}]"
        if not isinstance(table, dict):
            raise ValueError(f"{label}: expected a table")
        if isinstance(table.get("name"), str) and table["name"].strip():
            label += f" ({table['name']!r})"
        bad = sorted(set(table) - set(_MODE_KEYS))
        if bad:
            raise ValueError(f"{label}: unknown key(s) {bad}; allowed: {list(_MODE_KEYS)}")
        for key in ("name", "band", "channels"):
            if key not in table:
                raise ValueError(f"{label}: missing key {key!r}")
        band = table["band"]
        if not (isinstance(band, list) and len(band) == 2 and all(map(_is_number, band))):
            raise ValueError(f"{label}: key 'band' must be [lo, hi] numbers, got {band!r}")
        for key in ("name", "kind"):
            if not isinstance(table.get(key, ""), str):
                raise ValueError(f"{label}: key {key!r} must be a string, got {table[key]!r}")
        if not _is_index(table.get("alias", 0)):
            raise ValueError(f"{label}: key 'alias' must be an integer, got {table['alias']!r}")
        if not isinstance(table["channels"], list):
            raise ValueError(f"{label}: key 'channels' must be a list, got {table['channels']!r}")
        try:
            band = (band[0] * scale, band[1] * scale)
            kind = table.get("kind", "resonant")
            alias = table.get("alias", 0)
            modes.append(ModeSpec(table["name"], band, table["channels"], kind, alias))
        except ValueError as exc:
            raise ValueError(f"{label}: {exc}") from exc
    return modes


def _toml_value(value) -> str:
    if isinstance(value, str):
        return json.dumps(value)  # JSON string escapes are valid TOML basic strings
    if isinstance(value, float):
        return repr(value)
    return str(int(value))


def save_modes(modes: Iterable[ModeSpec], path: str | os.PathLike, unit: str = "Hz") -> Path:
    """Write a mode list in the layout :func:`load_modes` reads (atomically).

    Parameters
    ----------
    modes : iterable of ModeSpec
        The modes.
    path : str or os.PathLike
        Destination; written to a temporary file in the same folder, then renamed.
    unit : {"Hz", "rad/s"}, optional
        Unit of the bands in the file.

    Returns
    -------
    pathlib.Path
        The file written.

    Raises
    ------
    ValueError
        If ``modes`` is empty or holds something else than ModeSpec, ``unit`` is unknown,
        or the file cannot be written (the message names it).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from ctrl_uncertain.modal.spec import ModeSpec, load_modes, save_modes
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "m.toml"
    >>> m = ModeSpec("a", (100.0, 200.0), [("y", "u")])
    >>> load_modes(save_modes([m], f))[0].channels
    (('y', 'u'),)
    """
    if not isinstance(unit, str) or unit.lower() not in _UNITS:
        raise ValueError(f"unit: must be 'Hz' or 'rad/s', got {unit!r}")
    modes = _mode_list(modes)
    scale = _UNITS[unit.lower()]
    unit = "Hz" if unit.lower() == "hz" else "rad/s"
    lines = ["# ctrl_uncertain mode list (see ctrl_uncertain.modal.spec)", f'unit = "{unit}"']
    for m in modes:
        band = ", ".join(_toml_value(b / scale) for b in m.band)
        chans = ", ".join(f"[{_toml_value(o)}, {_toml_value(i)}]" for o, i in m.channels)
        lines.append(
            f"\n[[mode]]\nname = {_toml_value(m.name)}\nband = [{band}]\n"
            f"channels = [{chans}]\nkind = {_toml_value(m.kind)}"
            + (f"\nalias = {m.alias}" if m.alias else "")
        )
    path = Path(path)
    try:  # temp file + rename, with the umask's permissions (mkstemp alone gives 0600)
        with atomic_write(path, "w", encoding="utf-8") as (fh, _):
            fh.write("\n".join(lines) + "\n")
    except (OSError, ValueError) as exc:  # ValueError: the folder does not exist
        raise ValueError(f"{path}: cannot write the mode file ({exc})") from exc
    return path


def modes_table(modes: Iterable[ModeSpec]) -> str:
    """A fixed-width table of a mode list: name, kind, band in Hz, channels.

    Parameters
    ----------
    modes : iterable of ModeSpec
        The modes, printed in the order given.

    Returns
    -------
    str
        One header line and one line per mode, no trailing newline.

    Raises
    ------
    ValueError
        If an entry is not a ModeSpec.

    Examples
    --------
    >>> from ctrl_uncertain.modal.spec import ModeSpec, modes_table
    >>> print(modes_table([ModeSpec("a", (6283.2, 12566.4), [("y", "u")])]))
    name  kind      band [Hz]          channels
    a     resonant  1000.00 - 2000.00  y/u
    """
    rows = [("name", "kind", "band [Hz]", "channels")]
    for k, m in enumerate(modes):
        if not isinstance(m, ModeSpec):
            raise ValueError(f"modes[{k}]: expected a ModeSpec, got {type(m).__name__}")
        lo, hi = m.band_hz
        chans = ", ".join(f"{o}/{i}" for o, i in m.channels)
        kind = m.kind if not m.alias else f"alias {m.alias}"
        rows.append((m.name, kind, f"{lo:.2f} - {hi:.2f}", chans))
    widths = [max(len(r[c]) for r in rows) for c in range(3)]
    return "\n".join(
        "  ".join(r[c].ljust(widths[c]) for c in range(3)) + "  " + r[3] for r in rows
    )
