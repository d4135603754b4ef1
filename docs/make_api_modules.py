"""Write docs/api_modules.rst: every public name, listed under the module that defines it.

Run ``python docs/make_api_modules.py`` from the repository root after adding a public
name; ``tests/test_docs.py`` checks that the page is complete.
"""

import importlib
import inspect
import pkgutil
import sys

sys.path.insert(0, ".")
import ctrl_uncertain

#: modules documented on another page (cli.rst: the command line's entry points)
ELSEWHERE = ("ctrl_uncertain.app.cli",)


def public_modules():
    out = []
    for m in pkgutil.walk_packages(ctrl_uncertain.__path__, "ctrl_uncertain."):
        if any(p.startswith("_") for p in m.name.split(".")[1:]):
            continue
        mod = importlib.import_module(m.name)
        if getattr(mod, "__path__", None) or not getattr(mod, "__all__", None):
            continue
        if m.name in ELSEWHERE:
            continue
        out.append(m.name)
    return out


def defined_here(module):
    mod = importlib.import_module(module)
    names = []
    for n in mod.__all__:
        obj = getattr(mod, n)
        home = (
            getattr(obj, "__module__", None)
            if (inspect.isclass(obj) or inspect.isfunction(obj))
            else module
        )
        private_home = any(part.startswith("_") for part in str(home).split(".")[1:])
        if home == module or private_home:  # a private module's name: where exported
            names.append(n)
    return names


STAGES = [
    (
        "Shared numerics and files (below every stage)",
        ("ctrl_uncertain.linalg", "ctrl_uncertain.atomic", "ctrl_uncertain.modal_sum"),
    ),
    ("Data (ctrl_uncertain.data)", ("ctrl_uncertain.data.",)),
    ("Modal identification (ctrl_uncertain.modal)", ("ctrl_uncertain.modal.",)),
    ("Refinement and reduction (ctrl_uncertain.reduction)", ("ctrl_uncertain.reduction.",)),
    ("Uncertainty (ctrl_uncertain.uncertainty)", ("ctrl_uncertain.uncertainty.",)),
    ("Robust H2 (ctrl_uncertain.robust)", ("ctrl_uncertain.robust.",)),
    ("Figures (ctrl_uncertain.plotting)", ("ctrl_uncertain.plotting.",)),
    (
        "Report and application (ctrl_uncertain.report, ctrl_uncertain.app)",
        ("ctrl_uncertain.report", "ctrl_uncertain.app."),
    ),
]
mods = public_modules()
lines = [
    "Module reference",
    "================",
    "",
    "Every public name of every module, listed under the module that defines it, in the",
    "order data flow through the package (:doc:`api` and :doc:`api_robust` group the most",
    "used ones by task and show the top-level names, ``cu.FRFBatch`` etc.). A name that a",
    "stage package or another module re-exports is listed where it is defined.",
    "``tests/test_docs.py`` fails when a public name is missing here.",
    "",
    ".. contents:: Stages",
    "   :local:",
    "   :depth: 1",
    "",
]
seen = set()
for title, prefixes in STAGES:
    group = [m for m in mods if any(m == p or m.startswith(p) for p in prefixes) and m not in seen]
    if title.startswith("Shared"):  # every other top-level module, e.g. ownership.py
        others = [m for m in mods if m.count(".") == 1 and m != "ctrl_uncertain.report"]
        group += [m for m in others if m not in group and m not in seen]
    if not group:
        continue
    lines += [title, "-" * len(title), ""]
    for m in group:
        seen.add(m)
        names = defined_here(m)
        if not names:
            continue
        head = f"``{m}``"
        lines += [
            head,
            "^" * len(head),
            "",
            f".. currentmodule:: {m}",
            "",
            ".. autosummary::",
            "   :toctree: generated",
            "   :nosignatures:",
            "",
        ]
        lines += [f"   {n}" for n in sorted(names, key=str.lower)] + [""]
missing = set(mods) - seen
assert not missing, missing
open("docs/api_modules.rst", "w").write("\n".join(lines))
