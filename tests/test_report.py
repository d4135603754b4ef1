"""The run report tells the truth and renders in a real browser (headless Chromium).

A small run on files whose plant and mode names are hostile HTML is written by the
command line; the report must say what the model does not do (containment, fit error
outside the listed bands, the SDP's relaxation), and Chromium must show every figure,
resolve every anchor of the table of contents and run no script.  A full-page
screenshot is saved (``$REPORT_SCREENSHOT_DIR`` if set, else the test's tmp folder).
"""

import dataclasses
import html
import os
import re
import shutil
import tempfile

import numpy as np
import pytest
from _browser import Browser, find_chromium

import ctrl_uncertain as cu
from ctrl_uncertain.app.cli import main
from ctrl_uncertain.plotting import min_area_parallelogram

# no '.' in them: python-control refuses it in system names
HOSTILE_PLANT = "<script>window['__pwned'] = 1</script>drive"
HOSTILE_MODE = "coil<img src=x onerror=\"window['__pwned'] = 2\">"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("report")
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=5, noise=0.005, seed=1, n_freq=2000)
    plants = [HOSTILE_PLANT] + [f"d{p}'\"&" for p in range(1, batch.n_plants)]
    cu.FRFBatch(batch.omega, batch.frf, batch.inputs, batch.outputs, plants).save(
        tmp / "batch.npz"
    )
    modes = [
        dataclasses.replace(m, name=HOSTILE_MODE) if m.name == "coil" else m
        for m in cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)
    ]
    cu.save_modes(modes, tmp / "modes.toml")
    (tmp / "run.toml").write_text(
        f"[data]\nfiles = [{str(tmp / 'batch.npz')!r}]\n"
        f"[modes]\nfile = {str(tmp / 'modes.toml')!r}\n"
        "[uncertainty]\nn_params = 2\n[output]\nfolder = 'out'\nsamples = 20\n",
        encoding="utf-8",
    )
    assert main(["run", str(tmp / "run.toml"), "--quiet"]) == 0
    return tmp / "out"


def test_report_says_what_the_model_does_not_do(run):
    text = (run / "report.html").read_text(encoding="utf-8")
    # containment: a k-parameter model that contains no plant says why and what to do
    m = re.search(r"The 2-parameter model contains (\d+) of 5 plants", text)
    assert m and int(m.group(1)) < 5
    assert "projection" in text and "all-parameter model" in text
    # fit error in the listed bands beside the whole band, and where the misfit is
    assert "in the listed modes&#x27; bands" in text and "outside them" in text
    rows = re.findall(r"<td>final model \(used for uncertainty\)</td>(.*?)</tr>", text)
    whole, inside, outside = (float(x) for x in re.findall(r"([\d.]+) %", rows[0]))
    assert inside < whole < outside
    assert re.search(r"largest at <b>\d+ Hz</b>", text)
    # Fig. 7: the SDP is the paper's convex formulation, beside the exact minimum
    sdp, exact = (
        float(x)
        for x in re.search(
            r"area ([\d.]+) against the exact minimum-area parallelogram of the same points, "
            r"([\d.]+)",
            text,
        ).groups()
    )
    assert exact < sdp
    # the run time includes the figure stage and the report
    assert "<td>figures</td>" in text and "<td>report</td>" in text
    # hostile names are shown as text, never as markup
    assert HOSTILE_PLANT not in text and html.escape(HOSTILE_PLANT) in text
    assert "<img src=x" not in text
    assert "<script" not in text.lower()


def test_min_area_parallelogram_is_the_true_minimum():
    """Against a dense search over both side directions, on random point sets."""
    rng = np.random.default_rng(0)
    theta = np.linspace(0.0, np.pi, 241)
    normals = np.stack([-np.sin(theta), np.cos(theta)], axis=1)
    for _ in range(20):
        V = rng.normal(size=(15, 2)) @ rng.normal(size=(2, 2))
        corners, area = min_area_parallelogram(V)
        edge1, edge2 = corners[1] - corners[0], corners[3] - corners[0]
        coords = np.linalg.solve(np.stack([edge1, edge2], 1), (V - corners[0]).T)
        assert coords.min() > -1e-9 and coords.max() < 1 + 1e-9  # encloses every point
        cross = edge1[0] * edge2[1] - edge1[1] * edge2[0]
        assert abs(abs(cross) - area) <= 1e-9 * area
        width = np.ptp(V @ normals.T, axis=0)
        sin = np.abs(np.sin(theta[:, None] - theta[None, :]))
        with np.errstate(divide="ignore"):
            grid = np.where(sin > 1e-3, width[:, None] * width[None, :] / sin, np.inf)
        assert area <= grid.min() * (1 + 1e-12)


def test_report_renders_in_chromium(run, tmp_path):
    chromium = find_chromium()
    if chromium is None:
        pytest.skip("Chromium is not installed (apt-get install -y chromium; .ci/run does it)")
    profile = tempfile.mkdtemp(prefix="chromium-profile-")
    browser = Browser(chromium, profile)
    try:
        browser.load((run / "report.html").as_uri())
        images = browser.evaluate(
            "Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth])"
        )
        figures = sorted(p.name for p in (run / "figures").glob("*.png"))
        assert sorted(alt for alt, _, _ in images) == figures
        assert all(done and width > 0 for _, done, width in images), images
        anchors = browser.evaluate(
            "Array.from(document.querySelectorAll('a[href^=\"#\"]')).map(a => "
            "[a.getAttribute('href'), !!document.getElementById(a.getAttribute('href').slice(1))])"
        )
        assert len(anchors) >= 8 and all(ok for _, ok in anchors), anchors
        scripts = browser.evaluate(
            "[document.scripts.length, typeof window.__pwned, "
            "document.querySelectorAll('[onerror],[onload],[onclick],[onmouseover]').length, "
            "document.body.innerText.includes(" + repr(HOSTILE_PLANT) + ")]"
        )
        assert scripts == [0, "undefined", 0, True]
        out = os.environ.get("REPORT_SCREENSHOT_DIR") or str(tmp_path)
        os.makedirs(out, exist_ok=True)
        shot = os.path.join(out, "report_fullpage.png")
        width, height = browser.screenshot(shot)
        with open(shot, "rb") as handle:
            assert handle.read(8) == b"\x89PNG\r\n\x1a\n"
        assert width >= 1000 and height > 5000  # the whole page, not the viewport
        print(f"full-page screenshot of the report: {shot} ({width} x {height})")
    finally:
        browser.close()
        shutil.rmtree(profile, ignore_errors=True)
