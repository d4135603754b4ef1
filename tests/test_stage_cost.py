"""The scenario costs of robust_h2syn split with a worker process (n_jobs=2)."""

import os

import numpy as np
import pytest
from test_stabilise import _uncertain_toy

from ctrl_uncertain.robust import robust_h2syn
from ctrl_uncertain.robust._stage_cost import StageCost, WorkerPool
from ctrl_uncertain.robust.discrete import _DiscreteScenarios


def _scenarios(N, seed=0):
    rng = np.random.default_rng(seed)
    n, nz, nw = 4, 2, 2
    S = 0.5 * rng.standard_normal((N, n + nz + 1, n + nw + 2))
    S[:, n + nz :, n + nw :] = 0.0  # D22 = 0
    S[:, :n, :n] = 0.5 * np.eye(n) + 0.1 * rng.standard_normal((N, n, n))
    return _DiscreteScenarios(S, n, nz, nw)


def test_split_costs_and_gradients_equal_the_single_process_ones():
    scen = _scenarios(7)
    rng = np.random.default_rng(1)
    K = (0.1 * rng.standard_normal((3, 3)), 0.2 * rng.standard_normal((3, 1)),
         0.2 * rng.standard_normal((2, 3)), 0.05 * rng.standard_normal((2, 1)))  # fmt: skip
    one = StageCost(scen, True, 1e-5, 1e-6)
    pool = WorkerPool()
    try:
        two = StageCost(scen, True, 1e-5, 1e-6, pool)
        J1, psi1, g1 = one(*K)
        J2, psi2, g2 = two(*K)
        assert J1 is not None and np.array_equal(J1, J2) and psi1 == psi2
        floor = np.median(J1)  # scenarios below it get no adjoint, in both
        (gs1, gp1), (gs2, gp2) = g1(floor), g2(floor)
        assert all(np.array_equal(a, b) for a, b in zip(gs1, gs2, strict=True))
        assert gp1 is None and gp2 is None
        assert np.all(gs1[0][J1 < floor] == 0) and np.any(gs1[0][J1 >= floor] != 0)
        # a destabilising controller: no cost from either part
        bad = (K[0] + 5.0 * np.eye(3), *K[1:])
        assert one(*bad)[0] is None and two(*bad)[0] is None
        # the worker reports its errors
        with pytest.raises(RuntimeError, match="worker process failed"):
            pool.call("nonsense")
    finally:
        pool.close()
    assert pool.proc.poll() is not None  # stopped


def test_robust_h2syn_with_two_processes_gives_the_same_design():
    u = _uncertain_toy()
    opts = {"order": 1, "feedthrough": True, "max_iter": 10, "n_samples": 10,
            "analysis_samples": 20, "bound": False, "progress": False}  # fmt: skip
    r1 = robust_h2syn(u, 1, 1, **opts)
    r2 = robust_h2syn(u, 1, 1, n_jobs=2, **opts)
    assert r1.history["cost"] == r2.history["cost"]
    for X in "ABCD":
        assert np.array_equal(getattr(r1.K, X), getattr(r2.K, X))
    with pytest.raises(ValueError, match="n_jobs"):
        robust_h2syn(u, 1, 1, n_jobs=3, **opts)


def test_a_part_that_finds_an_unstable_scenario_stops_the_other():
    # scenario 6 (the worker's part: 4..6) is unstable for this controller, every other
    # one is stable: the worker sets the shared flag; a part that sees the flag set
    # gives no cost even for scenarios it would find stable
    scen = _scenarios(7)
    scen.A[6] += 3.0 * np.eye(4)
    K = (0.1 * np.eye(3), np.zeros((3, 1)), np.zeros((2, 3)), np.zeros((2, 1)))
    pool = WorkerPool()
    try:
        two = StageCost(scen, True, 1e-5, 1e-6, pool)
        assert two(*K)[0] is None and pool.stop.is_set()
        ok = StageCost(_scenarios(7), True, 1e-5, 1e-6, pool)  # all stable
        J, _, _ = ok(*K)  # the flag is cleared for each cost
        assert J is not None and np.all(np.isfinite(J)) and not pool.stop.is_set()
        pool.stop.set()
        assert ok.local.cost(*K) == (None, 0.0)  # stopped before its first Schur form
        pool.stop.clear()
        assert ok.local.cost(*K)[0] is not None
        # costs without a margin (the stage's sample) never stop
        pool.stop.set()
        assert StageCost(_scenarios(7), True, None, None, pool).local.cost(*K)[0] is not None
    finally:
        pool.close()
    assert not os.path.exists(pool.stop_path)  # the pool's own file, removed


def test_without_a_temporary_file_the_parts_finish_their_scenarios(monkeypatch):
    def refuse(*args, **kwargs):
        raise OSError("read-only file system")

    monkeypatch.setattr("tempfile.mkstemp", refuse)
    scen = _scenarios(7)
    scen.A[6] += 3.0 * np.eye(4)
    K = (0.1 * np.eye(3), np.zeros((3, 1)), np.zeros((2, 3)), np.zeros((2, 1)))
    pool = WorkerPool()
    try:
        assert pool.stop is None
        assert StageCost(scen, True, 1e-5, 1e-6, pool)(*K)[0] is None
        J = StageCost(_scenarios(7), True, 1e-5, 1e-6, pool)(*K)[0]
        assert np.array_equal(J, StageCost(_scenarios(7), True, 1e-5, 1e-6)(*K)[0])
    finally:
        pool.close()


def test_a_flag_file_that_cannot_be_mapped_is_removed(monkeypatch, tmp_path):
    from ctrl_uncertain.robust import _stage_cost

    def refuse(*args, **kwargs):
        raise OSError("no memory map here")

    made = []
    real = _stage_cost.tempfile.mkstemp
    monkeypatch.setattr(
        _stage_cost.tempfile,
        "mkstemp",
        lambda **kw: made.append(real(dir=tmp_path, **kw)) or made[-1],
    )
    monkeypatch.setattr(_stage_cost.mmap, "mmap", refuse)
    assert _stage_cost._new_flag() == (None, "")
    assert made and not os.path.exists(made[0][1])  # not left behind
