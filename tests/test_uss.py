"""Tests of ctrl_uncertain.uncertainty.uss (UncertainStateSpace) and its JSON/.mat I/O."""

import json
import os
import subprocess
import sys

import control
import numpy as np
import pytest

from ctrl_uncertain.uncertainty import UncertainStateSpace
from ctrl_uncertain.uncertainty.lft import lft

F_HZ = np.array([4.4e3, 6.1e3, 10.3e3, 14.8e3])
ZETA = np.array([0.03, 0.015, 0.008, 0.02])
B0 = np.array([[2e9, 0.0], [4e8, 1e7], [-1.2e8, 1.5e9], [-3e8, 3e7], [5e8, 4e9]])


def modal_plant(wn, zeta, b, D):
    """Canonical modal form: rigid body (states 0-1) then one 2x2 block per mode."""
    n = 2 + 2 * len(wn)
    A, B, C = np.zeros((n, n)), np.zeros((n, 2)), np.zeros((1, n))
    A[0, 1], B[1], C[0, 0] = 1.0, b[0], 1.0
    for k, (w, z) in enumerate(zip(wn, zeta, strict=True)):
        i = 2 + 2 * k
        A[i, i + 1], A[i + 1, i], A[i + 1, i + 1] = 1.0, -(w**2), -2 * z * w
        B[i + 1], C[0, i] = b[k + 1], 1.0
    return control.ss(A, B, C, D)


def hdd_batch(n_plants=15, seed=0, scatter=0.005):
    """Correlated batch: a common factor moves every ωn and ζ, another the modal constants;
    the PZT rigid-body constant is a structural zero."""
    rng = np.random.default_rng(seed)
    plants = []
    for _ in range(n_plants):
        c1, c2 = rng.uniform(-1, 1, 2)
        wn = 2 * np.pi * F_HZ * (1 + 0.04 * c1 + scatter * rng.standard_normal(4))
        zeta = ZETA * (1 + 0.2 * c1 + 4 * scatter * rng.standard_normal(4))
        b = B0 * (1 + 0.05 * c2 + 2 * scatter * rng.standard_normal(B0.shape))
        D = np.array([[-0.01, 0.4]]) * (1 + 2 * scatter * rng.standard_normal((1, 2)))
        plants.append(modal_plant(wn, zeta, b, D))
    return plants


@pytest.fixture(scope="module")
def batch():
    return hdd_batch()


@pytest.fixture(scope="module")
def uss_all(batch):
    return UncertainStateSpace.from_models(batch)


@pytest.fixture(scope="module")
def uss3(batch):
    return UncertainStateSpace.from_models(batch, n_params=3)


OMEGA = np.linspace(2 * np.pi * 100, 2 * np.pi * 25e3, 400)


def packed(sys):
    return np.block([[sys.A, sys.B], [sys.C, sys.D]])


# ----------------------------------------------------------------- construction
def test_from_models_contains_every_plant(batch, uss_all):
    assert uss_all.n_params == 14  # 15 plants: 14 directions of variation
    assert uss_all.names == tuple(f"delta{i}" for i in range(1, 15))
    for plant in batch:
        delta, resid = uss_all.fit_delta(plant)
        assert resid < 1e-9
        assert np.max(np.abs(delta)) <= 1 + 1e-9
        assert uss_all.contains(plant)
        rel = np.abs(packed(uss_all(np.clip(delta, -1, 1))) - packed(plant))
        assert np.all(rel <= 1e-8 * np.abs(packed(plant)) + 1e-300)
    # fixed entries (the 1s of the companion form, C) are not uncertain
    assert np.all(uss_all.basis[:, 0, 1] == 0) and uss_all.nominal.A[0, 1] == 1.0
    # structural zero (PZT rigid-body constant) stays exactly zero
    assert uss_all.nominal.B[1, 1] == 0.0 and np.all(uss_all.basis[:, 1, 11] == 0)
    assert "B[1, 0]" in uss_all.entries and "B[1, 1]" not in uss_all.entries


