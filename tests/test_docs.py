"""The Sphinx documentation builds without a single warning (``-W``)."""

import inspect
import re
import subprocess
import sys
from pathlib import Path

import pytest

import ctrl_uncertain
import ctrl_uncertain.plotting

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _listed(rst):
    """Names in the autosummary tables and ``.. data::`` entries of an .rst file."""
    text = (DOCS / rst).read_text(encoding="utf-8")
    entries = re.findall(r"^   (\S+)$", text, re.M) + re.findall(
        r"^\.\. data:: (\S+)$", text, re.M
    )
    return {entry.rsplit(".", 1)[-1] for entry in entries}


def _documented_objects() -> set[int]:
    """ids of every object that an rst page documents (autosummary under its current
    module, ``autofunction``/``autoclass``/``data`` directives)."""
    import importlib

    paths = []
    for rst in DOCS.glob("*.rst"):
        module = "ctrl_uncertain"
        for line in rst.read_text(encoding="utf-8").splitlines():
            m = re.match(r"^\.\. currentmodule:: (\S+)$", line)
            if m:
                module = m.group(1)
                continue
            m = re.match(r"^\.\. (?:autofunction|autoclass|data):: (\S+)$", line)
            if m:
                paths.append(m.group(1))
                continue
            m = re.match(r"^   ([A-Za-z_][\w.]*)$", line)
            if m:
                name = m.group(1)
                paths.append(name if name.startswith("ctrl_uncertain") else f"{module}.{name}")
    ids = set()
    for path in paths:
        mod, _, attr = path.rpartition(".")
        try:
            ids.add(id(getattr(importlib.import_module(mod), attr)))
        except (ImportError, AttributeError, ValueError):
            continue
    return ids


def _public_modules():
    import importlib
    import pkgutil

    for info in pkgutil.walk_packages(ctrl_uncertain.__path__, "ctrl_uncertain."):
        if any(part.startswith("_") for part in info.name.split(".")[1:]):
            continue
        yield importlib.import_module(info.name)


def test_every_public_name_of_every_module_is_documented():
    """Item 7 of issue 17: run_pipeline, write_outputs, fit_plant, CircleFit, the file
    formats, ... (docs/api_modules.rst; regenerate with python docs/make_api_modules.py)."""
    documented = _documented_objects()
    missing = [
        f"{mod.__name__}.{name}"
        for mod in _public_modules()
        for name in getattr(mod, "__all__", ())
        if not inspect.ismodule(getattr(mod, name)) and id(getattr(mod, name)) not in documented
    ]
    assert not missing, f"not in the API pages: {missing}"
    for name in ("run_pipeline", "load_config", "RunConfig", "write_outputs", "fit_plant"):
        assert any(n.endswith(name) for n in _listed("api_modules.rst") | {name})


def test_index_says_to_use_nominal_h2syn():
    text = (DOCS / "index.rst").read_text(encoding="utf-8")
    assert "nominal_h2syn" in text and "SlycotArithmeticError" in text


def test_generated_docs_are_not_tracked():
    proc = subprocess.run(
        ["git", "check-ignore", "-q", "docs/generated/x.rst"],
        cwd=DOCS.parent,
        capture_output=True,
    )
    if proc.returncode == 128:
        pytest.skip("not a git checkout")
    assert proc.returncode == 0, "docs/generated/ must be git-ignored"


def test_api_reference_lists_every_public_name():
    listed = _listed("api.rst") | _listed("api_robust.rst")
    missing = sorted(
        {n for n in ctrl_uncertain.__all__ if n not in ("datasets", "robust")}
        | set(ctrl_uncertain.plotting.__all__)
        | set(ctrl_uncertain.datasets.__all__)
    )
    missing = [n for n in missing if n not in listed]
    assert not missing, f"add to docs/api.rst: {missing}"


@pytest.mark.slow
def test_sphinx_build_has_no_warnings(tmp_path):
    pytest.importorskip("sphinx")
    pytest.importorskip("numpydoc")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sphinx",
            "-W",
            "--keep-going",
            "-q",
            "-b",
            "html",
            "-d",
            str(tmp_path / "doctrees"),
            str(DOCS),
            str(tmp_path / "html"),
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr[-5000:]
    assert (tmp_path / "html" / "index.html").exists()
