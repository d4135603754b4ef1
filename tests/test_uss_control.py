"""UncertainStateSpace through python-control's own calls, checked against substitution.

Every result of an operation on the uncertain model, evaluated at some δ, must equal the
same python-control operation on the plant ``uss(δ)`` (the model is affine, so the
interconnections are exact); frequency responses are compared as transfer functions,
so state orderings do not matter.
"""

import control
import matplotlib
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.uncertainty import UncertainStateSpace, batch_frequency_response

matplotlib.use("Agg")

OMEGA = 2 * np.pi * np.logspace(2, np.log10(2.5e4), 300)


@pytest.fixture(scope="module")
def uss():
    _, truth = cu.datasets.dual_stage_hdd(n_plants=6, seed=3)
    models = [
        control.ss(*(getattr(m, x) for x in "ABCD"), inputs=["vcm", "pzt"], outputs=["y"])
        for m in (p.statespace(listed_only=True) for p in truth.plants)
    ]
    return UncertainStateSpace.from_models(models, n_params=3)


@pytest.fixture(scope="module")
def deltas():
    return np.array([[0.0, 0.0, 0.0], [1.0, -1.0, 0.5], [-0.3, 0.8, -0.9]])


def frf(sys, omega=OMEGA):
    """``C (jωI − A)⁻¹ B + D`` by numpy's solve (python-control's evaluation of the
    raw-scaled, non-modal loops below is off by up to 1e2 near 6 kHz: slycot TB05AD on
    entries from 1 to 1e10; the batched kernel solves each point directly)."""
    S = np.block([[sys.A, sys.B], [sys.C, sys.D]])[None]
    return batch_frequency_response(S, sys.nstates, omega, sys.dt)[0]


def control_frf(sys, omega=OMEGA):
    """python-control's own evaluation (accurate on the 10-state modal plants)."""
    return control.frequency_response(sys, omega).complex.reshape(sys.noutputs, sys.ninputs, -1)


def close(a, b, rtol=1e-8):
    """Same response to ``rtol`` of its peak (rounding of two realisations)."""
    scale = np.max(np.abs(b))
    return np.max(np.abs(a - b)) <= rtol * scale


def same_realisation(a, b, rtol=1e-12):
    return all(
        np.allclose(
            getattr(a, m), getattr(b, m), rtol=0, atol=rtol * np.max(np.abs(getattr(b, m)))
        )
        for m in "ABCD"
        if getattr(b, m).size
    )


def test_sizes_labels_time_base(uss):
    assert (uss.nstates, uss.noutputs, uss.ninputs) == (10, 1, 2)
    assert uss.input_labels == ["vcm", "pzt"] and uss.output_labels == ["y"]
    assert uss.input_index == {"vcm": 0, "pzt": 1}
    assert uss.dt == 0 and uss.isctime() and not uss.isdtime(strict=True)
    assert control.isctime(uss)
    assert np.allclose(np.sort_complex(uss.poles()), np.sort_complex(uss.nominal.poles()))
    text = str(uss)
    assert "10 states" in text and "['vcm', 'pzt']" in text and "delta3" in text


def test_indexing_by_index_and_label(uss, deltas):
    for key in ((0, 1), ("y", "pzt"), (0, "pzt"), (slice(None), [1])):
        sub = uss[key]
        assert sub.shape == (10, 1, 1) and sub.names == uss.names
        assert sub.input_labels == ["pzt"] and sub.output_labels == ["y"]
        for d in deltas:
            assert close(frf(sub(d)), frf(uss(d)[0, 1]))
    both = uss[:, ::-1]
    assert both.input_labels == ["pzt", "vcm"]
    with pytest.raises(ValueError, match="no input named 'x'"):
        uss["y", "x"]
    with pytest.raises(ValueError, match="out of range"):
        uss[0, 2]
    with pytest.raises(ValueError, match=r"\[outputs, inputs\]"):
        uss[0]


