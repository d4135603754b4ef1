"""Tests of ctrl_uncertain.uncertainty.lft: exact LFT of the affine uncertain model."""

import control
import numpy as np
import pytest

from ctrl_uncertain.uncertainty import UncertainStateSpace
from ctrl_uncertain.uncertainty.lft import factor_basis, lft


def modal_batch(n_plants=12, seed=0):
    """Canonical modal plants (rigid body + 3 modes, VCM/PZT), correlated variation; the PZT
    rigid-body constant is a structural zero."""
    rng = np.random.default_rng(seed)
    f = 2 * np.pi * np.array([4.4e3, 6.1e3, 14.8e3])
    z = np.array([0.03, 0.015, 0.02])
    b0 = np.array([[2e9, 0.0], [4e8, 1e7], [-1.2e8, 1.5e9], [5e8, 4e9]])
    plants = []
    for _ in range(n_plants):
        c = rng.uniform(-1, 1)
        wn = f * (1 + 0.04 * c + 0.005 * rng.standard_normal(3))
        zeta = z * (1 + 0.2 * c + 0.02 * rng.standard_normal(3))
        b = b0 * (1 + 0.01 * rng.standard_normal(b0.shape))
        A, B, C = np.zeros((8, 8)), np.zeros((8, 2)), np.zeros((1, 8))
        A[0, 1], B[1], C[0, 0] = 1.0, b[0], 1.0
        for k in range(3):
            i = 2 + 2 * k
            A[i, i + 1], A[i + 1, i], A[i + 1, i + 1] = 1.0, -(wn[k] ** 2), -2 * zeta[k] * wn[k]
            B[i + 1], C[0, i] = b[k + 1], 1.0
        D = np.array([[-0.01, 0.4]]) * (1 + 0.01 * rng.standard_normal((1, 2)))
        plants.append(control.ss(A, B, C, D))
    return plants


@pytest.fixture(scope="module")
def uss():
    return UncertainStateSpace.from_models(modal_batch(), n_params=4)


def packed(sys):
    return np.block([[sys.A, sys.B], [sys.C, sys.D]])


def scaled_rank(S):
    row = np.abs(S).max(1)
    row[row == 0] = 1
    S = S / row[:, None]
    col = np.abs(S).max(0)
    col[col == 0] = 1
    return np.linalg.matrix_rank(S / col, tol=1e-10 * np.linalg.norm(S / col, 2))


def test_blocks_are_ranks_and_channels(uss):
    M, blocks = uss.lft()
    assert blocks == tuple(scaled_rank(S) for S in uss.basis)
    r = sum(blocks)
    n, ny, nu = uss.shape
    assert (M.nstates, M.ninputs, M.noutputs) == (n, r + nu, r + ny)
    assert np.all(M.D[:r, :r] == 0)  # D11 = 0: the loop is always well posed
    assert M.input_labels[r:] == uss.nominal.input_labels
    assert M.input_labels[0] == f"w[{uss.names[0]},0]"


def test_closed_lft_equals_substitution(uss):
    M, blocks = uss.lft()
    rng = np.random.default_rng(1)
    worst = 0.0
    for delta in rng.uniform(-1, 1, (20, uss.n_params)):
        closed, ref = packed(lft(M, delta, blocks)), packed(uss(delta))
        worst = max(worst, np.max(np.abs(closed - ref)) / np.max(np.abs(ref)))
        # structural zeros stay exactly zero, every entry agrees to rounding
        assert np.array_equal(closed == 0, ref == 0)
        assert np.all(np.abs(closed - ref) <= 1e-13 * np.abs(ref))
    assert worst < 1e-10


def test_closed_lft_frequency_response(uss):
    M, blocks = uss.lft()
    w = np.linspace(2 * np.pi * 200, 2 * np.pi * 20e3, 300)
    delta = np.array([0.3, -1.0, 0.8, -0.1])
    a = control.frequency_response(lft(M, delta, blocks), w).frdata
    b = control.frequency_response(uss(delta), w).frdata
    assert np.max(np.abs(a - b) / np.abs(b)) < 1e-10


