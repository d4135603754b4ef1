"""The class of the affine uncertain model, for the modules that ``uss.py`` itself uses.

:class:`~ctrl_uncertain.uncertainty.UncertainStateSpace` has operators (``*``, ``+``,
``feedback``, indexing) and ``c2d``, which are built by :mod:`.interconnect`,
:mod:`.affine` and :mod:`.discretize`; those modules in turn recognise uncertain operands
and build uncertain results.  So that no module imports ``uss.py`` back (an import cycle,
``tests/test_layout.py``), ``uss.py`` registers its class here when it is defined and
the others ask this module for it: dependency injection instead of an import.  Importing
any module of :mod:`ctrl_uncertain.uncertainty` runs the package ``__init__``, which
imports ``uss.py``, so the class is always registered before it is needed.
"""

from __future__ import annotations

import control

__all__ = ["as_uncertain", "is_uncertain", "register", "uncertain_class"]

_REGISTERED: list[type] = []


def register(cls: type) -> type:
    """Make ``cls`` the uncertain-model class (called once, by ``uss.py``).

    Parameters
    ----------
    cls : type
        :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace`.

    Returns
    -------
    type
        ``cls`` (so it can be used as a class decorator).
    """
    _REGISTERED[:] = [cls]
    return cls


def uncertain_class() -> type:
    """The registered :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace` class.

    Returns
    -------
    type
        The class.

    Raises
    ------
    RuntimeError
        If ``uss.py`` has not been imported (cannot happen through the package).
    """
    if not _REGISTERED:  # pragma: no cover - the package __init__ imports uss.py
        raise RuntimeError("ctrl_uncertain.uncertainty.uss has not been imported")
    return _REGISTERED[0]


def is_uncertain(obj) -> bool:
    """Whether ``obj`` is an affine uncertain model.

    Parameters
    ----------
    obj : object
        Anything.

    Returns
    -------
    bool
        ``isinstance(obj, UncertainStateSpace)``.
    """
    return isinstance(obj, uncertain_class())


def as_uncertain(sys, name: str):
    """An uncertain model as is, a ``control.StateSpace`` as a certain one (no parameters).

    Parameters
    ----------
    sys : UncertainStateSpace or control.StateSpace
        The model.
    name : str
        Argument name for the error message.

    Returns
    -------
    UncertainStateSpace
        ``sys``, or ``UncertainStateSpace(sys, [])``.

    Raises
    ------
    ValueError
        For any other type.
    """
    cls = uncertain_class()
    if isinstance(sys, cls):
        return sys
    if isinstance(sys, control.StateSpace):
        return cls(sys, [])
    raise ValueError(
        f"{name}: expected an UncertainStateSpace or control.StateSpace, got {type(sys).__name__}"
    )
