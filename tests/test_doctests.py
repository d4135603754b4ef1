"""Every docstring example of the package runs as written (users copy them).

The examples are numpydoc ``Examples`` sections; a stale import path after a move
(issue 13) or a changed default fails here, module by module. The whole set takes
about 20 s.
"""

from __future__ import annotations

import doctest
import importlib
import pkgutil
import warnings

import pytest

import ctrl_uncertain

_OPTIONS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _modules() -> list[str]:
    names = [ctrl_uncertain.__name__]
    for info in pkgutil.walk_packages(ctrl_uncertain.__path__, ctrl_uncertain.__name__ + "."):
        names.append(info.name)
    return sorted(names)


def _with_examples(name: str) -> bool:
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    return any(t.examples for t in finder.find(module, name))


MODULES = [n for n in _modules() if n != "ctrl_uncertain._moved" and _with_examples(n)]


def test_examples_found():
    """The walk finds the documented modules (a broken walk would pass vacuously)."""
    assert len(MODULES) >= 30
    assert "ctrl_uncertain.robust.spectral" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # examples show results; warnings are tested elsewhere
        result = doctest.testmod(module, optionflags=_OPTIONS, report=True, verbose=False)
    assert result.failed == 0, f"{result.failed} of {result.attempted} examples fail in {name}"
