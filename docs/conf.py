"""Sphinx configuration of the ctrl_uncertain documentation.

Build with ``sphinx-build -W -b html docs docs/_build/html`` from the repository root.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

# Import the package from the source tree when it is not installed.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import ctrl_uncertain  # noqa: E402

project = "ctrl_uncertain"
author = "ctrl_uncertain developers"
copyright = "ctrl_uncertain developers, BSD-3-Clause"
release = ctrl_uncertain.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
]

templates_path = ["_templates"]
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
source_suffix = {".rst": "restructuredtext"}
root_doc = "index"

# -- autodoc / autosummary / numpydoc ---------------------------------------
autosummary_generate = True
autosummary_imported_members = True
autodoc_default_options = {"member-order": "bysource"}
autodoc_typehints = "none"  # numpydoc sections carry the types
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# The docs build needs no display and no network.
os.environ.setdefault("MPLBACKEND", "Agg")

# -- optional pages ------------------------------------------------------------
# docs/tutorial_robust.rst and the API of ctrl_uncertain.robust are picked up by the
# glob toctree of index.rst when they exist; api_robust.rst is skipped until the
# module can be imported.
def _robust_available() -> bool:
    try:
        module = importlib.import_module("ctrl_uncertain.robust")
    except Exception:  # not written yet, or broken: build the rest
        return False
    return bool(getattr(module, "__all__", ()))


if not _robust_available():
    exclude_patterns.append("api_robust.rst")

# -- command-line help and demo configuration, generated at build time ----------
_HERE = Path(__file__).resolve().parent


def _write_cli_help() -> None:
    import argparse

    from ctrl_uncertain.app.cli import build_parser

    out = _HERE / "generated"
    out.mkdir(exist_ok=True)
    parser = build_parser()
    os.environ["COLUMNS"] = "88"
    (out / "cli_help.txt").write_text(parser.format_help(), encoding="utf-8")
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    parts = []
    for name, subparser in sub.choices.items():
        title = f"``ctrl-uncertain {name}``"
        parts += [title, "^" * len(title), "", "::", ""]
        parts += ["    " + line for line in subparser.format_help().splitlines()]
        parts.append("")
    (out / "cli_subcommands.inc").write_text("\n".join(parts) + "\n", encoding="utf-8")
    demo = ctrl_uncertain.datasets.DEMO_CONFIG_FILE.read_text(encoding="utf-8")
    (out / "demo_config.toml").write_text(demo, encoding="utf-8")


_write_cli_help()

# -- HTML --------------------------------------------------------------------
html_theme = "alabaster"
html_static_path = []
html_theme_options = {
    "description": "Uncertain low-order models from batches of measured FRFs",
    "fixed_sidebar": True,
}
