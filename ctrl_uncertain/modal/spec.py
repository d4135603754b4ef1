"""Mode specifications: which modes to fit, in which band, on which channels (paper §II).

The paper leaves two decisions to the designer: which modes are identified (§II.B) and
which of them are shared by several FRFs, so that data fusion gives them one common ωn and
ζ (§III.A). A :class:`ModeSpec` records both for one mode: a frequency band (rad/s) that
must hold the mode's peak for *every* plant of the batch (``notes/findings.md``, "Across a
batch"), and the (output, input) channels in which the mode is seen. :func:`check_modes`
validates a list of them against a batch before any fit; :func:`suggest_modes` proposes a
first draft from the data; :func:`load_modes` / :func:`save_modes` read and write it.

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

Keys other than these are errors (a typo must not be ignored silently).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import tempfile
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.signal import find_peaks

from .._validation import check_positive_int
from ..frf import FRFBatch

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = ["ModeSpec", "check_modes", "load_modes", "save_modes", "suggest_modes", "modes_table"]

_TWO_PI = 2.0 * np.pi
_KINDS = ("resonant", "rigid")
_UNITS = {"hz": _TWO_PI, "rad/s": 1.0}
_MODE_KEYS = ("name", "band", "channels", "kind")
_SMOOTH = 0.003  # relative width of the light moving-average smoothing (log frequency)
_WINDOW = 0.15  # prominence is measured against the trend within ±15 % of the peak
_HALF_WIDTHS = 2.0  # a plant's band: its peak ± this many half-power half-widths
_SECONDARY = 1.0 / 3.0  # fraction of `prominence` confirming a mode in another channel
_BASES = ("left_bases", "right_bases", "prominences")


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
    channel whose bands overlap (touching is allowed); more than one rigid mode on a channel.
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
    names or 0-based indices) and optionally ``kind`` (``"resonant"`` or ``"rigid"``)::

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
        if not isinstance(table["channels"], list):
            raise ValueError(f"{label}: key 'channels' must be a list, got {table['channels']!r}")
        try:
            band = (band[0] * scale, band[1] * scale)
            kind = table.get("kind", "resonant")
            modes.append(ModeSpec(table["name"], band, table["channels"], kind))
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
        )
    path, tmp = Path(path), None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write("\n".join(lines) + "\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise ValueError(f"{path}: cannot write the mode file ({exc})") from exc
        raise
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
        rows.append((m.name, m.kind, f"{lo:.2f} - {hi:.2f}", chans))
    widths = [max(len(r[c]) for r in rows) for c in range(3)]
    return "\n".join(
        "  ".join(r[c].ljust(widths[c]) for c in range(3)) + "  " + r[3] for r in rows
    )


# --------------------------------------------------------------------------- suggestions
def _log_curves(batch: FRFBatch, chans) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dB magnitudes ``(P, C, L)``, and the same lightly smoothed on an even log-ω grid ``u``
    about as fine as the data's finest step (at most 4x as many points)."""
    logw = np.log(batch.omega)
    n = np.clip(np.ceil((logw[-1] - logw[0]) / np.diff(logw).min()) + 1, logw.size, 4 * logw.size)
    u = np.linspace(logw[0], logw[-1], int(n))
    mag = np.abs(np.stack([batch.frf[:, i, j] for i, j in chans], axis=1))
    mag_db = 20.0 * np.log10(np.maximum(mag, 1e-300))
    idx = np.clip(np.searchsorted(logw, u, side="right") - 1, 0, logw.size - 2)
    t = (u - logw[idx]) / (logw[idx + 1] - logw[idx])
    curves = mag_db[..., idx] * (1.0 - t) + mag_db[..., idx + 1] * t
    width = max(1, int(round(_SMOOTH / (u[1] - u[0]))) | 1)
    return mag_db, u, uniform_filter1d(curves, width, axis=-1, mode="nearest")


