"""robust_h2syn computes each δ's exact scenario once (_ScenarioMemo)."""

import control
import numpy as np
import pytest

from ctrl_uncertain import UncertainStateSpace
from ctrl_uncertain.robust import robust_h2syn, sampled_problem
from ctrl_uncertain.robust._synthesis_steps import _ScenarioMemo


def _sampled():
    g = control.ss([[0.0, 1.0], [-4e6, -400.0]], [[0.0, 0.0], [1e6, 2e6]],
                   [[1.0, 0.0]], [[0.0, 0.0]], inputs=["vcm", "pzt"])  # fmt: skip
    u = UncertainStateSpace.from_ranges(
        g, {("A", 1, 0): (-4.4e6, -3.6e6), ("B", 1, 1): (1.6e6, 2.4e6)}
    )
    return sampled_problem(u, 1e-4, 2e-5)


class _Counting:
    def __init__(self, f):
        self.f, self.rows = f, 0

    def __call__(self, deltas):
        self.rows += np.shape(deltas)[0]
        return self.f(deltas)


def test_memo_gives_the_direct_matrices_and_computes_each_delta_once():
    sp = _sampled()
    shape = sp.matrices(np.zeros((1, 2))).shape[1:]
    calls = _Counting(sp.matrices)
    memo = _ScenarioMemo(calls, shape)
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-1, 1, (5, 2)), rng.uniform(-1, 1, (3, 2))
    first = memo(a)
    # repeated rows, old and new ones in one call, and a scaled copy (another δ)
    mixed = np.vstack([b, a[[4, 1]], b[:1], 0.5 * a[:1]])
    got = memo(mixed)
    assert calls.rows == 5 + 3 + 1
    assert np.array_equal(first, sp.matrices(a))
    assert np.array_equal(got, sp.matrices(mixed))
    with pytest.raises(ValueError, match="scenarios: returned shape"):
        _ScenarioMemo(lambda d: np.zeros((len(d), 3, 3)), shape)(a)
    # a bounded memo drops the oldest and still answers (recomputing them)
    small = _ScenarioMemo(_Counting(sp.matrices), shape, max_bytes=8 * 3 * np.prod(shape))
    assert np.array_equal(small(a), first) and len(small.held) == 3
    assert np.array_equal(small(a[:2]), first[:2]) and small.scenarios.rows == 7


def test_robust_h2syn_with_exact_scenarios_asks_for_each_delta_once():
    sp = _sampled()
    calls = _Counting(sp.matrices)
    opts = {"max_iter": 5, "n_samples": 6, "analysis_samples": 10, "max_stages": 3,
            "bound": False, "progress": False, "seed": 1}  # fmt: skip
    r = robust_h2syn(sp.P, 1, 2, scenarios=calls, **opts)
    ref = robust_h2syn(sp.P, 1, 2, scenarios=sp.matrices, **opts)
    assert r.history["cost"] == ref.history["cost"]
    assert r.analysis.worst == ref.analysis.worst
    # at most: 5 base points, 6 samples per stage, 10 check and 10 analysis samples
    # (each asked for several times: 111 rows without the memo)
    stages = len(r.history["stage_alpha"])
    assert calls.rows <= 5 + stages * 6 + 2 * 10
