"""Every code block of the tutorials runs as written, in order, in a fresh process."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


def blocks(rst: str) -> list[str]:
    """The ``.. code-block:: python`` blocks of a page, dedented."""
    text = (DOCS / rst).read_text(encoding="utf-8")
    out = []
    for m in re.finditer(r"^\.\. code-block:: python\n\n((?:(?:   .*)?\n)+)", text, re.M):
        lines = m.group(1).rstrip("\n").splitlines()
        indent = min(len(ln) - len(ln.lstrip()) for ln in lines if ln.strip())
        out.append("\n".join(ln[indent:] for ln in lines))
    return out


def run_page(rst: str, tmp_path, timeout: float):
    code = "\n\n".join(f"# --- block {i}\n{b}" for i, b in enumerate(blocks(rst)))
    script = tmp_path / f"{Path(rst).stem}.py"
    script.write_text("import matplotlib\nmatplotlib.use('Agg')\n" + code, encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path), MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )
    assert proc.returncode == 0, f"{rst} failed:\n{proc.stdout[-3000:]}\n{proc.stderr[-5000:]}"
    return proc.stdout


def test_block_extraction_sees_every_block():
    text = (DOCS / "tutorial.rst").read_text(encoding="utf-8")
    assert len(blocks("tutorial.rst")) == text.count(".. code-block:: python") >= 8
    assert all("..." not in b.replace("...,", "") for b in blocks("tutorial.rst"))


@pytest.mark.slow
def test_tutorial_runs_as_written(tmp_path):
    out = run_page("tutorial.rst", tmp_path, timeout=900)
    assert (tmp_path / "uncertain.json").exists() and (tmp_path / "fig09_10.png").exists()
    assert "vcm" in out


@pytest.mark.slow
def test_robust_tutorial_runs_as_written(tmp_path):
    out = run_page("tutorial_robust.rst", tmp_path, timeout=3600)
    assert "Tustin stable" in out


def test_controller_tutorial_is_short():
    code = "\n".join(blocks("tutorial_controller.rst"))
    lines = [ln for ln in code.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    assert len(lines) < 40, len(lines)


@pytest.mark.slow
def test_controller_tutorial_runs_as_written(tmp_path):
    out = run_page("tutorial_controller.rst", tmp_path, timeout=1800)
    assert (tmp_path / "controller.json").exists() and (tmp_path / "drives.npz").exists()
    assert "stable on every FRF: True" in out
    ratio = float(out.split("misfit / noise:")[1].split()[0])
    assert ratio < 1.1  # the exported model reproduces the data to the noise level