def test_lft_against_transfer_matrix_formula():
    """F_u(M, Δ)(s) = M22 + M21 Δ (I − M11 Δ)⁻¹ M12 at each s, with D11 ≠ 0."""
    rng = np.random.default_rng(2)
    n, r, nu, ny = 4, 3, 2, 2
    A = -2 * np.eye(n) + 0.5 * rng.normal(size=(n, n))
    B = rng.normal(size=(n, r + nu))
    C = rng.normal(size=(r + ny, n))
    D = rng.normal(size=(r + ny, r + nu))
    D[:r, :r] *= 0.2
    M = control.ss(A, B, C, D)
    blocks = (2, 1)
    delta = np.array([0.7, -0.4])
    closed = lft(M, delta, blocks)
    w = np.logspace(-1, 2, 40)
    Mjw = control.frequency_response(M, w).frdata  # (r + ny, r + nu, L)
    Dl = np.diag(np.repeat(delta, blocks))
    got = control.frequency_response(closed, w).frdata
    for idx in range(w.size):
        G = Mjw[:, :, idx]
        ref = G[r:, r:] + G[r:, :r] @ Dl @ np.linalg.solve(np.eye(r) - G[:r, :r] @ Dl, G[:r, r:])
        assert np.allclose(got[:, :, idx], ref, rtol=1e-10, atol=1e-12)


def test_factor_basis_exact_over_wide_scales():
    rng = np.random.default_rng(3)
    scales = 10.0 ** rng.uniform(-2, 10, 7)
    S = (rng.normal(size=(6, 2)) @ rng.normal(size=(2, 7))) * scales  # rank 2, dense
    S2 = np.zeros((6, 7))
    S2[[1, 3], :] = rng.normal(size=(2, 7)) * scales  # two non-zero rows
    (L, R), (L2, R2) = factor_basis([S, S2])
    assert L.shape == (6, 2) and R.shape == (2, 7)
    assert np.all(np.abs(L @ R - S) <= 1e-12 * np.abs(S).max(0))
    assert L2.shape == (6, 2) and np.array_equal(L2 @ R2, S2)
    with pytest.raises(ValueError, match="rtol"):
        factor_basis([S], rtol=0)
    with pytest.raises(ValueError, match="basis"):
        factor_basis(S)


def test_ranges_model_and_certain_model():
    plant = modal_batch(1)[0]
    u = UncertainStateSpace.from_ranges(
        plant, {("A", 3, 2): (-8.5e8, -7.0e8), ("D", 0, 1): (0.3, 0.5)}, recentre=True
    )
    M, blocks = u.lft()
    assert blocks == (1, 1)
    d = np.array([-0.5, 0.9])
    assert np.array_equal(packed(lft(M, d, blocks)) == 0, packed(u(d)) == 0)
    assert np.allclose(packed(lft(M, d, blocks)), packed(u(d)), rtol=1e-14, atol=0)
    certain = UncertainStateSpace(plant, [])
    M0, b0 = certain.lft()
    assert b0 == () and np.array_equal(packed(lft(M0, [], b0)), packed(plant))


def test_lft_errors(uss):
    M, blocks = uss.lft()
    with pytest.raises(ValueError, match="delta: expected 4 values"):
        lft(M, np.zeros(3), blocks)
    with pytest.raises(ValueError, match="exceeds M's channels"):
        lft(M, np.zeros(4), [100, 1, 1, 1])
    with pytest.raises(ValueError, match=r"blocks\[0\]"):
        lft(M, np.zeros(4), [-1, 1, 1, 1])
    with pytest.raises(ValueError, match="non-finite"):
        lft(M, [np.nan, 0, 0, 0], blocks)
    with pytest.raises(TypeError, match="M"):
        lft(M.A, np.zeros(4), blocks)
    bad = control.ss([[-1.0]], [[1.0, 1.0]], [[1.0], [1.0]], [[1.0, 0.0], [0.0, 0.0]])
    with pytest.raises(ValueError, match="ill-posed"):
        lft(bad, [1.0], [1])
    with pytest.raises(ValueError, match="rtol"):
        uss.lft(rtol=2.0)