def test_operators_with_certain_systems(uss, deltas):
    W = control.tf([2 * np.pi * 3e3], [1, 2 * np.pi * 3e3])  # low-pass on the output
    Wu = control.ss(control.tf([1.0], [1e-5, 1.0])) * np.eye(2)  # on both inputs
    G = uss[0, :]
    cases = {
        "W * G": (W * G, lambda g: control.ss(W) * g),
        "G * Wu": (G * Wu, lambda g: g * Wu),
        "G + G2": (G + control.ss(W) * np.ones((1, 2)), lambda g: g + W * np.ones((1, 2))),
        "G - 1": (G - 1.0, lambda g: g - 1.0),
        "1 - G": (1.0 - G, lambda g: 1.0 - g),
        "-G": (-G, lambda g: -g),
        "2 G": (np.float64(2.0) * G, lambda g: 2.0 * g),
        "G diag": (G * np.diag([1.0, -0.5]), lambda g: g * np.diag([1.0, -0.5])),
    }
    for label, (unc, certain) in cases.items():
        assert isinstance(unc, UncertainStateSpace), label
        assert unc.names == uss.names, label
        for d in deltas:
            assert close(frf(unc(d)), frf(certain(uss(d)))), label


def test_feedback_with_a_certain_controller(uss, deltas):
    # the nominal H2 controller of the track-following problem, as the docs close the loop
    P, nmeas, ncon = cu.track_following_problem(uss)
    K = cu.nominal_h2syn(P, nmeas, ncon)
    cl = control.feedback(uss, K.negative)  # python-control's function calls uss.feedback
    assert isinstance(cl, UncertainStateSpace) and cl.names == uss.names
    assert cl.nstates == uss.nstates + K.nstates
    for d in deltas:
        ref = control.feedback(uss(d), K.negative)
        assert same_realisation(cl(d), ref)
        assert close(frf(cl(d)), frf(ref))
    assert np.max(cl.nominal.poles().real) < 0  # the documented loop is the stable one
    pos = uss.feedback(K, sign=1)  # the same loop in the LFT convention u = +K y
    assert same_realisation(pos(deltas[1]), control.feedback(uss(deltas[1]), K, sign=1))
    assert close(frf(pos(deltas[1])), frf(cl(deltas[1])))
    # a static gain around an uncertain feedthrough makes the loop rational in delta
    with pytest.raises(ValueError, match="not affine"):
        control.feedback(uss["y", "pzt"], 0.5)


def test_c2d_zoh_and_euler(uss, deltas):
    Ts = np.pi / 1.26e5
    zoh = control.c2d(uss, Ts)  # python-control's function: uss.sample(Ts, method=...)
    assert isinstance(zoh, UncertainStateSpace) and zoh.dt == Ts and zoh.isdtime(strict=True)
    assert zoh.names == uss.names and zoh.input_labels == ["vcm", "pzt"]
    # exact at delta = 0, first order in delta elsewhere (c2d_uncertain)
    exact0 = control.c2d(uss(deltas[0]), Ts)
    w = OMEGA[OMEGA < np.pi / Ts]
    assert close(frf(zoh(deltas[0]), w), frf(exact0, w), rtol=1e-8)
    small = 0.01 * deltas[1]
    err_small = np.max(np.abs(frf(zoh(small), w) - frf(control.c2d(uss(small), Ts), w)))
    err_big = np.max(np.abs(frf(zoh(deltas[1]), w) - frf(control.c2d(uss(deltas[1]), Ts), w)))
    assert err_small < 1e-3 * err_big  # O(delta^2): 100x smaller delta, >= 1000x smaller
    euler = uss.c2d(Ts, method="euler")
    for d in deltas:
        ref = control.c2d(uss(d), Ts, method="euler")
        assert np.allclose(euler(d).A, ref.A, rtol=1e-12, atol=0)
        assert np.allclose(euler(d).B, ref.B, rtol=1e-12, atol=0)
    with pytest.raises(ValueError, match="tustin"):
        control.c2d(uss, Ts, method="tustin")
    with pytest.raises(ValueError, match="continuous"):
        zoh.c2d(Ts)


