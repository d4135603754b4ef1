"""Stabilising a whole box before its H2 design (robust/_stabilise.py)."""

import importlib
import warnings

import control
import numpy as np
import pytest

from ctrl_uncertain.robust import robust_h2syn
from ctrl_uncertain.robust._scenarios import _bfgs, _pack_theta, _Scenarios, _schur, _unpack_theta
from ctrl_uncertain.robust._stabilise import (
    _dominant_gradient,
    abscissa_barrier,
    stabilise_box,
    stability_excess,
)
from ctrl_uncertain.robust._synthesis_steps import _too_slow
from ctrl_uncertain.robust.discrete import _DiscreteScenarios
from ctrl_uncertain.uncertainty import UncertainStateSpace

synthesis = importlib.import_module("ctrl_uncertain.robust.synthesis")


def _scalar_scenarios(gain):
    """x⁺ = (1 + δ/2) x + w + gain·u, y = x + v (z = x): scenarios of δ."""

    def scenarios(deltas):
        d = np.asarray(deltas, float).reshape(-1, 1)
        S = np.zeros((d.shape[0], 3, 4))
        S[:, 0, 0] = 1.0 + 0.5 * d[:, 0]
        S[:, 0, 1], S[:, 0, 3] = 1.0, gain  # B1 (w), B2 (u)
        S[:, 1, 0], S[:, 2, 0], S[:, 2, 2] = 1.0, 1.0, 1.0  # C1, C2, D21 (v)
        return _DiscreteScenarios(S, 1, 1, 2)

    return scenarios


def abscissa(sc, a, b, c, d):
    return sc.abscissa(a, b, c, d)


def unpack(th, nk):
    return (*_unpack_theta(th, nk, 1, 1), None)


def pack(a, b, c, d):
    return _pack_theta(a, b, c)


@pytest.mark.parametrize("discrete", [True, False])
def test_stability_excess_gradient_matches_finite_differences(discrete):
    rng = np.random.default_rng(0)
    n, nz, nw, ny, nu, nk = 6, 2, 2, 1, 2, 3
    S = 0.4 * rng.standard_normal((2, n + nz + ny, n + nw + nu))
    if discrete:
        S[:, n + nz :, n + nw :] = 0.0  # D22 = 0 for a controller with feedthrough
        sc = _DiscreteScenarios(S, n, nz, nw)
    else:
        sc = _Scenarios(S, n, nz, nw)
    K = [0.5 * rng.standard_normal((nk, nk)), rng.standard_normal((nk, ny))]
    K += [rng.standard_normal((nu, nk)), 0.3 * rng.standard_normal((nu, ny))]
    if not discrete:
        K[3] = None
    phi, grads = stability_excess(sc, *K, 0.5, discrete)
    assert phi > 0  # random loops: eigenvalues beyond the degree
    dirs = [rng.standard_normal(np.shape(m)) for m in K[:3]]
    dirs.append(rng.standard_normal((nu, ny)) if discrete else None)
    h = 1e-6

    def at(t):
        m = [x + t * e for x, e in zip(K[:3], dirs[:3], strict=True)]
        return stability_excess(sc, *m, None if K[3] is None else K[3] + t * dirs[3], 0.5,
                                discrete)[0]  # fmt: skip

    fd = (at(h) - at(-h)) / (2 * h)
    an = sum(np.sum(g * e) for g, e in zip(grads[:3], dirs[:3], strict=True))
    if discrete:
        an += np.sum(grads[3] * dirs[3])
    assert an == pytest.approx(fd, rel=1e-6)


def test_stability_excess_is_zero_inside_the_degree():
    # x⁺ = 0.5 x + u, y = x, with the static-gain-free controller A_K = 0.2: |λ| = 0.5, 0.2
    S = np.zeros((1, 3, 3))
    S[0, 0, 0], S[0, 0, 2], S[0, 2, 0] = 0.5, 1.0, 1.0
    sc = _DiscreteScenarios(S, 1, 1, 1)
    K = (np.array([[0.2]]), np.zeros((1, 1)), np.zeros((1, 1)), None)
    assert stability_excess(sc, *K, -np.log(0.6), True)[0] == 0.0
    # degree ln(1/0.4): only λ = 0.5 exceeds it, by ln 0.5 − ln 0.4
    phi, _ = stability_excess(sc, *K, -np.log(0.4), True)
    assert phi == pytest.approx(np.log(0.5 / 0.4) ** 2)