def _plant_peaks(curves: np.ndarray, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Each plant's peak index in ``[a, b]`` and its half-power half-width (grid steps)."""
    seg = curves[:, a : b + 1]
    pos = np.arange(a, b + 1)
    ip = a + np.argmax(seg, axis=1)
    below = seg < (seg.max(axis=1) - 10.0 * np.log10(2.0))[:, None]
    left = np.where(below & (pos < ip[:, None]), pos, -1).max(axis=1)
    right = np.where(below & (pos > ip[:, None]), pos, b + 1).min(axis=1)
    has_l, has_r = left >= 0, right <= b
    dl, dr = (ip - left).astype(float), (right - ip).astype(float)
    h = np.where(has_l & has_r, 0.5 * (dl + dr), np.where(has_l, dl, dr))
    h = np.where(has_l | has_r, h, 0.25 * (b - a))
    return ip, np.maximum(h, 2.0)


def _names(batch: FRFBatch, chans, which) -> list[tuple[str, str]]:
    return [(batch.outputs[chans[c][0]], batch.inputs[chans[c][1]]) for c in sorted(which)]


def _low_slope(omega: np.ndarray, mag_db: np.ndarray, w_hi: float) -> tuple[float, float]:
    """Slope (dB/decade) of ``mag_db`` below ``w_hi`` and the top of the range where it
    stays within 1 dB of that line; slope NaN if too few points or not a straight line."""
    sel = omega <= w_hi
    if np.count_nonzero(sel) < 5 or omega[sel][-1] < 1.5 * omega[0]:
        return math.nan, math.nan
    x = np.log10(omega)
    coef = np.polyfit(x[sel], mag_db[sel], 1)
    dev = np.abs(np.polyval(coef, x) - mag_db)
    if np.sqrt(np.mean(dev[sel] ** 2)) > 1.5:
        return math.nan, math.nan
    off = np.flatnonzero((dev > 1.0) & ~sel)
    return float(coef[0]), float(omega[off[0] - 1] if off.size else omega[-1])


def suggest_modes(
    batch: FRFBatch,
    *,
    max_modes: int | None = None,
    prominence: float = 3.0,
    min_separation: float = 0.02,
    channels: Sequence[tuple[str | int, str | int]] | None = None,
    rigid_fraction: float = 0.3,
) -> list[ModeSpec]:
    """Propose a first mode list from the data, for the designer to edit.

    Per channel, the dB magnitude is averaged over the plants (on an even log-frequency
    grid, lightly smoothed) and its peaks found with :func:`scipy.signal.find_peaks`: a peak
    counts if it stands ``prominence`` dB above the trend within ±15 % of its frequency.
    Each plant's own peak is then located near the average peak; the band is the union over
    plants of peak ± 2 half-power half-widths, kept between the average curve's neighbouring
    minima, so it holds every plant's peak (``notes/findings.md``, "Across a batch"). Peaks
    of several channels that lie in each other's band become one mode on all of them (data
    fusion, paper §III.A); a weaker channel is also listed when most plants show a peak of
    at least ``prominence / 3`` dB within a half-power half-width of their own peak in the
    strongest channel. Overlapping bands of modes sharing a channel are split between the
    two groups of plant peaks. A rigid-body mode is proposed on the channels whose
    low-frequency magnitude (lowest decade, at most the lowest 10 % of the range, below half
    the first resonance) falls at -40 ± 6 dB/decade; its band runs from the lowest frequency
    to ``rigid_fraction`` times the first resonance, or to where the magnitude leaves that
    line by 1 dB if lower.

    Parameters
    ----------
    batch : FRFBatch
        The measured batch (at least 16 frequencies).
    max_modes : int, optional
        Keep at most this many resonant modes, the most prominent ones (the rigid-body mode
        is not counted). Default: all.
    prominence : float, optional
        Least prominence of an average peak, in dB.
    min_separation : float, optional
        Least relative distance between two peaks of one channel; the lower peak of a
        closer pair is dropped.
    channels : sequence of (output, input), optional
        Channels to search, by name or index. Default: every channel.
    rigid_fraction : float, optional
        Top of the rigid-body band as a fraction of the first resonance, in (0, 1).

    Returns
    -------
    list of ModeSpec
        ``"rigid"`` (if found) then ``"mode1"``, ``"mode2"``, ... by increasing frequency;
        channels named as in ``batch``.

    Raises
    ------
    ValueError
        If an argument is invalid (the message names it).

    Warns
    -----
    UserWarning
        If most plants show two peaks where the average shows one (batch spread larger than
        the modes' spacing), if two bands cannot each hold all their plants' peaks, or if
        there is no room for a rigid-body band below the first resonance.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> from ctrl_uncertain.modal.spec import suggest_modes
    >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=5)
    >>> [(m.name, len(m.channels)) for m in suggest_modes(batch)]
    [('rigid', 1), ('mode1', 1), ('mode2', 2), ('mode3', 2), ('mode4', 2)]
    """
    _check_batch(batch)
    if batch.n_freq < 16:
        raise ValueError(f"batch: need at least 16 frequencies, got {batch.n_freq}")
    if max_modes is not None:
        max_modes = check_positive_int(max_modes, "max_modes")
    for value, name, ok in (
        (prominence, "prominence", lambda v: v > 0),
        (min_separation, "min_separation", lambda v: 0 <= v < 1),
        (rigid_fraction, "rigid_fraction", lambda v: 0 < v < 1),
    ):
        if not _is_number(value):
            raise ValueError(f"{name}: expected a number, got {value!r}")
        if not (math.isfinite(value) and ok(value)):
            raise ValueError(f"{name}: out of range, got {value!r}")
    if channels is None:
        chans = [(i, j) for i in range(batch.n_outputs) for j in range(batch.n_inputs)]
    else:
        if not _seq(channels):
            raise ValueError(f"channels: expected a list of (output, input), got {channels!r}")
        chans = []
        for k, ch in enumerate(channels):
            if not _seq(ch) or len(ch) != 2:
                raise ValueError(f"channels[{k}]: expected (output, input), got {ch!r}")
            try:
                chans.append(batch.channel_index(*ch))
            except ValueError as exc:
                raise ValueError(f"channels[{k}]: {exc}") from exc
        if not chans or len(set(chans)) != len(chans):
            raise ValueError(f"channels: need distinct channels, got {channels!r}")

    omega, n_pl, w0 = batch.omega, batch.n_plants, batch.omega[0]
    mag_db, u, curves = _log_curves(batch, chans)
    step = u[1] - u[0]
    wlen = 2 * int(round(np.log1p(_WINDOW) / step)) + 1
    dist = max(1, int(round(np.log1p(min_separation) / step)))

    clusters: list[dict] = []  # one per mode; indices into the log grid u
    for c in range(len(chans)):  # peaks of the batch average, then each plant's own peak
        pk, pr = find_peaks(curves[:, c].mean(0), prominence=prominence, wlen=wlen, distance=dist)
        for p, a, b, prom in zip(pk, *(pr[k] for k in _BASES), strict=True):
            ip, h = _plant_peaks(curves[:, c], int(a), int(b))
            lo = max(a, int(np.floor(np.min(ip - _HALF_WIDTHS * h))))
            hi = min(b, int(np.ceil(np.max(ip + _HALF_WIDTHS * h))))
            d = dict(
                ch={c}, peak=p, prom=prom, lo=lo, hi=hi, ip=ip, h=h, allp=[ip], win={c: (a, b)}
            )
            for cl in clusters:  # same frequency in another channel: one fused mode
                if not d["ch"] & cl["ch"] and lo <= cl["peak"] <= hi and cl["lo"] <= p <= cl["hi"]:
                    if prom > cl["prom"]:
                        cl.update(peak=p, prom=prom, ip=ip, h=h)
                    cl.update(lo=min(cl["lo"], lo), hi=max(cl["hi"], hi))
                    cl["ch"] |= d["ch"]
                    cl["allp"].append(ip)
                    cl["win"].update(d["win"])
                    break
            else:
                clusters.append(d)
    plant_pk = [
        [
            find_peaks(curves[p, c], prominence=_SECONDARY * prominence, wlen=wlen)
            for p in range(n_pl)
        ]
        for c in range(len(chans))
    ]
    for cl in clusters:
        # list a weaker channel where most plants peak next to their own strongest-channel peak
        for c in set(range(len(chans))) - cl["ch"]:
            if any(c in o["ch"] and o["lo"] < cl["hi"] and cl["lo"] < o["hi"] for o in clusters):
                continue
            gap = [
                np.abs(plant_pk[c][p][0] - cl["ip"][p]).min(initial=u.size) for p in range(n_pl)
            ]
            if 2 * np.count_nonzero(np.array(gap) <= cl["h"]) >= n_pl:
                cl["ch"].add(c)
        for c in cl["ch"]:
            a, b = cl["win"].get(c, (cl["lo"], cl["hi"]))
            many = [
                np.count_nonzero((k >= a) & (k <= b) & (r["prominences"] >= prominence)) > 1
                for k, r in plant_pk[c]
            ]
            if 2 * sum(many) > n_pl:
                warnings.warn(
                    f"suggest_modes: on {_names(batch, chans, [c])[0]}, most plants show two or "
                    f"more peaks near {np.exp(u[cl['peak']]):.6g} rad/s, which the batch spread "
                    "blurs into one average peak; split that band by hand",
                    stacklevel=2,
                )
    if max_modes is not None:
        clusters = sorted(clusters, key=lambda cl: -cl["prom"])[:max_modes]
    clusters.sort(key=lambda cl: cl["peak"])
    for k, cl in enumerate(clusters):
        cl["pk"] = np.concatenate(cl["allp"])
        if k and cl["lo"] < clusters[k - 1]["hi"] and cl["ch"] & clusters[k - 1]["ch"]:
            left, lp, rp = clusters[k - 1], clusters[k - 1]["pk"].max(), cl["pk"].min()
            cut = (left["hi"] + cl["lo"]) // 2
            left["hi"] = cl["lo"] = (lp + rp) // 2 if lp < rp and not lp < cut < rp else cut
    for k, cl in enumerate(clusters, start=1):
        if cl["pk"].min() < cl["lo"] or cl["pk"].max() > cl["hi"]:
            warnings.warn(
                f"suggest_modes: mode{k} is too close to a neighbour for its band to hold "
                "every plant's peak; re-centre the band per plant",
                stacklevel=2,
            )

    out = []  # rigid-body mode: -40 dB/decade at the bottom of the range
    rigid, first, line_top = set(), np.inf, np.inf
    for c in range(len(chans)):
        w_res = min(
            (np.exp(u[cl["pk"].min()]) for cl in clusters if c in cl["ch"]), default=np.inf
        )
        w_fit = min(10.0 * w0, w0 + 0.1 * (omega[-1] - w0), 0.5 * w_res)
        slope, w_line = _low_slope(omega, mag_db[:, c].mean(axis=0), w_fit)
        if abs(slope + 40.0) <= 6.0:
            rigid.add(c)
            first, line_top = min(first, w_res), min(line_top, w_line)
    top = min(rigid_fraction * first, line_top)
    if rigid and top > 1.2 * w0:
        out.append(
            ModeSpec("rigid", (float(w0), float(top)), _names(batch, chans, rigid), "rigid")
        )
    elif rigid:
        warnings.warn(
            "suggest_modes: no room below the first resonance for a rigid-body band", stacklevel=2
        )
    for k, cl in enumerate(clusters, start=1):
        band = (max(np.exp(u[cl["lo"]]), w0), min(np.exp(u[cl["hi"]]), omega[-1]))
        out.append(ModeSpec(f"mode{k}", tuple(map(float, band)), _names(batch, chans, cl["ch"])))
    return out