def test_responses_as_python_control_objects(uss):
    resp = uss.frd(OMEGA, n=5, seed=2)
    assert [r.sysname for r in resp] == ["nominal"] + [f"sample {i}" for i in range(5)]
    deltas = uss.sample_delta(5, seed=2)
    for i, r in enumerate(resp[1:]):
        assert isinstance(r, control.FrequencyResponseData)
        assert np.array_equal(r.delta, deltas[i])
        assert close(r.frdata, control_frf(uss(deltas[i])))
    via_control = control.frequency_response(uss, OMEGA)
    assert len(via_control) == 21 and via_control[0].sysname == "nominal"
    assert close(via_control[0].frdata, control_frf(uss.nominal))
    cp = control.bode_plot(resp)  # python-control draws the list
    mag = cp.axes[0, 0].get_lines()[3].get_ydata()
    assert np.allclose(mag, np.abs(control_frf(uss(deltas[2]))[0, 0]))
    matplotlib.pyplot.close("all")


def test_samples_and_vertices_are_named_with_their_delta(uss):
    samples = uss.sample(4, seed=7)
    assert [s.name for s in samples] == [f"sample {i}" for i in range(4)]
    assert np.array_equal(np.array([s.delta for s in samples]), uss.sample_delta(4, seed=7))
    for s in samples:
        assert same_realisation(s, uss(s.delta)) and s.input_labels == ["vcm", "pzt"]
    verts = uss.vertices()
    assert verts[5].name == "vertex 5" and verts[5].delta.tolist() == [1.0, -1.0, 1.0]


def test_substitute_by_name_normalised_and_physical():
    nom = control.ss([[0, 1.0], [-4.0, -0.4]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], inputs=["u"])
    u = UncertainStateSpace.from_ranges(
        nom, {("A", 1, 0): (-5.0, -3.0), ("B", 1, 0): (0.5, 1.5)}, names=["stiff", "gain"]
    )
    assert u.ranges == {"stiff": (-5.0, -3.0), "gain": (0.5, 1.5)}
    assert np.array_equal(u.substitute(gain=0.3).A, u([0.0, 0.3]).A)
    assert np.array_equal(u.substitute({"stiff": -1.0}).B, u([-1.0, 0.0]).B)
    phys = u.substitute(stiff=-4.5, gain=1.2, physical=True)
    assert phys.A[1, 0] == pytest.approx(-4.5) and phys.B[1, 0] == pytest.approx(1.2)
    assert u.substitute(physical=True).A[1, 0] == -4.0  # unnamed: at the centre
    with pytest.raises(ValueError, match="stif: not a parameter"):
        u.substitute(stif=0.1)
    with pytest.raises(ValueError, match="outside its range"):
        u.substitute(gain=2.0, physical=True)
    with pytest.raises(ValueError, match="outside the uncertainty box"):
        u.substitute(gain=1.5)
    assert u.substitute(gain=1.5, allow_outside=True).B[1, 0] == pytest.approx(1.75)
    # ranges survive interconnections and discretisation by name
    assert (2.0 * u).ranges == u.ranges and u.c2d(0.01).ranges == u.ranges
    # parameters of from_models are directions: no physical value
    ms = [control.ss([[0, 1], [-w, -0.1]], [[0], [1.0]], [[1.0, 0]], [[0.0]]) for w in (3, 4, 5)]
    with pytest.raises(ValueError, match="no physical range"):
        UncertainStateSpace.from_models(ms).substitute(delta1=0.0, physical=True)
    # the off-centre nominal of the issue: -4 in [-5, -2] is refused, or re-centred on request
    with pytest.raises(ValueError, match="not the centre -3.5"):
        UncertainStateSpace.from_ranges(nom, {("A", 1, 0): (-5.0, -2.0)})
    rc = UncertainStateSpace.from_ranges(nom, {("A", 1, 0): (-5.0, -2.0)}, recentre=True)
    assert rc.nominal.A[1, 0] == -3.5
