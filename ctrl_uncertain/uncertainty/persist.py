"""Results that can be kept: a versioned JSON round trip of dataclass results.

python-control's ``StateSpace`` does not pickle, and a ten-minute design must survive
the session, so every result class of the package (characterisations, the uncertain
model's analyses and designs) is written by :func:`save_result` and read back by
:func:`load_result`, bit-exact: floats are written with Python's shortest round-trip
``repr`` (``inf``/``nan`` as tagged strings), arrays with their dtype and shape.

Schema, version 1::

    {"format": "ctrl_uncertain.result", "version": 1, "type": "RobustH2Result",
     "content": VALUE}

with ``VALUE`` one of: a JSON scalar; ``{"__float__": "inf" | "-inf" | "nan"}``;
``{"__ndarray__": [...], "dtype": ..., "shape": [...]}`` (complex arrays as
``[real, imag]``); ``{"__tuple__": [...]}``; ``{"__dict__": [[key, value], ...]}``;
``{"__statespace__": {"A", "B", "C", "D", "dt", "inputs", "outputs", "name"}, "sign"?}``
(a :class:`~ctrl_uncertain.robust.controller.Controller` adds its sign);
``{"__uss__": <UncertainStateSpace JSON document>}``; or
``{"__dataclass__": "ClassName", "fields": {name: VALUE}}``.  Only classes passed to
:func:`load_result` are built: a file cannot make the reader construct anything else.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Mapping
from pathlib import Path

import control
import numpy as np

from ..atomic import atomic_path
from ._registry import is_uncertain, uncertain_class
from .io import from_doc, to_doc

__all__ = ["PersistentResult", "decode", "encode", "load_result", "save_result"]

FORMAT = "ctrl_uncertain.result"
VERSION = 1
_NONFINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def _float(x: float):
    if math.isfinite(x):
        return x
    return {"__float__": "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf")}


def _array_list(a: np.ndarray):
    if a.dtype.kind == "f":
        flat = [v if math.isfinite(v) else _float(v) for v in a.ravel().tolist()]
        return flat
    if a.dtype.kind in "biu":
        return a.ravel().tolist()
    if a.dtype.kind == "U":
        return [str(v) for v in a.ravel().tolist()]
    raise TypeError(f"arrays of dtype {a.dtype} cannot be saved")


def _statespace(sys) -> dict:
    dt = sys.dt
    out = {
        "__statespace__": {
            "A": encode(np.asarray(sys.A, dtype=float)),
            "B": encode(np.asarray(sys.B, dtype=float)),
            "C": encode(np.asarray(sys.C, dtype=float)),
            "D": encode(np.asarray(sys.D, dtype=float)),
            "dt": dt if dt is True or dt is None else float(dt),
            "inputs": list(sys.input_labels),
            "outputs": list(sys.output_labels),
            "name": sys.name,
        }
    }
    if hasattr(sys, "sign"):
        out["sign"] = int(sys.sign)
    return out


def encode(obj):
    """A JSON-serialisable value for ``obj`` (schema in the module docstring).

    Parameters
    ----------
    obj : object
        A result: dataclasses, arrays, numbers, strings, lists, tuples, dicts,
        ``control.StateSpace`` and uncertain models, nested.

    Returns
    -------
    object
        JSON-serialisable.

    Raises
    ------
    TypeError
        For anything else (e.g. a function or a solver object).

    Examples
    --------
    >>> encode((1.5, float("inf")))
    {'__tuple__': [1.5, {'__float__': 'inf'}]}
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _float(float(obj))
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind == "c":
            data = [_array_list(obj.real.astype(float)), _array_list(obj.imag.astype(float))]
        else:
            data = _array_list(obj)
        return {"__ndarray__": data, "dtype": obj.dtype.str, "shape": list(obj.shape)}
    if is_uncertain(obj):
        return {"__uss__": to_doc(obj)}
    if isinstance(obj, control.StateSpace):
        return _statespace(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        fields = {f.name: encode(getattr(obj, f.name)) for f in dataclasses.fields(obj) if f.init}
        return {"__dataclass__": type(obj).__name__, "fields": fields}
    if isinstance(obj, tuple):
        return {"__tuple__": [encode(v) for v in obj]}
    if isinstance(obj, list):
        return [encode(v) for v in obj]
    if isinstance(obj, Mapping):
        return {"__dict__": [[encode(k), encode(v)] for k, v in obj.items()]}
    raise TypeError(f"cannot save an object of type {type(obj).__name__}")


def _decode_array(d: dict) -> np.ndarray:
    dtype, shape = np.dtype(d["dtype"]), tuple(int(s) for s in d["shape"])

    def values(flat):
        return [_NONFINITE[v["__float__"]] if isinstance(v, dict) else v for v in flat]

    if dtype.kind == "c":
        re, im = (np.array(values(p), dtype=float) for p in d["__ndarray__"])
        return (re + 1j * im).astype(dtype).reshape(shape)
    return np.array(values(d["__ndarray__"]), dtype=dtype).reshape(shape)


def _decode_statespace(d: dict, types: Mapping[str, type]):
    s = d["__statespace__"]
    mats = [decode(s[m], types) for m in "ABCD"]
    kwargs = {"inputs": list(s["inputs"]), "outputs": list(s["outputs"])}
    if s.get("name") is not None:
        kwargs["name"] = s["name"]
    dt = 0 if s["dt"] == 0 else s["dt"]
    if "sign" in d and "Controller" in types:
        return types["Controller"](*mats, dt, sign=int(d["sign"]), **kwargs)
    return control.StateSpace(*mats, dt, **kwargs)


def decode(value, types: Mapping[str, type]):
    """The object of an :func:`encode` value.

    Parameters
    ----------
    value : object
        Parsed JSON.
    types : mapping
        ``{class name: class}`` of the dataclasses (and ``"Controller"``) that may be
        built.

    Returns
    -------
    object
        The result.

    Raises
    ------
    ValueError
        If the value names a class that is not in ``types`` or is malformed.

    Examples
    --------
    >>> decode({"__tuple__": [1.5, {"__float__": "inf"}]}, {})
    (1.5, inf)
    """
    if isinstance(value, list):
        return [decode(v, types) for v in value]
    if not isinstance(value, dict):
        return value
    if "__float__" in value:
        return _NONFINITE[value["__float__"]]
    if "__ndarray__" in value:
        return _decode_array(value)
    if "__tuple__" in value:
        return tuple(decode(v, types) for v in value["__tuple__"])
    if "__dict__" in value:
        return {decode(k, types): decode(v, types) for k, v in value["__dict__"]}
    if "__statespace__" in value:
        return _decode_statespace(value, types)
    if "__uss__" in value:
        return from_doc(value["__uss__"], types.get("UncertainStateSpace", uncertain_class()))
    if "__dataclass__" in value:
        name = value["__dataclass__"]
        if name not in types:
            raise ValueError(f"path: the file holds a {name!r}, which this reader does not build")
        fields = {k: decode(v, types) for k, v in value["fields"].items()}
        return types[name](**fields)
    raise ValueError(f"path: unknown value {sorted(value)!r}")


def save_result(obj, path) -> None:
    """Write a result as versioned JSON, atomically (temporary file + rename).

    Parameters
    ----------
    obj : dataclass instance
        The result (e.g. ``RobustH2Result``, ``Characterization``).
    path : str or os.PathLike
        Destination file.

    Raises
    ------
    ValueError
        If the destination folder does not exist or the result holds something that
        cannot be saved.

    Examples
    --------
    >>> import tempfile, os
    >>> from ctrl_uncertain.uncertainty import scalar_characterization
    >>> sc = scalar_characterization(np.array([[1.0, 2.0], [3.0, 2.5]]))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     save_result(sc, os.path.join(d, "sc.json"))
    """
    try:
        content = encode(obj)
    except TypeError as exc:
        raise ValueError(f"obj: {exc}") from exc
    doc = {"format": FORMAT, "version": VERSION, "type": type(obj).__name__, "content": content}
    text = json.dumps(doc, allow_nan=False)
    with atomic_path(path, ".json") as tmp:
        tmp.write_text(text, encoding="utf-8")


def load_result(path, cls: type, types: Mapping[str, type] | None = None):
    """Read a result written by :func:`save_result`.

    Parameters
    ----------
    path : str or os.PathLike
        JSON file.
    cls : type
        The class the file must hold.
    types : mapping, optional
        Further classes that may appear inside it, ``{name: class}``.

    Returns
    -------
    object
        An instance of ``cls``, equal to the saved one.

    Raises
    ------
    ValueError
        If the file is missing, not JSON, of another format, version or type, or
        malformed.

    Examples
    --------
    >>> import tempfile, os
    >>> from ctrl_uncertain.uncertainty import ScalarCharacterization, scalar_characterization
    >>> sc = scalar_characterization(np.array([[1.0, 2.0], [3.0, 2.5]]))
    >>> with tempfile.TemporaryDirectory() as d:
    ...     save_result(sc, os.path.join(d, "sc.json"))
    ...     back = load_result(os.path.join(d, "sc.json"), ScalarCharacterization)
    >>> bool(np.array_equal(back.M, sc.M))
    True
    """
    path = Path(os.fspath(path))
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ValueError(f"path: cannot read {str(path)!r} as JSON ({exc})") from exc
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ValueError(f"path: {str(path)!r} is not a {FORMAT} file")
    if doc.get("version") != VERSION:
        raise ValueError(f"path: unsupported {FORMAT} version {doc.get('version')!r}")
    if doc.get("type") != cls.__name__:
        raise ValueError(
            f"path: {str(path)!r} holds a {doc.get('type')!r}, not a {cls.__name__!r}"
        )
    known = {cls.__name__: cls, **(types or {})}
    try:
        out = decode(doc["content"], known)
    except (KeyError, TypeError) as exc:
        raise ValueError(f"path: {str(path)!r} is malformed ({exc})") from exc
    if not isinstance(out, cls):
        raise ValueError(f"path: {str(path)!r} does not hold a {cls.__name__}")
    return out


class PersistentResult:
    """Mixin of result dataclasses: a short ``repr``/``str`` and ``save``/``load``.

    A subclass defines ``summary()`` (one or a few lines) and, if results of other
    classes are nested in it, ``_persist_types()``; it is declared
    ``@dataclass(frozen=True, repr=False)`` so that this ``__repr__`` is kept instead
    of the generated one, which prints every array.
    """

    def summary(self) -> str:  # pragma: no cover - every subclass overrides it
        """Short text description.

        Returns
        -------
        str
            The class name.
        """
        return type(self).__name__

    def __repr__(self) -> str:
        return f"<{self.summary()}>"

    def __str__(self) -> str:
        return self.summary()

    @classmethod
    def _persist_types(cls) -> dict[str, type]:
        return {}

    def save(self, path) -> None:
        """Write the result as versioned JSON, atomically (:func:`save_result`).

        Parameters
        ----------
        path : str or os.PathLike
            Destination file.

        Raises
        ------
        ValueError
            If the destination folder does not exist.
        """
        save_result(self, path)

    @classmethod
    def load(cls, path):
        """Read a result written by :meth:`save` (:func:`load_result`).

        Parameters
        ----------
        path : str or os.PathLike
            JSON file.

        Returns
        -------
        object
            The result, equal to the saved one (arrays bit-exact).

        Raises
        ------
        ValueError
            If the file is missing, corrupt, or holds another type.
        """
        return load_result(path, cls, cls._persist_types())
