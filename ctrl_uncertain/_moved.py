"""Module paths of release 0.1 that moved into the stage packages (deprecated).

``import ctrl_uncertain.refine`` and ``from ctrl_uncertain.frf import FRFBatch``
keep working for one release: a finder on :data:`sys.meta_path` answers for the
old names with a module that holds the new module's public names (the same
objects) and warns with :class:`DeprecationWarning` naming the new path.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

__all__ = ["MOVED", "install"]

#: old module path -> new module path
MOVED = {
    "ctrl_uncertain.frf": "ctrl_uncertain.data.frf",
    "ctrl_uncertain.frf_io": "ctrl_uncertain.data.formats",
    "ctrl_uncertain.store": "ctrl_uncertain.data.store",
    "ctrl_uncertain.measurement": "ctrl_uncertain.data.measurement",
    "ctrl_uncertain.parallel": "ctrl_uncertain.data.parallel",
    "ctrl_uncertain.nominal": "ctrl_uncertain.modal.nominal",
    "ctrl_uncertain.h2": "ctrl_uncertain.reduction.h2",
    "ctrl_uncertain.reduce": "ctrl_uncertain.reduction.truncation",
    "ctrl_uncertain.refine": "ctrl_uncertain.reduction.pointwise",
    "ctrl_uncertain.pipeline": "ctrl_uncertain.app.pipeline",
    "ctrl_uncertain.config": "ctrl_uncertain.app.config",
    "ctrl_uncertain.cli": "ctrl_uncertain.app.cli",
    "ctrl_uncertain.robust.interconnect": "ctrl_uncertain.uncertainty.interconnect",
}

#: names an old module had that now live elsewhere: old path -> {name: "module:attr"}
_EXTRA = {
    "ctrl_uncertain.h2": {
        name: "ctrl_uncertain.linalg:" + name
        for name in ("balance_states", "check_same_timebase", "time_scale")
    },
    "ctrl_uncertain.refine": {
        "h2_cost": "ctrl_uncertain.reduction.h2_refinement:h2_cost",
        "refine_h2": "ctrl_uncertain.reduction.h2_refinement:refine_h2",
        "RefinementResult": "ctrl_uncertain.reduction.refinement:RefinementResult",
    },
    "ctrl_uncertain.frf_io": {
        "load": "ctrl_uncertain._moved:_load_batch",
        "save": "ctrl_uncertain._moved:_save_batch",
        "atomic_write": "ctrl_uncertain.atomic:atomic_write",
    },
    "ctrl_uncertain.parallel": {
        "executor_from_config": "ctrl_uncertain.app.executors:executor_from_config",
    },
}


def _load_batch(path, *, format=None):  # noqa: A002
    """``ctrl_uncertain.frf_io.load`` of release 0.1: :meth:`FRFBatch.load`."""
    from .data.frf import FRFBatch

    return FRFBatch.load(path, format=format)


def _save_batch(batch, path, *, format=None) -> None:  # noqa: A002
    """``ctrl_uncertain.frf_io.save`` of release 0.1: :meth:`FRFBatch.save`."""
    batch.save(path, format=format)


def _importer_level() -> int:
    """``stacklevel`` that points the warning at the ``import`` statement itself."""
    frame, level = sys._getframe(2), 2
    while frame is not None and "importlib" in frame.f_code.co_filename:
        frame, level = frame.f_back, level + 1
    return level


class _MovedFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Answers for the old paths with a copy of the new module's namespace."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return None  # default module object

    def exec_module(self, module) -> None:
        new = MOVED[module.__name__]
        warnings.warn(
            f"{module.__name__} has moved to {new}; the old path will be removed in the "
            "next release",
            DeprecationWarning,
            stacklevel=_importer_level(),
        )
        target = importlib.import_module(new)
        for name, value in vars(target).items():
            if not name.startswith("_"):
                setattr(module, name, value)
        for name, where in _EXTRA.get(module.__name__, {}).items():
            mod, attr = where.split(":")
            setattr(module, name, getattr(importlib.import_module(mod), attr))
        module.__doc__ = f"Deprecated alias of :mod:`{new}`."


def install() -> None:
    """Put the finder on :data:`sys.meta_path` (once)."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
