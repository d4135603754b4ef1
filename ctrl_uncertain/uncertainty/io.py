"""JSON and MATLAB export of :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace`.

JSON schema, version 1 (floats written with Python's shortest round-trip
``repr``, so a save/load round trip is bit-exact)::

    {"format": "ctrl_uncertain.UncertainStateSpace", "version": 1,
     "states": n, "outputs": ny, "inputs": nu, "dt": 0,
     "names": [...], "input_labels": [...], "output_labels": [...],
     "nominal": [[...]],        # S0 = [A B; C D], (n + ny) x (n + nu)
     "basis": [[[...]], ...],   # S_i, k x (n + ny) x (n + nu)
     "entries": [...] | null,   # labels of characterised entries (from_models)
     "ranges": {name: [lo, hi]}} # physical ranges (from_ranges); optional

The :class:`~ctrl_uncertain.uncertainty.characterize.Characterization` behind a
model built by ``from_models`` is not stored; the model itself is.

Both writers go through a temporary file in the destination folder and
:func:`os.replace`, so a crash never leaves a half-written file.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import control
import numpy as np

from ..atomic import atomic_path

__all__ = ["from_doc", "load_json", "save_json", "to_doc", "to_mat"]

FORMAT = "ctrl_uncertain.UncertainStateSpace"
VERSION = 1


def _dt_to_json(dt):
    if dt is True or dt is None:
        return dt
    return float(dt)


def to_doc(uss) -> dict:
    """The JSON document of ``uss`` (schema in the module docstring), as a dict.

    Parameters
    ----------
    uss : UncertainStateSpace
        Model to describe.

    Returns
    -------
    dict
        JSON-serialisable (finite floats, lists, strings).

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> to_doc(UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)]))["names"]
    ['delta1']
    """
    n, ny, nu = uss.shape
    nom = uss.nominal
    S0 = np.block([[nom.A, nom.B], [nom.C, nom.D]]).astype(float)
    return {
        "format": FORMAT,
        "version": VERSION,
        "states": n,
        "outputs": ny,
        "inputs": nu,
        "dt": _dt_to_json(uss.dt),
        "names": list(uss.names),
        "input_labels": list(nom.input_labels),
        "output_labels": list(nom.output_labels),
        "nominal": S0.tolist(),
        "basis": np.asarray(uss.basis, dtype=float).tolist(),
        "entries": None if uss.entries is None else list(uss.entries),
        "ranges": {name: list(rng) for name, rng in uss.ranges.items()},
    }


def save_json(uss, path) -> None:
    """Write ``uss`` as versioned JSON (schema in the module docstring).

    Parameters
    ----------
    uss : UncertainStateSpace
        Model to write.
    path : str or os.PathLike
        Destination file.

    Raises
    ------
    ValueError
        If the destination folder does not exist.

    Examples
    --------
    >>> import control, tempfile, os
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     save_json(u, os.path.join(d, "u.json"))
    """
    doc = to_doc(uss)
    text = json.dumps(doc, allow_nan=False, indent=1)

    with atomic_path(path, ".json") as tmp:
        tmp.write_text(text, encoding="utf-8")


def _reject_constant(token):
    raise ValueError(f"non-finite number {token} in JSON")


def load_json(path, cls):
    """Read a model written by :func:`save_json`.

    :meth:`UncertainStateSpace.load` calls this with its own class.

    Parameters
    ----------
    path : str or os.PathLike
        JSON file.
    cls : type
        Class to build: :class:`UncertainStateSpace` (or a subclass).

    Returns
    -------
    UncertainStateSpace
        The model, bit-identical to the saved one.

    Raises
    ------
    ValueError
        If the file is missing or unreadable, not JSON, not this format or version,
        or its arrays do not have the declared shapes.

    Examples
    --------
    >>> import control, tempfile, os
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     save_json(u, os.path.join(d, "u.json"))
    ...     v = load_json(os.path.join(d, "u.json"), UncertainStateSpace)
    >>> bool(np.array_equal(v.basis, u.basis))
    True
    """
    path = Path(os.fspath(path))
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"path: cannot read {str(path)!r} ({exc})") from exc
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except ValueError as exc:  # json.JSONDecodeError is a ValueError
        raise ValueError(f"path: {str(path)!r} is not valid JSON ({exc})") from exc
    except RecursionError as exc:
        raise ValueError(f"path: {str(path)!r} is nested too deeply to be this format") from exc
    return from_doc(doc, cls, repr(str(path)))


def from_doc(doc, cls, where: str = "the document"):
    """Build the model of a document written by :func:`to_doc`.

    Parameters
    ----------
    doc : dict
        The parsed JSON document.
    cls : type
        Class to build (``UncertainStateSpace`` or a subclass).
    where : str, optional
        What the document is, for error messages.

    Returns
    -------
    UncertainStateSpace
        The model.

    Raises
    ------
    ValueError
        If the document is not this format or version, or its content is invalid.
    """
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else type(doc).__name__
        raise ValueError(f"path: {where} is not a {FORMAT} file (format = {found!r})")
    version = doc.get("version")
    if type(version) is not int or version != VERSION:
        raise ValueError(
            f"path: {where} has unsupported {FORMAT} version {version!r} (this reader: {VERSION})"
        )
    required = ("states", "outputs", "inputs", "dt", "names", "nominal", "basis")
    missing = [key for key in required if key not in doc]
    if missing:
        raise ValueError(f"path: {where} lacks field(s) {missing}")
    try:
        n, ny, nu = (_count(doc[key], key) for key in ("states", "outputs", "inputs"))
        names = _strings(doc["names"], "names")
        shape = (n + ny, n + nu)
        S0 = np.asarray(doc["nominal"], dtype=float)
        if S0.shape != shape:
            raise ValueError(f"nominal has shape {S0.shape}, expected {shape}")
        basis = np.asarray(doc["basis"], dtype=float)
        if basis.size == 0:
            basis = basis.reshape(0, *shape)
        if basis.ndim != 3 or basis.shape[1:] != shape:
            raise ValueError(
                f"basis has shape {basis.shape}, expected (k, {shape[0]}, {shape[1]})"
            )
        dt = doc["dt"]
        if not (dt is True or dt is None or isinstance(dt, (int, float))):
            raise ValueError(f"dt = {dt!r}")
        if isinstance(dt, float) and (not math.isfinite(dt) or dt < 0):
            raise ValueError(f"dt = {dt!r}")
        if isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt == 0:
            dt = 0
        kwargs = {}
        if "input_labels" in doc and "output_labels" in doc:
            kwargs = {
                "inputs": _strings(doc["input_labels"], "input_labels"),
                "outputs": _strings(doc["output_labels"], "output_labels"),
            }
        entries = doc.get("entries")
        entries = None if entries is None else tuple(_strings(entries, "entries"))
        nominal = control.StateSpace(S0[:n, :n], S0[:n, n:], S0[n:, :n], S0[n:, n:], dt, **kwargs)
        ranges = doc.get("ranges") or {}
        if not isinstance(ranges, dict):
            raise ValueError(f"ranges = {str(ranges)[:60]!r} is not a mapping")
        ranges = {str(k): tuple(v) for k, v in ranges.items()}
        out = cls(nominal, list(basis), names=names, ranges=ranges)
    except (TypeError, ValueError, RecursionError) as exc:
        raise ValueError(f"path: {where} has invalid content ({exc})") from exc
    out.entries = entries
    return out


def _count(value, key: str) -> int:
    """A dimension: a non-negative JSON integer (not 10.7, not true)."""
    if type(value) is not int or value < 0:
        raise ValueError(f"{key} = {value!r} is not a non-negative integer")
    return value


def _strings(value, key: str) -> list[str]:
    """A JSON list of strings (a bare string is not split into characters)."""
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ValueError(f"{key} = {str(value)[:60]!r} is not a list of strings")
    return value


def _cell(strings) -> np.ndarray:
    """A 1-d object array of str: a MATLAB cell array of char row vectors."""
    out = np.empty(len(strings), dtype=object)
    out[:] = [str(x) for x in strings]
    return out


def to_mat(uss, path) -> None:
    r"""Write ``uss`` to a MATLAB ``.mat`` file (:func:`scipy.io.savemat`), with its names.

    Variables: ``A0 B0 C0 D0`` (nominal), ``S`` ((n+ny) × (n+nu) × k, ``S(:,:,i)``
    = ``S_i``), ``names`` (cell: the parameter names), ``ranges`` (k × 2: each
    parameter's range, physical for ``from_ranges`` parameters, ``[-1 1]`` for
    directions of variation), ``centres`` and ``halfwidths`` (k: ``value = centre +
    halfwidth · δ``), ``input_labels``/``output_labels`` (cells), ``blocks`` (1 × k),
    ``MA MB MC MD`` (the LFT plant of :meth:`UncertainStateSpace.lft`) with its
    ``M_inputs``/``M_outputs`` (cells: ``w[name,j]``, ``z[name,j]`` then the plant's),
    ``n ny nu dt``, ``format``, ``version``.

    Rebuild in MATLAB (Robust Control Toolbox), either by substitution::

        s = load('u.mat');  n = double(s.n);
        A = s.A0; B = s.B0; C = s.C0; D = s.D0;
        for i = 1:numel(s.names)
            p  = ureal(s.names{i}, s.centres(i), 'Range', s.ranges(i, :));
            d  = (p - s.centres(i)) / s.halfwidths(i);      % normalised, |d| <= 1
            Si = s.S(:, :, i);
            A = A + d*Si(1:n, 1:n);      B = B + d*Si(1:n, n+1:end);
            C = C + d*Si(n+1:end, 1:n);  D = D + d*Si(n+1:end, n+1:end);
        end
        usys = ss(A, B, C, D, 'InputName', s.input_labels, 'OutputName', s.output_labels);
        % discrete time: ss(A, B, C, D, s.dt, 'InputName', ...) when s.dt > 0

    or through the exact LFT (same model, minimal repetitions)::

        Delta = [];
        for i = 1:numel(s.names)
            p = ureal(s.names{i}, s.centres(i), 'Range', s.ranges(i, :));
            d = (p - s.centres(i)) / s.halfwidths(i);
            Delta = blkdiag(Delta, d*eye(double(s.blocks(i))));
        end
        M = ss(s.MA, s.MB, s.MC, s.MD, 'InputName', s.M_inputs, 'OutputName', s.M_outputs);
        usys2 = lft(Delta, M);   % Delta closes the first sum(blocks) I/Os: F_u(M, Delta)

    Parameters
    ----------
    uss : UncertainStateSpace
        Model to write.
    path : str or os.PathLike
        Destination file.

    Raises
    ------
    ValueError
        If the destination folder does not exist.

    Examples
    --------
    >>> import control, tempfile, os
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     to_mat(u, os.path.join(d, "u.mat"))
    """
    from scipy.io import savemat

    M, blocks = uss.lft()
    nom = uss.nominal
    n, ny, nu = uss.shape
    dt = uss.dt
    k = uss.n_params
    ranges = np.array([uss.ranges.get(nm, (-1.0, 1.0)) for nm in uss.names]).reshape(k, 2)
    content = {
        "format": FORMAT,
        "version": float(VERSION),
        "A0": nom.A,
        "B0": nom.B,
        "C0": nom.C,
        "D0": nom.D,
        "S": np.moveaxis(np.asarray(uss.basis, dtype=float), 0, 2),
        "names": _cell(uss.names),
        "ranges": ranges,
        "centres": ranges.mean(axis=1).reshape(1, -1),
        "halfwidths": (0.5 * (ranges[:, 1] - ranges[:, 0])).reshape(1, -1),
        "input_labels": _cell(nom.input_labels),
        "output_labels": _cell(nom.output_labels),
        "blocks": np.asarray(blocks, dtype=float).reshape(1, -1),
        "MA": M.A,
        "MB": M.B,
        "MC": M.C,
        "MD": M.D,
        "M_inputs": _cell(M.input_labels),
        "M_outputs": _cell(M.output_labels),
        "n": float(n),
        "ny": float(ny),
        "nu": float(nu),
        "dt": -1.0 if dt is True else (0.0 if dt is None else float(dt)),
    }

    with atomic_path(path, ".mat") as tmp:
        savemat(tmp, content, oned_as="row")
