"""Uncertain interconnections against python-control on substituted plants."""

import control
import numpy as np
import pytest

from ctrl_uncertain.robust import append, feedback, lft, parallel, select, series
from ctrl_uncertain.uncertainty import UncertainStateSpace

W = np.array([0.3, 2.0, 7.0])


def _modal_uss(d_uncertain=False):
    """Two-mode modal plant, 1 output, 2 inputs: uncertain ωn² and modal constants."""
    A = np.array([[0, 1, 0, 0], [-4.0, -0.4, 0, 0], [0, 0, 0, 1], [0, 0, -25.0, -1.0]])
    B = np.array([[0, 0], [1.0, 0.2], [0, 0], [0.5, 2.0]])
    C = np.array([[1.0, 0, 1.0, 0]])
    D = np.array([[0.0, 0.1]])
    nom = control.ss(A, B, C, D, inputs=["vcm", "pzt"], outputs=["y"])
    S1 = np.zeros((5, 6))
    S1[1, 0], S1[1, 4] = -0.8, 0.1
    S2 = np.zeros((5, 6))
    S2[3, 2], S2[3, 5] = -3.0, 0.3
    basis = [S1, S2]
    if d_uncertain:
        S3 = np.zeros((5, 6))
        S3[4, 5] = 0.05
        basis.append(S3)
    return UncertainStateSpace(nom, basis)


def _same(sys_a, sys_b):
    fa = np.stack([sys_a(1j * w) for w in W])
    fb = np.stack([sys_b(1j * w) for w in W])
    np.testing.assert_allclose(fa, fb, rtol=1e-10, atol=1e-12)


DELTAS = [np.array([0.0, 0.0]), np.array([1.0, -1.0]), np.array([-0.3, 0.7])]


@pytest.mark.parametrize("delta", DELTAS)
def test_series_parallel_match_control(delta):
    g = _modal_uss()
    w_in = control.append(control.tf2ss([10.0], [1.0, 10.0]), control.tf2ss([5.0], [1.0, 5.0]))
    w_out = control.tf2ss([2.0, 1.0], [1.0, 3.0])
    _same(series(w_in, g)(delta), control.series(w_in, g(delta)))
    _same(series(g, w_out)(delta), control.series(g(delta), w_out))
    other = control.ss([[-2.0]], [[1.0, 1.0]], [[1.0]], [[0.0, 0.5]])
    _same(parallel(g, other)(delta), control.parallel(g(delta), other))
    _same(parallel(g, other, sign=-1)(delta), g(delta) - other)


@pytest.mark.parametrize("delta", DELTAS + [np.array([1.0, 1.0, -1.0])])
def test_feedback_strictly_proper_controller_affine_even_with_uncertain_d(delta):
    g = _modal_uss(d_uncertain=True)
    delta = np.resize(delta, 3)
    K = control.ss(np.diag([-50.0, -80.0]), [[1.0], [2.0]], [[-3.0, 1.0], [0.5, -2.0]], 0)
    for sign in (-1, 1):
        cl = feedback(g, K, sign=sign)
        _same(cl(delta), control.feedback(g(delta), K, sign=sign))


def test_lft_matches_control_lft_with_static_gain_when_c_certain():
    g = _modal_uss()  # B uncertain, C and D certain: B D_K C stays affine
    P = UncertainStateSpace(
        control.ss(
            g.nominal.A,
            np.hstack([g.nominal.B[:, :1], g.nominal.B]),
            np.vstack([g.nominal.C, g.nominal.C]),
            np.array([[0.0, 0.0, 0.1], [0.0, 0.0, 0.1]]),
        ),
        [np.insert(S, 4, S[:, 4], axis=1)[[0, 1, 2, 3, 4, 4]] for S in g.basis],
    )
    Kd = control.ss([], [], [], [[-0.5], [0.2]])
    cl = lft(P, Kd)
    for d in DELTAS:
        _same(cl(d), P(d).lft(Kd))


def test_refuses_non_affine_products():
    nom = control.ss(-1.0, 1.0, 1.0, 0.0)
    both = UncertainStateSpace(nom, [np.array([[0.0, 0.5], [0.5, 0.0]])])  # B and C
    with pytest.raises(ValueError, match="not affine"):
        feedback(both, control.ss([], [], [], [[2.0]]))
    dunc = UncertainStateSpace(nom, [np.array([[0.0, 0.0], [0.0, 0.5]])])  # D
    with pytest.raises(ValueError, match="D22"):
        feedback(dunc, control.ss([], [], [], [[2.0]]))
    with pytest.raises(ValueError, match="not affine"):
        series(both, both)
    # but a strictly proper controller is fine for both
    feedback(both, control.ss(-3.0, 1.0, 1.0, 0.0))


def test_two_uncertain_operands_share_parameters_by_name():
    a = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.5, 0.0])], ["p"])
    b = UncertainStateSpace(control.ss(-2.0, 1.0, 1.0, 0.0), [np.diag([0.3, 0.0])], ["q"])
    c = UncertainStateSpace(control.ss(-3.0, 1.0, 1.0, 0.0), [np.diag([0.1, 0.0])], ["p"])
    s = series(a, b)
    assert s.names == ("p", "q")
    _same(s([0.4, -1.0]), control.series(a([0.4]), b([-1.0])))
    par = parallel(a, c)
    assert par.names == ("p",)
    _same(par([0.6]), control.parallel(a([0.6]), c([0.6])))


def test_select_and_append():
    g = _modal_uss()
    s = select(g, inputs=["pzt"], outputs=[0])
    _same(s([0.2, 0.3]), g([0.2, 0.3])[0, 1])
    ap = append(g, control.tf2ss([1.0], [1.0, 1.0]))
    assert ap.shape == (5, 2, 3)
    with pytest.raises(ValueError, match="inputs"):
        select(g, inputs=["nope"])


def test_bad_arguments():
    g = _modal_uss()
    with pytest.raises(ValueError, match="sys2"):
        series(g, control.ss(-1.0, [[1.0, 1.0]], 1.0, 0.0))  # 1 output into 2 inputs
    with pytest.raises(ValueError, match="sign"):
        parallel(g, g, sign=2)
    with pytest.raises(ValueError, match="sys1"):
        series("abc", g)
    with pytest.raises(ValueError, match="nmeas"):
        lft(g, control.ss([], [], [], np.zeros((3, 3))))
