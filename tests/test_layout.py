"""The package tree reads as the pipeline: imports follow the order data flow.

Walks every ``import`` statement of the package (module level and inside
functions; ``if TYPE_CHECKING:`` blocks excepted, they never run) and checks

* no import cycle between modules;
* no import against the stage order data → modal → reduction → uncertainty →
  robust, with the shared numerics below every stage and plotting, the report and
  the application layer above them; the one allowed exception is a convenience
  method that imports ``plotting`` inside the method (e.g. ``bode_plot``);
* every module stays under about 600 lines (one idea each).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from ctrl_uncertain._moved import MOVED

PACKAGE = Path(__file__).resolve().parents[1] / "ctrl_uncertain"

#: rank of each top-level part of the package: an import may only go to a rank <= its own
RANKS = {
    "_validation": 0,
    "_resources": 0,
    "ownership": 0,
    "linalg": 0,
    "atomic": 0,
    "modal_sum": 0,
    "zoh_delay": 0,
    "data": 1,
    "modal": 2,
    "reduction": 3,
    "uncertainty": 4,
    "robust": 5,
    "plotting": 6,
    "report": 7,
    "app": 8,
    # the facade and the deprecated old paths may import anything
    "__init__": 9,
    "_moved": 9,
}
MAX_LINES = 620


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(path: Path, module: str, modules: set[str]):
    """Yield (target module, lineno, lazy) for every import of the package."""
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    tree = ast.parse(path.read_text(encoding="utf-8"))

    def visit(node, lazy):
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                continue
            inner = lazy or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            if isinstance(child, ast.ImportFrom):
                if child.level:
                    base = package.split(".")
                    base = base[: len(base) - (child.level - 1)]
                    target = ".".join(base + ([child.module] if child.module else []))
                else:
                    target = child.module or ""
                if target.split(".")[0] == "ctrl_uncertain":
                    for alias in child.names:
                        sub = f"{target}.{alias.name}"
                        yield (sub if sub in modules else target), child.lineno, lazy
            elif isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name.split(".")[0] == "ctrl_uncertain":
                        yield alias.name, child.lineno, lazy
            yield from visit(child, inner)

    yield from visit(tree, False)


def _graph():
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    modules = set(paths)
    edges = {}
    for module, path in paths.items():
        edges[module] = [
            (t, line, lazy) for t, line, lazy in _imports(path, module, modules) if t != module
        ]
    return paths, edges


def test_no_import_cycles():
    _, edges = _graph()
    adjacency = {m: sorted({t for t, _, _ in es if t in edges}) for m, es in edges.items()}
    state: dict[str, int] = {}
    cycles = []

    def walk(node, stack):
        state[node] = 1
        stack.append(node)
        for nxt in adjacency[node]:
            if state.get(nxt) == 1:
                cycles.append(stack[stack.index(nxt) :] + [nxt])
            elif nxt not in state:
                walk(nxt, stack)
        stack.pop()
        state[node] = 2

    for node in sorted(adjacency):
        if node not in state:
            walk(node, [])
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_imports_follow_the_pipeline_order():
    paths, edges = _graph()
    wrong = []
    for module, es in edges.items():
        src = _part(module)
        for target, line, lazy in es:
            dst = _part(target)
            if dst == "plotting" and lazy:
                continue  # a convenience method (bode_plot) may draw with plotting
            if RANKS[dst] > RANKS[src]:
                wrong.append(
                    f"{paths[module].relative_to(PACKAGE.parent)}:{line} {module} -> {target}"
                )
    assert not wrong, "imports against the stage order:\n" + "\n".join(wrong)


def test_every_part_has_a_rank():
    parts = {_part(m) for m in _graph()[0]}
    assert parts <= set(RANKS), sorted(parts - set(RANKS))


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: p.name)
def test_modules_hold_one_idea(path):
    lines = len(path.read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{path.relative_to(PACKAGE.parent)} has {lines} lines"


def test_rank_check_sees_a_violation(tmp_path):
    """The walker finds imports at module level, inside functions and relative ones."""
    pkg = tmp_path / "ctrl_uncertain" / "data"
    pkg.mkdir(parents=True)
    src = pkg / "x.py"
    src.write_text(
        "from ..robust import y\n"
        "def f():\n    from ..plotting import z\n"
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from ..app import w\n"
    )
    found = list(_imports(src, "ctrl_uncertain.data.x", set()))
    assert found == [("ctrl_uncertain.robust", 1, False), ("ctrl_uncertain.plotting", 3, True)]


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_module_paths_warn_and_alias(old):
    import importlib
    import sys

    sys.modules.pop(old, None)
    with pytest.warns(DeprecationWarning, match=MOVED[old].replace(".", r"\.")):
        alias = importlib.import_module(old)
    new = importlib.import_module(MOVED[old])
    public = [n for n in vars(new) if not n.startswith("_")]
    assert public and all(getattr(alias, n) is getattr(new, n) for n in public)


def test_old_names_that_moved_elsewhere():
    import warnings

    import ctrl_uncertain as cu
    from ctrl_uncertain import linalg, reduction

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        from ctrl_uncertain.frf_io import load
        from ctrl_uncertain.h2 import balance_states
        from ctrl_uncertain.parallel import executor_from_config
        from ctrl_uncertain.refine import refine_h2

    assert balance_states is linalg.balance_states and refine_h2 is reduction.refine_h2
    assert executor_from_config is cu.executor_from_config
    assert callable(load) and cu.refine is not None  # attribute access to an old path