def test_reduced_model_basis_and_names(batch, uss3):
    assert uss3.n_params == 3
    assert uss3.characterization.n_params == 3
    named = UncertainStateSpace.from_models(batch, n_params=3, names=["a", "b", "c"])
    assert named.names == ("a", "b", "c")
    assert np.array_equal(named.basis, uss3.basis)
    # S_i scatter the columns of G of eq. 46 into the structurally non-zero entries
    G = uss3.characterization.G
    nz = packed(batch[0]) != 0
    for i in range(3):
        assert np.array_equal(uss3.basis[i][nz], G[:, i])
        assert np.all(uss3.basis[i][~nz] == 0)


def test_from_models_structure_errors(batch):
    bad = list(batch)
    B = bad[3].B.copy()
    B[3, 1] = 0.0  # the first flexible mode's PZT constant vanishes in one plant
    bad[3] = control.ss(bad[3].A, B, bad[3].C, bad[3].D)
    with pytest.raises(ValueError, match=r"models\[3\]: B\[3, 1\] is zero where models\[0\] has"):
        UncertainStateSpace.from_models(bad)
    bad = list(batch)
    B = bad[2].B.copy()
    B[1, 1] = 2.1e8  # where the others have a structural zero
    bad[2] = control.ss(bad[2].A, B, bad[2].C, bad[2].D)
    with pytest.raises(ValueError, match=r"models\[2\]: B\[1, 1\] is 2.1e\+08 where models\[0\]"):
        UncertainStateSpace.from_models(bad)
    small = control.ss(batch[0].A[:2, :2], batch[0].B[:2], batch[0].C[:, :2], batch[0].D)
    with pytest.raises(ValueError, match=r"models\[1\]: \(states, inputs, outputs\)"):
        UncertainStateSpace.from_models([batch[0], small])
    disc = control.ss(batch[1].A, batch[1].B, batch[1].C, batch[1].D, 1e-5)
    with pytest.raises(ValueError, match=r"models\[1\]: dt"):
        UncertainStateSpace.from_models([batch[0], disc])
    with pytest.raises(ValueError, match="at least two"):
        UncertainStateSpace.from_models(batch[:1])
    with pytest.raises(TypeError, match=r"models\[1\]"):
        UncertainStateSpace.from_models([batch[0], "plant"])
    with pytest.raises(ValueError, match="n_params"):
        UncertainStateSpace.from_models(batch, n_params=15)


def test_direct_constructor_validation(uss3):
    nom = uss3.nominal
    with pytest.raises(ValueError, match="basis: each matrix must have shape"):
        UncertainStateSpace(nom, [np.zeros((3, 3))])
    with pytest.raises(ValueError, match="basis"):
        UncertainStateSpace(nom, [np.full((11, 12), np.nan)])
    with pytest.raises(ValueError, match="names: expected 3"):
        UncertainStateSpace(nom, uss3.basis, names=["a"])
    with pytest.raises(ValueError, match="not a valid identifier"):
        UncertainStateSpace(nom, uss3.basis, names=["a", "b", "c d"])
    with pytest.raises(ValueError, match="duplicate"):
        UncertainStateSpace(nom, uss3.basis, names=["a", "a", "b"])
    with pytest.raises(TypeError, match="nominal"):
        UncertainStateSpace(nom.A, uss3.basis)