def _cells(m, key):
    return [str(x[0]) if np.size(x) else "" for x in m[key].ravel()]


def _transfer(A, B, C, D, w):
    """C (jωI − A)⁻¹ B + D at one frequency (plain numpy)."""
    return C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D


@pytest.mark.parametrize("kind", ["ranges", "models"])
def test_mat_file_rebuilds_matlab_lft_with_names(kind, tmp_path):
    """lft.mat read as MATLAB would: ``ureal(name, centre, 'Range', range)`` normalised,
    ``Delta = blkdiag(d_i I)``, ``lft(Delta, M)`` = F_u(M, Delta) evaluated from M's own
    transfer matrix (no Octave), against ``uss(δ)``; and the substitution route."""
    from scipy.io import loadmat

    plants = modal_batch()
    labelled = [
        control.ss(p.A, p.B, p.C, p.D, inputs=["vcm", "pzt"], outputs=["pes"]) for p in plants
    ]
    if kind == "ranges":
        w2 = -labelled[0].A[3, 2]
        b = labelled[0].B[3, 1]
        u = UncertainStateSpace.from_ranges(
            labelled[0],
            {("A", 3, 2): (-1.1 * w2, -0.9 * w2), ("B", 3, 1): (0.8 * b, 1.2 * b)},
            names=["stiffness", "pzt_gain"],
        )
    else:
        u = UncertainStateSpace.from_models(labelled, n_params=3, names=["a", "b", "c"])
    path = tmp_path / "lft.mat"
    u.to_mat(path)
    m = loadmat(path)
    assert _cells(m, "names") == list(u.names)
    assert _cells(m, "input_labels") == ["vcm", "pzt"] and _cells(m, "output_labels") == ["pes"]
    r = int(m["blocks"].sum())
    assert _cells(m, "M_inputs")[r:] == ["vcm", "pzt"] and _cells(m, "M_outputs")[r:] == ["pes"]
    ranges, centres, half = m["ranges"], m["centres"].ravel(), m["halfwidths"].ravel()
    if kind == "ranges":
        assert np.allclose(ranges, [u.ranges["stiffness"], u.ranges["pzt_gain"]], rtol=1e-15)
    else:
        assert np.array_equal(ranges, [[-1.0, 1.0]] * 3)
    rng = np.random.default_rng(4)
    blocks = [int(x) for x in m["blocks"].ravel()]
    for _ in range(3):
        phys = centres + half * rng.uniform(-1, 1, size=centres.size)  # ureal values
        d = (phys - centres) / half  # MATLAB: (p - centre) / halfwidth
        Delta = np.diag(np.repeat(d, blocks))
        ref = u(d)
        for w in (2 * np.pi * 700.0, 2 * np.pi * 6.1e3, 2 * np.pi * 1.5e4):
            Mw = _transfer(m["MA"], m["MB"], m["MC"], m["MD"], w)
            M11, M12, M21, M22 = Mw[:r, :r], Mw[:r, r:], Mw[r:, :r], Mw[r:, r:]
            Fu = M22 + M21 @ Delta @ np.linalg.solve(np.eye(r) - M11 @ Delta, M12)
            G = _transfer(ref.A, ref.B, ref.C, ref.D, w)
            assert np.allclose(Fu, G, rtol=1e-9, atol=1e-12 * np.abs(G).max())
        n = int(m["n"].item())
        # the substitution route: [A0 B0; C0 D0] + sum_i d_i S(:, :, i)
        subst = np.block([[m["A0"], m["B0"]], [m["C0"], m["D0"]]]) + m["S"] @ d
        assert subst.shape == (n + 1, n + 2)
        assert np.allclose(subst, packed(ref), rtol=1e-12, atol=0)
    if kind == "ranges":  # physical values of the file give u.substitute(physical=True)
        p0 = centres + 0.3 * half
        via_names = u.substitute(physical=True, **dict(zip(u.names, p0, strict=True)))
        assert np.allclose(packed(via_names), packed(u(np.full(2, 0.3))), rtol=1e-12)
