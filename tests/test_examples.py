"""The example scripts run as documented and write what they say (docs/tutorial.rst)."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

import ctrl_uncertain.plotting

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(script, out, *args, timeout=600):
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(EXAMPLES / script), "--out", str(out), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
        cwd=out.parent,
    )
    assert proc.returncode == 0, f"{script} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def _pngs(out):
    files = sorted(out.glob("*.png"))
    assert all(f.stat().st_size > 1000 for f in files)
    return {f.name for f in files}


def test_fig01_batch(tmp_path):
    out = tmp_path / "figs"
    _run("fig01_batch.py", out, "--plants", "3")
    assert _pngs(out) == {"fig01_batch.png"}


def test_walkthrough(tmp_path):
    out = tmp_path / "walk"
    stdout = _run("walkthrough.py", out, "--plants", "5")
    for name in ("batch.npz", "batch.csv", "modes.toml", "uncertain.json", "lft.mat"):
        assert (out / name).stat().st_size > 0, name
    assert "uncertain parameters: ('delta1', 'delta2', 'delta3')" in stdout
    assert "LFT plant M" in stdout


@pytest.mark.slow
@pytest.mark.skipif(
    not hasattr(ctrl_uncertain.plotting, "plot_circle_fit"),
    reason="ctrl_uncertain.plotting does not export plot_circle_fit (Figs. 2-4) yet",
)
def test_fig02_04_circle_fusion(tmp_path):
    out = tmp_path / "figs"
    _run("fig02_04_circle_fusion.py", out)
    assert _pngs(out) == {
        "fig02_circle_fit.png",
        "fig03_modal_fit.png",
        "fig04_sweep_rates.png",
    }


@pytest.mark.slow
def test_fig05_06_refinement(tmp_path):
    out = tmp_path / "figs"
    _run("fig05_06_refinement.py", out)
    assert _pngs(out) == {"fig05_pointwise.png", "fig06_reduction.png"}


@pytest.mark.slow
def test_fig07_10_uncertainty(tmp_path):
    out = tmp_path / "figs"
    _run("fig07_10_uncertainty.py", out, "--plants", "6", "--samples", "20")
    assert _pngs(out) == {
        "fig07_characterization.png",
        "fig08_cost_curve.png",
        "fig09_10_uncertain_bode.png",
    }