def test_from_ranges_is_ureal_like(batch):
    nom = batch[0]
    w2 = -nom.A[3, 2]
    b = nom.B[1, 0]
    with pytest.raises(ValueError, match=r"\('B', 1, 0\)\]: nominal value .* not the centre"):
        UncertainStateSpace.from_ranges(nom, {("B", 1, 0): (b - 0.05e9, b + 0.25e9)})
    u = UncertainStateSpace.from_ranges(
        nom, {("A", 3, 2): (-1.1 * w2, -0.9 * w2), ("B", 1, 0): (1.9e9, 2.2e9)}, recentre=True
    )
    assert u.names == ("A_3_2", "B_1_0")
    assert u.ranges == {"A_3_2": (-1.1 * w2, -0.9 * w2), "B_1_0": (1.9e9, 2.2e9)}
    assert u.nominal.A[3, 2] == pytest.approx(-w2)
    assert u.nominal.B[1, 0] == pytest.approx(2.05e9)
    assert u([1.0, -1.0]).A[3, 2] == pytest.approx(-0.9 * w2)
    assert u([1.0, -1.0]).B[1, 0] == pytest.approx(1.9e9)
    assert u.lft()[1] == (1, 1)
    with pytest.raises(ValueError, match="outside"):
        UncertainStateSpace.from_ranges(nom, {("B", 1, 0): (1e8, 2e8)})
    with pytest.raises(ValueError, match="lo < hi"):
        UncertainStateSpace.from_ranges(nom, {("B", 1, 0): (3e9, 1e9)})
    with pytest.raises(ValueError, match="key"):
        UncertainStateSpace.from_ranges(nom, {("E", 0, 0): (0, 1)})
    with pytest.raises(ValueError, match="outside A"):
        UncertainStateSpace.from_ranges(nom, {("A", 10, 0): (0, 1)})


# ----------------------------------------------------------------- substitution, sampling
def test_call_is_affine_substitution(uss3):
    d = np.array([0.3, -0.7, 1.0])
    expected = packed(uss3.nominal) + sum(di * Si for di, Si in zip(d, uss3.basis, strict=True))
    assert np.array_equal(packed(uss3(d)), expected)
    assert uss3(d).input_labels == uss3.nominal.input_labels
    with pytest.raises(ValueError, match="delta: expected 3 values"):
        uss3(np.ones(2))
    with pytest.raises(ValueError, match="outside the uncertainty box"):
        uss3([0.0, 1.5, 0.0])
    assert uss3([0.0, 1.5, 0.0], allow_outside=True).nstates == 10
    with pytest.raises(ValueError, match="non-finite"):
        uss3([np.nan, 0, 0])


def test_sample_reproducible_and_uniform(uss3):
    a, b = uss3.sample(5, seed=4), uss3.sample(5, seed=4)
    assert all(np.array_equal(packed(x), packed(y)) for x, y in zip(a, b, strict=True))
    c = uss3.sample(5, seed=5)
    assert not np.array_equal(packed(a[0]), packed(c[0]))
    d = uss3.sample_delta(5, seed=4)
    assert np.allclose([uss3.fit_delta(s)[0] for s in a], d, atol=1e-9)
    big = uss3.sample_delta(20000, seed=1)
    assert np.abs(big).max() <= 1 and abs(big.mean()) < 0.02 and abs(big.var() - 1 / 3) < 0.01
    with pytest.raises(ValueError, match="n"):
        uss3.sample(0)


def test_vertices(uss3, batch):
    verts = uss3.vertices()
    assert len(verts) == 8
    corners = np.array([uss3.fit_delta(v)[0] for v in verts])
    assert np.allclose(np.abs(corners), 1, atol=1e-9)
    assert len({tuple(np.sign(c)) for c in corners}) == 8
    many = UncertainStateSpace(uss3.nominal, [uss3.basis[0] * (i + 1) for i in range(17)])
    with pytest.raises(ValueError, match="2\\*\\*17 vertices"):
        many.vertices()


def test_contains(uss3, uss_all, batch):
    inside = uss3(np.array([0.9, -1.0, 0.2]))
    assert uss3.contains(inside)
    outside = uss3([0.0, 1.01, 0.0], allow_outside=True)
    assert not uss3.contains(outside)
    assert uss3.contains(outside, tol=0.02)
    # the 3-parameter model does not contain a plant off its subspace
    assert not all(uss3.contains(s) for s in batch)
    assert not uss_all.contains(hdd_batch(1, seed=99)[0])  # a new plant off the span
    with pytest.raises(ValueError, match="tol"):
        uss3.contains(inside, tol=-1)
    with pytest.raises(ValueError, match="sys: \\(states"):
        uss3.contains(control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.0]]))


