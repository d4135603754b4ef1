"""Run configuration for ``ctrl-uncertain run CONFIG.toml``.

A TOML file with these tables (every key optional unless marked; paths are
relative to the config file)::

    [data]                       # one of `files` or `synthetic` (required)
    files = ["batch.npz"]        # FRFBatch files (.npz, .mat, .csv, .uff), joined
    format = "npz"               # force a format instead of the suffix
    frequency_unit = "Hz"        # "Hz" or "rad/s": required for files that do not store
                                 # their unit (npz/mat written by hand or by old versions)
    synthetic = { n_plants = 15, noise = 0.005, seed = 0 }   # the bundled batch

    [modes]                      # one of `file` or `suggest = true` (required)
    file = "modes.toml"          # see ctrl_uncertain.load_modes
    suggest = false

    [identification]
    fuse = true                  # data fusion, eqs. 7-10
    polish = true                # joint least-squares polish
    delay = false                # true: fit a pure delay; a number >= 0: known delay [s]

    [reduction]
    route = "fusion"             # "fusion" (§III) or "truncation" (§IV)
    order = 10                   # states after balanced truncation (route "truncation")
    h2_refine = true             # closed-form H2 refinement of B, C (eqs. 22-31)
    weight_lowpass_hz = 0        # > 0 (finite): H2 weight 1/(s/ωc + 1) on every channel
    pointwise = true             # pointwise least-squares refinement (eqs. 11-21)

    [uncertainty]
    n_params = 3                 # integer, "all" or "auto"
    auto_fraction = 0.1          # "auto": smallest k with J_k <= fraction * J_0 (eq. 41)

    [output]
    folder = "ctrl_uncertain_out"
    samples = 100                # random samples in Figs. 9-10

    [compute]                    # see ctrl_uncertain.app.executors.executor_from_config
    mode = "serial"              # or "processes" (workers = 2) or "dask" (scheduler = ...)

Unknown tables or keys (typos) are errors that name the key and suggest the
closest valid one.
"""

from __future__ import annotations

import difflib
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["RunConfig", "load_config", "parse_config"]

_SCHEMA: dict[str, dict[str, tuple]] = {
    "data": {
        "files": (list, None),
        "format": (str, None),
        "frequency_unit": (str, None),
        "synthetic": (dict, None),
    },
    "modes": {"file": (str, None), "suggest": (bool, False)},
    "identification": {
        "fuse": (bool, True),
        "polish": (bool, True),
        "delay": ((bool, int, float), False),
    },
    "reduction": {
        "route": (str, "fusion"),
        "order": (int, 10),
        "h2_refine": (bool, True),
        "weight_lowpass_hz": ((int, float), 0.0),
        "pointwise": (bool, True),
    },
    "uncertainty": {"n_params": ((int, str), 3), "auto_fraction": ((int, float), 0.1)},
    "output": {"folder": (str, "ctrl_uncertain_out"), "samples": (int, 100)},
}
# [compute] is passed as is to ctrl_uncertain.app.executors.executor_from_config, which
# validates it (and names the key) before any long work starts.
#: keys of data.synthetic (arguments of ctrl_uncertain.datasets.dual_stage_hdd): type, least
#: value; at least two plants (the uncertainty needs two) and 16 frequencies (suggest_modes)
_SYNTHETIC = {
    "n_plants": (int, 2),
    "noise": ((int, float), 0),
    "seed": (int, 0),
    "sampled": (bool, None),
    "n_freq": (int, 16),
}
_UNITS = ("Hz", "rad/s")


@dataclass(frozen=True)
class RunConfig:
    """A validated run configuration (see the module docstring for the keys).

    Parameters
    ----------
    source : Path or None
        The config file (None when built from a dict).
    data : dict
        The ``[data]`` table, with ``files`` resolved to absolute paths.
    modes : dict
        The ``[modes]`` table, with ``file`` resolved.
    identification, reduction, uncertainty, output, compute : dict
        The other tables, defaults filled in; ``output["folder"]`` resolved.
    """

    source: Path | None
    data: dict
    modes: dict
    identification: dict = field(default_factory=dict)
    reduction: dict = field(default_factory=dict)
    uncertainty: dict = field(default_factory=dict)
    output: dict = field(default_factory=dict)
    compute: dict = field(default_factory=dict)


def _unknown(key: str, known, where: str) -> ValueError:
    close = difflib.get_close_matches(key, list(known), n=1)
    hint = f"; did you mean {close[0]!r}?" if close else f"; valid keys: {sorted(known)}"
    return ValueError(f"config: unknown key {where}{key!r}{hint}")


def _typed(value, types, where: str):
    types = types if isinstance(types, tuple) else (types,)
    if isinstance(value, bool) and bool not in types:
        raise ValueError(f"config: {where} must be {_type_names(types)}, got {value!r}")
    if not isinstance(value, types):
        raise ValueError(f"config: {where} must be {_type_names(types)}, got {value!r}")
    return value


def _type_names(types) -> str:
    names = {list: "a list", str: "a string", dict: "a table", bool: "true/false"}
    names.update({int: "an integer", float: "a number"})
    return " or ".join(names.get(t, t.__name__) for t in types)


