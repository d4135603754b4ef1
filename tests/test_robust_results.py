"""Designs that state their sign, print briefly, and survive a save / load in a new process."""

import json
import os
import subprocess
import sys
import textwrap

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.robust import (
    Controller,
    RobustH2Analysis,
    RobustH2Result,
    nominal_h2syn,
    robust_h2_analysis,
    robust_h2syn,
    track_following_problem,
)
from ctrl_uncertain.uncertainty import UncertainStateSpace


def _toy():
    g = control.ss(
        [[0.0, 1.0], [-4.0, -0.2]],
        [[0.0, 0.0, 0.0], [1.0, 0.0, 1.0]],
        [[1.0, 0.0], [0.0, 0.0], [1.0, 0.0]],
        [[0.0, 0.0, 0.0], [0.0, 0.0, 0.5], [0.0, 0.3, 0.0]],
        inputs=["w_x", "w_n", "u"],
        outputs=["z_x", "z_u", "pes"],
    )
    S1 = np.zeros((5, 5))
    S1[1, 0] = -1.0  # ωn² in [3, 5]
    S2 = np.zeros((5, 5))
    S2[1, 4] = 0.4  # control gain ±40 %
    return UncertainStateSpace(g, [S1, S2], names=["stiffness", "gain"])


@pytest.fixture(scope="module")
def design():
    P = _toy()
    return P, robust_h2syn(P, 1, 1, max_iter=30, n_samples=30, analysis_samples=200, seed=3)


def test_controllers_are_labelled_and_state_their_sign(design):
    P, res = design
    for K in (res.K, res.K_nominal):
        assert isinstance(K, Controller) and K.sign == 1
        assert list(K.input_labels) == ["pes"] and list(K.output_labels) == ["u"]
        assert "(u = +K y)" in K.name
    neg = res.K.negative
    assert neg.sign == -1 and "(u = -K y)" in neg.name and neg is not res.K
    assert np.array_equal(neg.C, -res.K.C) and neg.positive.sign == 1
    assert res.K_feedback.sign == -1
    # the analysis reads the sign: either form gives the same numbers
    a_pos = robust_h2_analysis(P, res.K, n_samples=20, seed=1, bound=False)
    a_neg = robust_h2_analysis(P, res.K.negative, n_samples=20, seed=1, bound=False)
    assert np.array_equal(a_pos.sample_h2, a_neg.sample_h2)
    # python-control's negative feedback with K.negative is the loop of P.lft(K)
    G = P.nominal[2, 2]  # u -> pes
    stable = np.max(control.feedback(G, res.K.negative).poles().real) < 0
    lft = P.nominal.lft(res.K)
    assert stable and np.max(lft.poles().real) < 0
    kd = control.c2d(res.K.negative, 0.01)
    assert isinstance(kd, Controller) and kd.sign == -1


def test_results_print_briefly(design):
    _, res = design
    text = str(res)
    assert len(text.splitlines()) <= 6 and "K.negative" in text and "K_robust" in text
    assert len(str(res.analysis).splitlines()) == 1 and "all stable" in str(res.analysis)
    assert len(repr(res.analysis)) < 400 and len(repr(res)) < 1500
    ch = cu.UncertainStateSpace.from_models(
        [control.ss([[0, 1], [-w, -0.1]], [[0], [1.0]], [[1.0, 0]], [[0.0]]) for w in (3, 4, 5)]
    ).characterization
    assert repr(ch).startswith("<Characterization") and len(repr(ch)) < 400


def test_design_saved_loaded_in_a_fresh_process_and_analysed_gives_the_same_numbers(
    design, tmp_path
):
    P, res = design
    P.save(tmp_path / "P.json")
    res.save(tmp_path / "design.json")
    back = RobustH2Result.load(tmp_path / "design.json")  # same process: bit-exact
    for a, b in ((back.K, res.K), (back.K_nominal, res.K_nominal)):
        assert isinstance(a, Controller) and a.sign == b.sign and a.name == b.name
        assert all(np.array_equal(getattr(a, m), getattr(b, m)) for m in "ABCD")
    assert np.array_equal(back.analysis.sample_h2, res.analysis.sample_h2)
    assert back.history == res.history and back.time == res.time
    assert np.array_equal(back.analysis.closed_loop.basis, res.analysis.closed_loop.basis)
    code = textwrap.dedent(
        f"""
        import json
        from ctrl_uncertain.robust import RobustH2Result, robust_h2_analysis
        from ctrl_uncertain.uncertainty import UncertainStateSpace
        P = UncertainStateSpace.load({str(tmp_path / "P.json")!r})
        design = RobustH2Result.load({str(tmp_path / "design.json")!r})
        an = robust_h2_analysis(P, design.K, n_samples=200, seed=3, bound=False)
        print(json.dumps({{"nominal": an.nominal, "worst": an.worst,
                          "samples": an.sample_h2.tolist(), "vertices": an.vertex_h2.tolist(),
                          "sign": design.K.sign, "inputs": list(design.K.input_labels)}}))
        """
    )
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    an = res.analysis
    assert got["nominal"] == an.nominal and got["worst"] == an.worst
    assert np.array_equal(got["samples"], an.sample_h2)
    assert np.array_equal(got["vertices"], an.vertex_h2)
    assert got["sign"] == 1 and got["inputs"] == ["pes"]


def test_saved_files_are_checked(design, tmp_path):
    _, res = design
    res.save(tmp_path / "d.json")
    with pytest.raises(ValueError, match="holds a 'RobustH2Result', not a 'RobustH2Analysis'"):
        RobustH2Analysis.load(tmp_path / "d.json")
    (tmp_path / "bad.json").write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match="cannot read"):
        RobustH2Result.load(tmp_path / "bad.json")
    with pytest.raises(ValueError, match="folder|directory|exist"):
        res.save(tmp_path / "missing" / "d.json")
    doc = json.loads((tmp_path / "d.json").read_text())
    doc["content"]["fields"]["K"] = {"__dataclass__": "Popen", "fields": {}}
    (tmp_path / "evil.json").write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(ValueError, match="does not build"):
        RobustH2Result.load(tmp_path / "evil.json")


@pytest.mark.slow
def test_documented_feedback_is_stable_on_every_identified_plant():
    """README / tutorial: close the loop of each identified drive with control.feedback."""
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=15, noise=0.005, seed=0)
    fit = cu.fit_modal(batch, cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE), progress=False)
    models = fit.statespaces()
    uss = cu.UncertainStateSpace.from_models(models, n_params=3)
    P, nmeas, ncon = track_following_problem(uss)
    design = robust_h2syn(P, nmeas, ncon, progress=False)
    K0 = nominal_h2syn(P, nmeas, ncon)
    assert list(design.K.input_labels) == ["pes"]
    assert list(design.K.output_labels) == ["u_vcm", "u_pzt"]
    wrong_sign_unstable = 0
    for G in models:  # exactly as the docs show
        cl = control.feedback(G, design.K.negative)
        assert np.max(cl.poles().real) < 0
        wrong_sign_unstable += np.max(control.feedback(G, design.K).poles().real) >= 0
    assert wrong_sign_unstable == len(models)  # the sign is not a detail
    assert np.max(control.feedback(uss.nominal, K0.negative).poles().real) < 0