# ----------------------------------------------------------------- frequency response
def test_frequency_response_matches_control(uss_all):
    rng = np.random.default_rng(11)
    delta = rng.uniform(-1, 1, (6, uss_all.n_params))
    frf = uss_all.frequency_response(OMEGA, delta=delta)
    assert frf.shape == (6, 1, 2, OMEGA.size)
    for s in range(6):
        ref = control.frequency_response(uss_all(delta[s]), OMEGA).frdata
        assert np.max(np.abs(frf[s] - ref) / np.abs(ref)) < 1e-10
    # n random samples == sample(n, seed)
    frf = uss_all.frequency_response(OMEGA, n=3, seed=7)
    for s, plant in enumerate(uss_all.sample(3, seed=7)):
        ref = control.frequency_response(plant, OMEGA).frdata
        assert np.max(np.abs(frf[s] - ref) / np.abs(ref)) < 1e-10
    nom = uss_all.frequency_response(OMEGA)
    ref = control.frequency_response(uss_all.nominal, OMEGA).frdata
    assert nom.shape == (1, 1, 2, OMEGA.size) and np.allclose(nom[0], ref, rtol=1e-10, atol=0)


def test_frequency_response_many_chunks(uss3):
    frf = uss3.frequency_response(OMEGA[::20], n=50, seed=2)  # several chunks + a remainder
    ref = np.stack(
        [control.frequency_response(s, OMEGA[::20]).frdata for s in uss3.sample(50, seed=2)]
    )
    assert np.max(np.abs(frf - ref) / np.abs(ref)) < 1e-10


def test_frequency_response_general_path_and_discrete_time():
    rng = np.random.default_rng(12)
    n = 4
    A = -np.eye(n) * 3 + rng.normal(size=(n, n))  # dense: not block diagonal
    nom = control.ss(A, rng.normal(size=(n, 2)), rng.normal(size=(2, n)), rng.normal(size=(2, 2)))
    basis = [0.1 * rng.normal(size=(n + 2, n + 2)) for _ in range(2)]
    u = UncertainStateSpace(nom, basis)
    w = np.logspace(-1, 2, 50)
    delta = rng.uniform(-1, 1, (4, 2))
    frf = u.frequency_response(w, delta=delta)
    for s in range(4):
        ref = control.frequency_response(u(delta[s]), w).frdata
        assert np.allclose(frf[s], ref, rtol=1e-10, atol=1e-12)
    Ad = np.eye(n) * 0.5 + 0.05 * rng.normal(size=(n, n))
    ud = UncertainStateSpace(control.ss(Ad, nom.B, nom.C, nom.D, 0.01), basis)
    frf = ud.frequency_response(w, delta=delta * 0.1)
    ref = control.frequency_response(ud(delta[0] * 0.1), w).frdata
    assert np.allclose(frf[0], ref, rtol=1e-10, atol=1e-12)


def test_frequency_response_errors(uss3):
    with pytest.raises(ValueError, match="either"):
        uss3.frequency_response(OMEGA, n=3, delta=np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"delta: expected shape \(N, 3\)"):
        uss3.frequency_response(OMEGA, delta=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="omega"):
        uss3.frequency_response(OMEGA[::-1])
    with pytest.raises(ValueError, match="omega"):
        uss3.frequency_response(np.r_[0.0, OMEGA])
    undamped = control.ss([[0, 1], [-100.0, 0]], [[0], [1.0]], [[1.0, 0]], [[0.0]])
    u = UncertainStateSpace(undamped, [np.zeros((3, 3))])
    with pytest.raises(ValueError, match="pole"):
        u.frequency_response([5.0, 10.0, 20.0])