def parse_config(table: dict, base: Path | None = None, source: Path | None = None) -> RunConfig:
    """Validate a configuration table (as read from TOML).

    Parameters
    ----------
    table : dict
        The parsed TOML document.
    base : Path, optional
        Folder that relative paths refer to (default the working directory).
    source : Path, optional
        The file the table came from, for messages.

    Returns
    -------
    RunConfig
        The validated configuration, defaults filled in.

    Raises
    ------
    ValueError
        On an unknown table or key, a wrong type, a missing required entry, a
        missing file, or an invalid value; the message names the key.
    """
    base = Path.cwd() if base is None else Path(base)
    for section in table:
        if section not in _SCHEMA and section != "compute":
            raise _unknown(section, [*_SCHEMA, "compute"], "")
    out = {}
    for section, keys in _SCHEMA.items():
        given = table.get(section, {})
        if not isinstance(given, dict):
            raise ValueError(f"config: [{section}] must be a table")
        for key in given:
            if key not in keys:
                raise _unknown(key, keys, f"{section}.")
        values = {}
        for key, (types, default) in keys.items():
            if key in given:
                values[key] = _typed(given[key], types, f"{section}.{key}")
            else:
                values[key] = default
        out[section] = values
    compute = table.get("compute", {})
    if not isinstance(compute, dict):
        raise ValueError(f"config: [compute] must be a table, got {compute!r}")
    out["compute"] = dict(compute)
    _check_data(out["data"], base)
    _check_modes(out["modes"], base)
    _check_values(out)
    folder = out["output"]["folder"]
    if not folder.strip():
        raise ValueError("config: output.folder is empty; name a folder for the outputs")
    out["output"]["folder"] = str((base / Path(folder).expanduser()).absolute())
    return RunConfig(source, **out)


def _check_data(data: dict, base: Path) -> None:
    if (data["files"] is None) == (data["synthetic"] is None):
        raise ValueError("config: [data] needs exactly one of 'files' or 'synthetic'")
    if data["files"] is not None:
        if not data["files"]:
            raise ValueError("config: data.files is empty")
        files = []
        for k, name in enumerate(data["files"]):
            path = (base / _typed(name, str, f"data.files[{k}]")).resolve()
            if not path.is_file():
                raise ValueError(f"config: data.files[{k}]: no such file {str(path)!r}")
            files.append(str(path))
        data["files"] = files
    else:
        for key, value in data["synthetic"].items():
            if key not in _SYNTHETIC:
                raise _unknown(key, _SYNTHETIC, "data.synthetic.")
            types, least = _SYNTHETIC[key]
            _typed(value, types, f"data.synthetic.{key}")
            if least is not None and not (math.isfinite(value) and value >= least):
                raise ValueError(f"config: data.synthetic.{key} must be >= {least}, got {value!r}")
    unit = data["frequency_unit"]
    if unit is not None and unit not in _UNITS:
        raise ValueError(f"config: data.frequency_unit must be 'Hz' or 'rad/s', got {unit!r}")


def _check_modes(modes: dict, base: Path) -> None:
    if (modes["file"] is None) == (not modes["suggest"]):
        raise ValueError("config: [modes] needs exactly one of 'file' or 'suggest = true'")
    if modes["file"] is not None:
        path = (base / modes["file"]).resolve()
        if not path.is_file():
            raise ValueError(f"config: modes.file: no such file {str(path)!r}")
        modes["file"] = str(path)


def _check_values(out: dict) -> None:
    delay = out["identification"]["delay"]
    if not isinstance(delay, bool) and not (math.isfinite(delay) and delay >= 0):
        raise ValueError(
            f"config: identification.delay must be true, false or a known delay >= 0 in s, "
            f"got {delay!r}"
        )
    red = out["reduction"]
    if red["route"] not in ("fusion", "truncation"):
        raise ValueError(
            f"config: reduction.route must be 'fusion' or 'truncation', got {red['route']!r}"
        )
    if red["order"] < 1:
        raise ValueError(f"config: reduction.order must be positive, got {red['order']}")
    if not (math.isfinite(red["weight_lowpass_hz"]) and red["weight_lowpass_hz"] >= 0):
        raise ValueError(
            "config: reduction.weight_lowpass_hz must be a finite frequency >= 0 in Hz "
            f"(0: no weight), got {red['weight_lowpass_hz']!r}"
        )
    unc = out["uncertainty"]
    k = unc["n_params"]
    if isinstance(k, str) and k not in ("auto", "all"):
        raise ValueError(
            f"config: uncertainty.n_params must be an integer, 'all' or 'auto', got {k!r}"
        )
    if isinstance(k, int) and k < 1:
        raise ValueError(f"config: uncertainty.n_params must be >= 1, got {k}")
    if not 0 < unc["auto_fraction"] < 1:
        raise ValueError("config: uncertainty.auto_fraction must be between 0 and 1")
    if out["output"]["samples"] < 1:
        raise ValueError("config: output.samples must be >= 1")


def load_config(path) -> RunConfig:
    """Read and validate a run configuration file.

    Parameters
    ----------
    path : str or path-like
        A TOML file (see the module docstring).

    Returns
    -------
    RunConfig
        The validated configuration.

    Raises
    ------
    ValueError
        If the file is missing or not valid TOML, or any entry is invalid.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> from ctrl_uncertain.app.config import load_config
    >>> cfg = load_config(cu.datasets.DEMO_CONFIG_FILE)
    >>> cfg.reduction["route"]
    'fusion'
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"config: no such file {str(path)!r}")
    try:
        text = path.read_bytes().decode("utf-8-sig")  # a BOM (Windows editors) is fine
    except OSError as exc:
        raise ValueError(f"config: cannot read {str(path)!r} ({exc.strerror or exc})") from exc
    except UnicodeDecodeError as exc:
        raise ValueError(
            f"config: {str(path)!r} is not a UTF-8 text file (byte {exc.start}: {exc.reason})"
        ) from exc
    try:
        table = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"config: {path.name} is not valid TOML ({exc})") from exc
    return parse_config(table, base=path.resolve().parent, source=path.resolve())
