"""The Sphinx documentation builds without a single warning (``-W``)."""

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