# ----------------------------------------------------------------- plotting (Figs. 9-10)
def test_bode_plot_contents(uss3, batch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.stack([control.frequency_response(s, OMEGA).frdata for s in batch])
    from ctrl_uncertain.plotting import plot_uncertain_bode

    fig = plot_uncertain_bode(uss3, n=10, data=(OMEGA, data))
    axes = fig.axes
    assert len(axes) == 2
    lines = axes[0].get_lines()
    assert len(lines) == 15 + 10 + 1 + 1  # data, samples, legend proxy, nominal
    assert np.allclose(lines[-1].get_xdata(), OMEGA / (2 * np.pi))  # Hz
    assert axes[0].get_xlabel() == "frequency (Hz)"
    nominal_db = 20 * np.log10(np.abs(control.frequency_response(uss3.nominal, OMEGA).frdata))
    assert np.allclose(lines[-1].get_ydata(), nominal_db[0, 0])
    plt.close(fig)
    # uss.bode_plot: python-control's ControlPlot, magnitude and phase, one entry per set
    cp = uss3.bode_plot(n=10, omega=OMEGA, data=(OMEGA, data))
    assert isinstance(cp, control.ControlPlot) and cp.axes.shape == (2, 2)
    texts = [t.get_text() for t in cp.legend[0, -1].get_texts()]
    assert texts == ["10 samples", "measured", "nominal"]
    mag = cp.axes[0, 1].get_lines()[-1].get_ydata()  # nominal, vcm... input 1 column
    nominal = control.frequency_response(uss3.nominal, OMEGA)
    assert np.allclose(mag, np.abs(nominal.frdata[0, 1]))
    phase = cp.axes[1, 0].get_lines()[-1].get_ydata()
    wrapped = np.angle(np.exp(1j * np.radians(phase)))
    assert np.allclose(wrapped, np.angle(nominal.frdata[0, 0]), atol=1e-9)
    plt.close(cp.figure)
    with pytest.raises(ValueError, match="data\\[1\\]"):
        uss3.bode_plot(n=2, data=(OMEGA, data[:, :, :1]))
    from ctrl_uncertain.plotting.uncertainty import plot_uncertain_bode_comparison

    fig = plot_uncertain_bode_comparison([uss3, uss3], n=3, omega=OMEGA[::10])
    assert len(fig.axes) == 4
    plt.close(fig)


def test_computing_modules_do_not_import_plotting():
    # (python-control itself imports matplotlib, so only our plotting module is checked)
    code = (
        "import sys, ctrl_uncertain.uncertainty; "
        "print(any(m.startswith('ctrl_uncertain.plotting') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False"]


# ----------------------------------------------------------------- I/O
def test_json_round_trip_is_exact(uss3, tmp_path):
    path = tmp_path / "u.json"
    uss3.save(path)
    back = UncertainStateSpace.load(path)
    assert np.array_equal(back.basis, uss3.basis)
    assert np.array_equal(packed(back.nominal), packed(uss3.nominal))
    assert back.names == uss3.names and back.entries == uss3.entries and back.dt == 0
    assert back.nominal.input_labels == uss3.nominal.input_labels
    doc = json.loads(path.read_text())
    assert doc["format"] == "ctrl_uncertain.UncertainStateSpace" and doc["version"] == 1
    assert sorted(os.listdir(tmp_path)) == ["u.json"]  # no temporary file left


def test_json_bad_files(uss3, tmp_path):
    path = tmp_path / "u.json"
    uss3.save(path)
    doc = json.loads(path.read_text())
    cases = {
        "corrupt.json": path.read_text()[:-20],
        "other.json": json.dumps({**doc, "format": "something.else"}),
        "version.json": json.dumps({**doc, "version": 2}),
        "shape.json": json.dumps({**doc, "nominal": doc["nominal"][:-1]}),
        "missing.json": json.dumps({k: v for k, v in doc.items() if k != "basis"}),
        "nan.json": path.read_text().replace(str(doc["nominal"][0][1]), "NaN", 1),
        "list.json": "[1, 2]",
    }
    matches = {
        "corrupt.json": "not valid JSON",
        "other.json": "not a ctrl_uncertain.UncertainStateSpace file",
        "version.json": "unsupported",
        "shape.json": "invalid content",
        "missing.json": "lacks field",
        "nan.json": "not valid JSON|non-finite",
        "list.json": "not a ctrl_uncertain",
    }
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(ValueError, match=matches[name]):
            UncertainStateSpace.load(tmp_path / name)
    with pytest.raises(ValueError, match="cannot read"):
        UncertainStateSpace.load(tmp_path / "absent.json")
    with pytest.raises(ValueError, match="does not exist"):
        uss3.save(tmp_path / "no" / "such" / "u.json")


def test_to_mat_round_trip(uss3, tmp_path):
    from scipy.io import loadmat

    path = tmp_path / "u.mat"
    uss3.to_mat(path)
    assert sorted(os.listdir(tmp_path)) == ["u.mat"]
    m = loadmat(path)
    assert np.array_equal(m["A0"], uss3.nominal.A) and np.array_equal(m["D0"], uss3.nominal.D)
    assert m["S"].shape == (11, 12, 3)
    assert np.array_equal(m["S"][:, :, 1], uss3.basis[1])
    assert [str(x[0]) for x in m["names"].ravel()] == list(uss3.names)
    blocks = tuple(int(b) for b in m["blocks"].ravel())
    M = control.ss(m["MA"], m["MB"], m["MC"], m["MD"])
    d = np.array([0.5, -0.25, 1.0])
    closed = lft(M, d, blocks)
    ref = uss3(d)
    for X in "ABCD":
        assert np.allclose(getattr(closed, X), getattr(ref, X), rtol=1e-12, atol=0)
    with pytest.raises(ValueError, match="does not exist"):
        uss3.to_mat(tmp_path / "missing" / "u.mat")


def test_bad_seed(uss3):
    with pytest.raises(ValueError, match="seed"):
        uss3.sample_delta(3, seed="abc")


def test_from_models_warns_when_the_box_holds_unstable_plants():
    # four stable lightly damped plants whose box (k = 2, eq. 36/44-46) has a corner
    # with −2ζωn > 0: the characterisation says so; a batch whose box is stable is quiet
    import warnings

    def plant(w, z):
        return control.ss([[0, 1], [-w, -z]], [[0], [1.0]], [[1.0, 0]], [[0.0]])

    pts = ((3.0, 0.02), (5.0, 0.4), (4.0, 0.01), (4.5, 0.05))
    models = [plant(*p) for p in pts]
    with pytest.warns(UserWarning, match="open-loop unstable although every model is stable"):
        u = UncertainStateSpace.from_models(models, n_params=2, stable_box=False)
    corners = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
    assert np.max(np.linalg.eigvals(u.matrices(corners)[:, :2, :2]).real) > 0  # the truth
    # default: the crossing damping entry is contracted to end at the plants' extreme
    with pytest.warns(UserWarning, match=r"A\[1, 1\] .* crossed zero") as rec:
        s = UncertainStateSpace.from_models(models, n_params=2)
    assert not any("open-loop unstable" in str(w.message) for w in rec)
    box = s.matrices(corners)[:, :2, :2]
    assert np.max(np.linalg.eigvals(box).real) < 0
    # its range over the box (vertices: linear in δ) ends at the plants' −min z; its
    # other end and every other entry are the paper's box
    assert np.isclose(box[:, 1, 1].max(), -0.01) and np.isclose(
        box[:, 1, 1].min(), u.matrices(corners)[:, 1, 1].min()
    )
    assert np.array_equal(s.basis[:, 1, 0], u.basis[:, 1, 0])
    assert np.array_equal(s.nominal.B, u.nominal.B)
    with pytest.raises(ValueError, match="stable_box"):
        UncertainStateSpace.from_models(models, n_params=2, stable_box="yes")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        UncertainStateSpace.from_models([plant(w, 0.1) for w in (3.0, 4.0, 5.0)])