def test_stabilise_box_stabilises_every_point_of_an_unstable_box():
    # x⁺ = a x + u + w, y = x + v, a ∈ [0.5, 1.5]; the start (A_K, B_K, C_K) = (0, ½, −½)
    # has λ² − aλ + ¼ = 0: |λ| = 1.31 at a = 1.5; a first-order controller stabilising
    # every a exists (u = −a₀ x̂ would do for a known a₀)
    scenarios = _scalar_scenarios(1.0)
    core = np.array([[-1.0], [1.0]])
    deltas = np.linspace(-1.0, 1.0, 41)[:, None]
    th0 = np.array([0.0, 0.5, -0.5])
    assert np.max(abscissa(scenarios(deltas), *unpack(th0, 1))) >= 0
    th = stabilise_box(scenarios, core, deltas, th0, pack, unpack, 1, 0.05, 1e-6, abscissa,
                       True, 50)  # fmt: skip
    assert th is not None
    assert np.max(abscissa(scenarios(deltas), *unpack(th, 1))) < -1e-6


def _uncertain_toy():
    A = np.array([[1.2, 0.3], [-0.4, 0.7]])
    B = np.array([[0.5, 0.0, 0.0], [1.0, 0.0, 1.0]])
    C = np.array([[1.0, 0.5], [0.0, 0.0], [1.0, 0.0]])
    D = np.array([[0, 0, 0], [0, 0, 0.5], [0, 0.3, 0]])
    S1, S2 = np.zeros((5, 5)), np.zeros((5, 5))
    S1[0, 0], S2[1, 4] = 0.4, 0.2  # uncertain pole and control gain
    return UncertainStateSpace(control.ss(A, B, C, D, 0.1), [S1, S2])


def test_too_slow_projects_the_last_growth():
    assert not _too_slow([], 0.1, 12)
    assert _too_slow([0.5], 0.45, 12)  # shrinking
    assert not _too_slow([0.2], 0.4, 12)  # doubling: 0.4 · 2^10 ≥ 1
    assert not _too_slow([0.4], 0.44, 12)  # 0.44 · 1.1^10 = 1.14 ≥ 1 ...
    assert _too_slow([0.4], 0.44, 10)  # ... 0.44 · 1.1^8 = 0.94 < 1
    assert _too_slow([0.6], 0.8, 2)  # no stage left after this one


def test_first_stage_stabilises_the_full_box_and_the_continuation_is_the_fallback(
    monkeypatch,
):
    # the nominal start stabilises only 62 % of the box: the first stage stabilises
    # all of it (HIFOO's first phase), then designs on it; when that phase fails the
    # continuation (0.62 -> 0.82 -> ... -> 1) reaches the same design in more stages
    u = _uncertain_toy()
    # (30 iterations a stage: with BFGS's first inverse Hessian scaled by the measured
    # curvature the first phase needs 30 on this 4-parameter toy, 2.68 after 15)
    opts = {"order": 1, "feedthrough": True, "max_iter": 30, "n_samples": 10,
            "analysis_samples": 20, "bound": False}  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # no "stages stalled"
        first = robust_h2syn(u, 1, 1, **opts)
    assert first.history["stage_alpha"][0] == 1.0 and first.analysis.robustly_stable
    monkeypatch.setattr(synthesis, "stabilise_box", lambda *args, **kw: None)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        cont = robust_h2syn(u, 1, 1, **opts)
    alpha = cont.history["stage_alpha"]
    assert alpha[0] < 0.7 and alpha[-1] == 1.0 and len(alpha) > len(first.history["stage_alpha"])
    assert cont.analysis.robustly_stable
    assert first.worst_h2 == pytest.approx(cont.worst_h2, rel=0.02)


@pytest.mark.parametrize("discrete", [True, False])
@pytest.mark.parametrize("seed", range(4))
def test_dominant_eigenvalue_gradient_from_the_schur_form(discrete, seed):
    # ∂x/∂A of the dominant eigenvalue (trexc + trsyl on the Schur form, O(n²)) against
    # central differences of the eigenvalues themselves; real and complex dominant ones
    rng = np.random.default_rng(seed)
    A = 0.3 * rng.standard_normal((12, 12))

    def measure(M):
        ev = np.linalg.eigvals(M)
        return np.max(np.log(np.abs(ev)) if discrete else ev.real)

    T, U = _schur(A)
    x, G = _dominant_gradient(A, T, U, discrete)
    assert x == pytest.approx(measure(A), abs=1e-12)
    E = rng.standard_normal(A.shape)
    h = 1e-7
    fd = (measure(A + h * E) - measure(A - h * E)) / (2 * h)
    assert np.sum(G * E) == pytest.approx(fd, rel=1e-5)


