"""Batched frequency responses equal substitution + control.frequency_response to 1e-12."""

import control
import numpy as np
import pytest
import scipy.linalg as sla

from ctrl_uncertain.uncertainty import UncertainStateSpace, modal_kernel, sampling

OMEGA = np.linspace(2 * np.pi * 100, 2 * np.pi * 25e3, 300)


def _reference(uss, omega, delta):
    """Substitute each δ and call python-control's own frequency response."""
    return np.stack(
        [control.frequency_response(uss(d, allow_outside=True), omega).frdata for d in delta]
    )


def _rel(a, b):
    return float(np.max(np.abs(a - b) / np.abs(b)))


@pytest.fixture(autouse=True)
def _small_chunks(monkeypatch):
    """Chunks of a few samples, so that few samples exercise many chunks on two threads."""
    monkeypatch.setattr(sampling, "_CACHE_DOUBLES", 3 * 11 * OMEGA.size)
    monkeypatch.setattr(sampling, "_n_threads", lambda n_chunks: min(2, n_chunks))


@pytest.fixture(autouse=True, params=["numpy", "compiled"])
def kernel_path(request, monkeypatch):
    """Every test on the numpy path and on the compiled (numba) kernel, from any size."""
    if request.param == "compiled":
        if not modal_kernel.available():
            pytest.skip("numba is not installed: the compiled kernel is not used")
        monkeypatch.setattr(sampling, "_MIN_COMPILED", 0)
    else:
        monkeypatch.setattr(sampling, "_MIN_COMPILED", 10**18)
    return request.param


def _modal(rng, n_modes, rigid=True, position_output=True, real_poles=0, ny=1, nu=2):
    """A random modal plant: 2x2 blocks (x, ẋ), optional rigid body and real poles."""
    blocks, Bs, Cs = [], [], []
    if rigid:
        blocks.append(np.array([[0.0, 1.0], [0.0, 0.0]]))
    for w, z in zip(
        2 * np.pi * rng.uniform(3e3, 20e3, n_modes), rng.uniform(0.005, 0.05, n_modes), strict=True
    ):
        blocks.append(np.array([[0.0, 1.0], [-(w**2), -2 * z * w]]))
    for _ in blocks:
        b = np.zeros((2, nu))
        b[1] = rng.uniform(-1, 1, nu) * 1e9
        c = np.zeros((ny, 2))
        c[:, 0 if position_output else 1] = rng.uniform(0.5, 1.5, ny)
        if not position_output:
            b[0] = rng.uniform(-1, 1, nu) * 1e5  # B drives position too: P_k = C_k B_k != 0
        Bs.append(b)
        Cs.append(c)
    for _ in range(real_poles):
        blocks.append(np.array([[-2 * np.pi * rng.uniform(1e3, 3e4)]]))
        Bs.append(rng.uniform(-1, 1, (1, nu)) * 1e4)
        Cs.append(rng.uniform(-1, 1, (ny, 1)))
    A = sla.block_diag(*blocks)
    return A, np.vstack(Bs), np.hstack(Cs), rng.uniform(-0.1, 0.1, (ny, nu))


def _uncertain(A, B, C, D, rng, k=3, certain_rows=()):
    """Affine uncertainty on every nonzero entry except the structural ones (1s, rows given)."""
    n = A.shape[0]
    S0 = np.block([[A, B], [C, D]])
    mask = (S0 != 0) & (S0 != 1.0)
    mask[list(certain_rows), :n] = False
    basis = [0.02 * S0 * mask * rng.uniform(-1, 1, S0.shape) for _ in range(k)]
    return UncertainStateSpace(control.ss(A, B, C, D), basis)


@pytest.mark.parametrize(
    ("seed", "position_output", "real_poles"),
    [(0, True, 0), (1, True, 2), (2, False, 0), (3, False, 1)],
)
def test_modal_path_equals_substitution(seed, position_output, real_poles):
    rng = np.random.default_rng(seed)
    A, B, C, D = _modal(rng, 4, position_output=position_output, real_poles=real_poles)
    uss = _uncertain(A, B, C, D, rng)
    n = uss.shape[0]
    pattern = (uss.nominal.A != 0) | np.any(uss.basis[:, :n, :n] != 0, axis=0)
    assert sampling._modal_blocks(pattern) is not None  # the basis keeps the block pattern
    delta = uss.sample_delta(40, seed=seed)
    frf = uss.frequency_response(OMEGA, delta=delta)
    assert frf.shape == (40, 1, 2, OMEGA.size)
    assert _rel(frf, _reference(uss, OMEGA, delta)) < 1e-12


def test_modal_path_mimo_and_every_block_certain():
    rng = np.random.default_rng(4)
    A, B, C, D = _modal(rng, 3, ny=2, nu=3)
    # only B, C, D uncertain: every A-block is evaluated once per thread
    uss = _uncertain(A, B, C, D, rng, certain_rows=range(A.shape[0]))
    delta = uss.sample_delta(25, seed=1)
    assert _rel(uss.frequency_response(OMEGA, delta=delta), _reference(uss, OMEGA, delta)) < 1e-12
    # and with uncertain frequencies, outside the unit box too
    uss = _uncertain(A, B, C, D, rng)
    delta = 3.0 * uss.sample_delta(25, seed=2)
    assert _rel(uss.frequency_response(OMEGA, delta=delta), _reference(uss, OMEGA, delta)) < 1e-12