def test_abscissa_barrier_is_zero_off_the_edge_and_steepens_towards_it():
    # x⁺ = a x + u, y = x, controller A_K = 0.2 (no coupling): ln|λ| = ln a, ln 0.2
    def scen(a):
        S = np.zeros((1, 3, 3))
        S[0, 0, 0], S[0, 0, 2], S[0, 2, 0] = a, 1.0, 1.0
        return _DiscreteScenarios(S, 1, 1, 1)

    K = (np.array([[0.2]]), np.zeros((1, 1)), np.zeros((1, 1)), None)
    margin, degree = 1e-6, 1e-5

    def psi(a):
        forms: list = []
        sc = scen(a)
        sc.cost(*K[:3], False, margin=margin, forms=forms)
        return abscissa_barrier(forms, sc, K[1], K[2], degree, margin, True)

    assert psi(np.exp(-2e-5))[0] == 0.0  # below the band
    values = [psi(np.exp(-x))[0] for x in (8e-6, 4e-6, 2e-6, 1.1e-6)]
    assert np.all(np.diff(values) > 0)
    u = (1.1e-6 - margin) / (degree - margin)
    assert values[-1] == pytest.approx(np.log(u) ** 2, rel=1e-6)
    # the pole is the plant's own, decoupled from A_K: only a static gain D_K moves it
    # (x⁺ = (a + D_K) x), pushing it inwards
    grads = psi(np.exp(-2e-6))[1]()
    assert all(np.all(g == 0) for g in grads[:3]) and grads[3][0, 0] > 0


def test_line_search_goes_on_from_twice_the_last_accepted_step():
    # f = (x − 5)² on x < 0.3 (inf beyond): the minimiser runs into the edge and the
    # accepted steps shrink; after a failed full step the search resumes from twice the
    # last accepted step (here far below the halving sequence 1/2, 1/4, ...)
    trials, history = [], []

    def fun(th):
        x = float(th[0])
        f = np.inf if x >= 0.3 else (x - 5.0) ** 2
        trials.append((x, f))
        return f, (None if x >= 0.3 else np.array([2.0 * (x - 5.0)]))

    _bfgs(fun, np.array([0.0]), 4, lambda th: True, history)
    points = [0.0] + [next(x for x, f in trials if f == h) for h in history]
    steps, starts = [], []
    for k in range(1, len(points)):
        # trials of iteration k: after the point it starts from, up to its accepted one
        i0 = next(i for i, (x, _) in enumerate(trials) if x == points[k - 1])
        i1 = next(i for i, (x, _) in enumerate(trials) if x == points[k])
        p = trials[i0 + 1][0] - points[k - 1]  # the full step (t = 1) comes first
        steps.append((points[k] - points[k - 1]) / p)
        starts.append((trials[i0 + 2][0] - points[k - 1]) / p if i1 > i0 + 1 else None)
    assert len(steps) >= 3 and steps[-1] < 0.05
    for k in range(1, len(steps)):
        if starts[k] is not None:
            assert starts[k] == pytest.approx(min(0.5, 2.0 * steps[k - 1]), rel=1e-9)
    assert max(x for x, f in trials if np.isfinite(f)) < 0.3


def test_a_truncated_start_that_destabilises_the_nominal_plant_is_stabilised_first():
    # x⁺ = x + b u + w, y = x + v at δ = 0; the start (A_K, B_K, C_K) = (0, ½, ½) has
    # eigenvalues (1 ± √2)/2 (1.21: unstable); the full-order design (0, ½, −½) has
    # |λ| = ½. With b = 0 the plant's unstable mode is out of any controller's reach.
    from ctrl_uncertain.robust._synthesis_steps import _stabilised_start

    scen_for_gain = _scalar_scenarios
    full = (np.zeros((1, 1)), np.array([[0.5]]), np.array([[-0.5]]), None)
    start = (np.zeros((1, 1)), np.array([[0.5]]), np.array([[0.5]]), None)
    nominal = np.zeros((1, 1))
    assert abscissa(scen_for_gain(1.0)(nominal), *start)[0] > 0
    K = _stabilised_start(scen_for_gain(1.0), abscissa, full, start, pack, unpack, 1, 1,
                          False, True, 50)  # fmt: skip
    # stable with the synthesis margin (the target, half the full design's degree
    # ½ ln 2, drives φ; success is read on the margin, as for the box)
    assert abscissa(scen_for_gain(1.0)(nominal), *K)[0] < -1e-6
    with pytest.raises(ValueError, match="use a larger order"):
        _stabilised_start(scen_for_gain(0.0), abscissa, full, start, pack, unpack, 1, 1,
                          False, True, 20)  # fmt: skip