@pytest.mark.parametrize(
    ("ny", "nu", "position_output"), [(1, 1, False), (1, 3, True), (3, 1, False)]
)
def test_modal_path_odd_channel_counts(ny, nu, position_output):
    # the compiled kernel takes channels in pairs: an odd count leaves a padded row
    rng = np.random.default_rng(10 + ny + nu)
    A, B, C, D = _modal(rng, 3, position_output=position_output, real_poles=1, ny=ny, nu=nu)
    uss = _uncertain(A, B, C, D, rng)
    delta = uss.sample_delta(15, seed=3)
    frf = uss.frequency_response(OMEGA, delta=delta)
    assert frf.shape == (15, ny, nu, OMEGA.size)
    assert _rel(frf, _reference(uss, OMEGA, delta)) < 1e-12


def test_general_path_when_the_basis_breaks_the_block_pattern():
    rng = np.random.default_rng(5)
    A, B, C, D = _modal(rng, 3)
    uss0 = _uncertain(A, B, C, D, rng)
    n = A.shape[0]
    coupling = np.zeros_like(uss0.basis[0])
    coupling[3, 4] = -1e6  # couples the first flexible mode with the second
    uss = UncertainStateSpace(uss0.nominal, [*uss0.basis, coupling])
    pattern = (uss.nominal.A != 0) | np.any(uss.basis[:, :n, :n] != 0, axis=0)
    assert sampling._modal_blocks(pattern) is None
    delta = uss.sample_delta(20, seed=3)
    assert _rel(uss.frequency_response(OMEGA, delta=delta), _reference(uss, OMEGA, delta)) < 1e-12
    # a dense, non-modal model
    Ad = -np.eye(5) * 3 + rng.normal(size=(5, 5))
    nom = control.ss(Ad, rng.normal(size=(5, 2)), rng.normal(size=(2, 5)), rng.normal(size=(2, 2)))
    dense = UncertainStateSpace(nom, [0.1 * rng.normal(size=(7, 7)) for _ in range(2)])
    w = np.logspace(-1, 2, 60)
    delta = dense.sample_delta(30, seed=4)
    assert _rel(dense.frequency_response(w, delta=delta), _reference(dense, w, delta)) < 1e-12


def test_threads_and_chunks_do_not_change_the_result(monkeypatch):
    rng = np.random.default_rng(6)
    uss = _uncertain(*_modal(rng, 4), rng)
    delta = uss.sample_delta(37, seed=5)  # not a multiple of the chunk
    two = uss.frequency_response(OMEGA, delta=delta)
    monkeypatch.setattr(sampling, "_n_threads", lambda n_chunks: 1)
    monkeypatch.setattr(sampling, "_CACHE_DOUBLES", 10**9)
    one = uss.frequency_response(OMEGA, delta=delta)
    assert _rel(two, one) < 1e-14


def test_undamped_pole_on_the_grid_is_a_clear_error():
    A = np.array([[0.0, 1.0], [-4.0, 0.0]])
    basis = np.zeros((3, 3))
    basis[1, 0] = -1.0
    uss = UncertainStateSpace(control.ss(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]]), [basis])
    with pytest.raises(ValueError, match="omega"):
        uss.frequency_response([1.0, 2.0, 3.0], delta=np.zeros((8, 1)))


def test_compiled_kernel_equals_numpy_path(monkeypatch):
    """The fused kernel and the matmul path compute the same sums (both P = 0 and P != 0)."""
    if not modal_kernel.available():
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(8)
    for position_output in (True, False):
        uss = _uncertain(*_modal(rng, 5, position_output=position_output, real_poles=1), rng)
        delta = uss.sample_delta(25, seed=2)
        monkeypatch.setattr(sampling, "_MIN_COMPILED", 0)
        compiled = uss.frequency_response(OMEGA, delta=delta)
        monkeypatch.setattr(sampling, "_MIN_COMPILED", 10**18)
        numpy_path = uss.frequency_response(OMEGA, delta=delta)
        assert _rel(compiled, numpy_path) < 1e-13


def test_environment_variable_switches_the_kernel_off(monkeypatch):
    monkeypatch.setenv("CTRL_UNCERTAIN_NUMBA", "0")
    assert not modal_kernel.available()
    with pytest.raises(RuntimeError, match="numba"):
        modal_kernel.modal_response(
            *(np.zeros((1, 1)),) * 2,
            np.zeros(1),
            *(np.zeros((1, 1, 1)),) * 2,
            np.zeros((1, 1)),
            np.ones(1),
            np.zeros((1, 1, 1), complex),
        )


def test_stacked_realisations_on_both_paths(monkeypatch):
    """batch_frequency_response on stacked S: the compiled kernel equals the numpy path."""
    if not modal_kernel.available():
        pytest.skip("numba is not installed")
    rng = np.random.default_rng(9)
    uss = _uncertain(*_modal(rng, 4, position_output=False, real_poles=1), rng)
    S = uss.matrices(uss.sample_delta(30, seed=1))
    n = uss.shape[0]
    monkeypatch.setattr(sampling, "_MIN_COMPILED", 0)
    compiled = sampling.batch_frequency_response(S, n, OMEGA)
    monkeypatch.setattr(sampling, "_MIN_COMPILED", 10**18)
    assert _rel(compiled, sampling.batch_frequency_response(S, n, OMEGA)) < 1e-13
