"""Robust H2 synthesis on an affine uncertain generalised plant.

Nominal design
--------------
:func:`nominal_h2syn` calls :func:`control.h2syn` (SLICOT ``SB10HD``) on the
time-scaled, jointly scaled plant ``P̃(s) = P(ω₀ s)`` (``A/ω₀, B/ω₀, C, D``, then a
diagonal state similarity and scalings of the controls and measurements chosen on
the whole ``[A B; C D]``, :mod:`._scaling`) and maps the controller back,
``K(s) = S_u K̃(s/ω₀) S_y⁻¹``: ``A_K = ω₀ Ã_K``, ``B_K = ω₀ B̃_K S_y⁻¹``,
``C_K = S_u C̃_K``.  On the HDD problem in raw units ``SB10HD`` returns a
destabilising controller; scaled, it is optimal.  The robust design optimises the
controller of the same scaled plant.

Robust design
-------------
:func:`robust_h2syn` minimises the worst closed-loop H2 norm over a finite
scenario set (the box vertices — all of them for ``2^k ≤ max_vertices``, else a
random subset — plus the worst of random samples, refreshed between stages)
over a strictly proper controller ``(A_K, B_K, C_K)`` of chosen order
(``D_K = 0`` keeps the closed loop affine in δ and its feedthrough zero).  For
one scenario, with ``A_cl P + P A_clᵀ + B_cl B_clᵀ = 0`` and
``A_clᵀ Q + Q A_cl + C_clᵀ C_cl = 0``, ``J = tr(C_cl P C_clᵀ)`` has the
gradient (adjoint Lyapunov equation; Rautert & Sachs 1997, Apkarian & Noll
2006)::

    ∂J/∂A_cl = 2 Q P,   ∂J/∂B_cl = 2 Q B_cl,   ∂J/∂C_cl = 2 C_cl P,

and through ``A_cl = [[A, B₂C_K], [B_K C₂, A_K + B_K D₂₂ C_K]]``,
``B_cl = [B₁; B_K D₂₁]``, ``C_cl = [C₁, D₁₂ C_K]``::

    ∂J/∂A_K = G₂₂
    ∂J/∂B_K = G₂₁ C₂ᵀ + G₂₂ C_Kᵀ D₂₂ᵀ + H₂ D₂₁ᵀ
    ∂J/∂C_K = B₂ᵀ G₁₂ + D₂₂ᵀ B_Kᵀ G₂₂ + D₁₂ᵀ E₂

(``G = 2QP`` in blocks, ``H₂`` the controller rows of ``2QB_cl``, ``E₂`` the
controller columns of ``2C_clP``).  The maximum over scenarios is smoothed by a
log-sum-exp ``(1/β) log Σ exp(β J_i / J_ref)`` and minimised by BFGS (first inverse
Hessian ``(sᵀy/yᵀy) I``, Nocedal & Wright eq. 6.20) with a
backtracking line search that rejects any step destabilising a scenario (halving
the step then; a stable step that fails the Armijo test is cut to the minimiser of the
interpolating parabola, kept within 1/10 to 1/2 of the step; gradients only for accepted
steps).

The nominal H2 controller of a lightly damped plant often destabilises part
of the box.  The design therefore first tries to **stabilise the full box** (HIFOO's
two phases: Burke, Henrion, Lewis & Overton 2006): it minimises the squared excess
of every closed-loop eigenvalue of the vertices and the nominal over half the
nominal start's stability degree (:mod:`ctrl_uncertain.robust._stabilise`), checks a
random sample of the box and adds its unstable points (three rounds), and then
minimises the worst-case cost on the full box, stage after stage (each with fresh
worst samples); the design is accepted once a fresh sample of
``max(n_samples, analysis_samples)`` points of the full box is stable too
(destabilised points join the scenario set otherwise).  Only when that first phase
fails does it fall back on a **continuation on the box size**: at each stage the
largest ``α ≤ 1`` for which the current controller stabilises every scenario of the
``α``-box (with a margin) is found by bisection (to 2 % of ``α``: the box then steps
to 95 % of it) and the worst-case cost is minimised on that box; minimising the H2
norm pushes the closed-loop poles away from the axis, so ``α`` grows stage by stage
until the full box is reached.  Measured on the sampled track-following designs of
``benchmarks/track_following.py``: the continuation took 5–12 stages, stabilising
first 2–5; the README's continuous design: 2 stages instead of 5, the same worst H2.

With data margins (``margins=``) the nominal H2 optimum ignores them and often lies deep
inside the excluded disks (a fan peak near the crossover asks for a loop passing close
to −1): the penalty then dominates the cost (2e4 against ~1) and the stages stalled at
a box of ~0.5, a drive unstable.  The design then starts from the nominal H2 controller
of the plant with an added white sensor noise, the least (RMS doubled from 1/4 of the
plant's, then bisected) whose controller meets the margins on every FRF.

Discrete time
-------------
For a plant with ``dt`` > 0 (e.g. ``track_following_problem`` of
:func:`~ctrl_uncertain.uncertainty.c2d_uncertain`) the nominal controller comes from
two discrete Riccati equations and the scenario costs from Stein equations
(:mod:`ctrl_uncertain.robust.discrete`); there is no time scaling (states are
balanced), stability is ``ρ(A_cl) < 1`` (``ln ρ < −10⁻⁶``), and the controller may have
a feedthrough ``D_K`` (``feedthrough=True``, for plants with ``D₂₂ = 0``).  The
scenarios can be exactly sampled plants rather than the affine approximant
(``scenarios=``, e.g. :meth:`~ctrl_uncertain.robust.SampledProblem.matrices`).
"""

from __future__ import annotations

import time
import warnings

import control
import numpy as np
from tqdm.auto import tqdm

from .._validation import check_positive_int
from ..linalg import balance_states
from ..uncertainty.uss import UncertainStateSpace
from ._scaling import _PlantScaling
from ._scenarios import _bfgs, _pack_theta, _Scenarios, _softmax, _unpack_theta
from ._stabilise import stabilise_box
from ._stage_cost import StageCost, WorkerPool
from ._synthesis_steps import (
    _BoxLimit,
    _check_margins,
    _check_plants,
    _detuned_start,
    _margin_and_degree,
    _nominal_scaled,
    _reduced_start,
    _ScenarioMemo,
    _stabilised_start,
    _too_slow,
    _warn_stalled,
)
from .analysis import _corners, robust_h2_analysis
from .closedloop import _is_discrete
from .controller import Controller, label_controller
from .discrete import _check_feedthrough, _DiscreteScenarios
from .frf_checks import frf_loop_checks
from .frf_margins import FRFMargins, _LoopPenalty
from .results import RobustH2Result

__all__ = ["RobustH2Result", "nominal_h2syn", "robust_h2syn"]
# _Scenarios and the optimiser live in ._scenarios (imported here for the tests)
_SCENARIO_HELPERS = (_Scenarios, _pack_theta, _unpack_theta)


def _check_plant(P, nmeas, ncon) -> tuple[UncertainStateSpace, int, int]:
    if isinstance(P, control.StateSpace):
        P = UncertainStateSpace(P, [])
    if not isinstance(P, UncertainStateSpace):
        raise ValueError(
            f"P: expected an UncertainStateSpace or control.StateSpace, got {type(P).__name__}"
        )
    n, ny, nu = P.shape
    nmeas = check_positive_int(nmeas, "nmeas")
    ncon = check_positive_int(ncon, "ncon")
    if nmeas >= ny or ncon >= nu:
        raise ValueError(
            f"nmeas, ncon: ({nmeas}, {ncon}) leave no performance channel in P with "
            f"{ny} outputs and {nu} inputs"
        )
    nz, nw = ny - nmeas, nu - ncon
    D11 = np.concatenate([P.nominal.D[None, :nz, :nw], P.basis[:, n : n + nz, n : n + nw]])
    if not _is_discrete(P.dt) and np.any(D11 != 0):
        raise ValueError("P: D11 (from w to z) must be zero for every delta (finite H2 norm)")
    return P, nmeas, ncon


def nominal_h2syn(P, nmeas: int, ncon: int, feedthrough: bool = False) -> Controller:
    """H2-optimal controller of the nominal plant, computed on the scaled plant.

    Use this rather than ``control.h2syn(P.nominal, nmeas, ncon)``: on the raw HDD
    plant (entries from 1 to 1e10, poles up to 1e5 rad/s) SLICOT's ``SB10HD`` raises
    ``SlycotArithmeticError`` or returns a destabilising controller; scaled, the same
    routine returns the optimal one.  It takes well under a second on the dual-stage
    problem (19 states).

    Continuous time: :func:`control.h2syn` on the time-scaled plant (module
    docstring).  Discrete time (``P.dt`` > 0): the controller of two discrete Riccati
    equations (:mod:`ctrl_uncertain.robust.discrete`, Zhou, Doyle & Glover 1996,
    §21.7), optimal among strictly proper controllers, or among all controllers with
    ``feedthrough=True``.

    Parameters
    ----------
    P : UncertainStateSpace or control.StateSpace
        Generalised plant (its nominal is used), ``D₁₂`` full column rank, ``D₂₁``
        full row rank; ``D₁₁ = 0`` in continuous time.
    nmeas : int
        Number of measurements (last outputs).
    ncon : int
        Number of controls (last inputs).
    feedthrough : bool, optional
        Discrete time only: allow ``D_K ≠ 0`` (``u_k`` uses ``y_k``); needs
        ``D₂₂ = 0`` for every δ.

    Returns
    -------
    Controller
        ``control.StateSpace`` of the plant's order, in the plant's units and time
        base, strictly proper unless ``feedthrough``; inputs the plant's measurement
        labels (``["pes"]``), outputs its control labels (``["u_vcm", "u_pzt"]``),
        named ``"K_h2 (u = +K y)"``.  **Sign convention u = +K·y**, ``y = pes = +position``
        for the track-following problem (positive-feedback LFT / h2syn:
        ``P.lft(K)``); for ``control.feedback(G, ·)`` (negative feedback) use
        ``K.negative``.

    Raises
    ------
    ValueError
        If the sizes are wrong, ``D₁₁ ≠ 0`` (continuous), the assumptions of
        ``SB10HD`` or of the Riccati equations fail, ``feedthrough`` is asked for a
        continuous plant or one with ``D₂₂ ≠ 0``, or the controller does not
        stabilise the nominal plant.

    Examples
    --------
    >>> import control
    >>> P = control.ss(1.0, [[1.0, 0.0, 1.0]], [[1.0], [0.0], [1.0]],
    ...                [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    >>> K = nominal_h2syn(P, 1, 1)
    >>> bool(np.all(P.lft(K).poles().real < 0))
    True
    """
    P, nmeas, ncon = _check_plant(P, nmeas, ncon)
    feedthrough = _check_feedthrough(P, nmeas, ncon, feedthrough)
    labels = (P.nominal.input_labels, P.nominal.output_labels, nmeas, ncon)
    nom = P.nominal
    joint = _PlantScaling.of_plant(P, nmeas, ncon)
    try:
        K = _nominal_scaled(nom, nmeas, ncon, feedthrough, joint)
    except ValueError:
        # the optimum does not depend on the scaling: retry on the plant with A balanced
        # only (both fail only when the problem itself is ill-posed or marginal)
        K = _nominal_scaled(
            nom, nmeas, ncon, feedthrough, _PlantScaling.of(nom.A, _is_discrete(nom.dt))
        )
    return label_controller(K, *labels, "K_h2")


def robust_h2syn(
    P,
    nmeas: int,
    ncon: int,
    order: int | None = None,
    n_samples: int = 200,
    max_iter: int = 100,
    seed=0,
    max_vertices: int = 64,
    n_worst: int = 8,
    beta: float = 50.0,
    max_stages: int = 12,
    analysis_samples: int = 1000,
    bound: bool = False,
    feedthrough: bool = False,
    scenarios=None,
    margins: FRFMargins | None = None,
    plants=None,
    progress: bool = True,
    n_jobs: int = 1,
) -> RobustH2Result:
    """Worst-case H2 design over the box, started from the nominal ``h2syn`` controller.

    See the module docstring for the cost, its analytic gradient, the smoothing
    and the two phases (the full box stabilised first, the box-size continuation as
    the fallback).

    Parameters
    ----------
    P : UncertainStateSpace
        Affine generalised plant, inputs ``[w; u]``, outputs ``[z; y]``,
        ``D₁₁(δ) = 0`` (e.g. from :func:`track_following_problem`).
    nmeas : int
        Number of measurements (last outputs of ``P``).
    ncon : int
        Number of controls (last inputs of ``P``).
    order : int, optional
        Controller order; default the plant's (the nominal ``h2syn`` order).  A
        lower order starts from a balanced truncation of the nominal controller in
        its own time base (discrete gramians for a discrete plant,
        :func:`~ctrl_uncertain.reduction.balanced_truncation`), its marginal part kept.
    n_samples : int, optional
        Random δ drawn at each stage to find the worst scenarios.
    max_iter : int, optional
        BFGS iterations per stage.
    seed : int, optional
        Seed of every random draw.
    max_vertices : int, optional
        Use every vertex if ``2^k ≤ max_vertices``, else that many random ones.
    n_worst : int, optional
        Worst samples added to the scenario set at each stage.
    beta : float, optional
        Sharpness of the log-sum-exp smooth maximum (of costs normalised to ~1).
    max_stages : int, optional
        Maximum number of stages (first phase and full-box stages, or the continuation's).
    analysis_samples : int, optional
        Samples of the final :func:`robust_h2_analysis` of both controllers.
    bound : bool, optional
        Also compute the guaranteed bound of both controllers in the final analyses
        (:func:`guaranteed_h2_bound`, default method).  Off by default: the design is
        judged on vertices and samples, and the bound of the nominal design is usually
        skipped anyway (it destabilises part of the box).  On the dual-stage HDD
        problem the default Taylor certificate of the robust design's 38-state loop
        takes about 4 s (the interior-point ``pdlf`` SDP took 457 s).
    feedthrough : bool, optional
        Discrete time only: optimise a feedthrough ``D_K`` too (plants with
        ``D₂₂ = 0``); the nominal start is then the optimal controller with feedthrough.
    scenarios : callable, optional
        ``scenarios(deltas) -> ndarray (N, n + ny, n + nu)``: the plant matrices the
        design is optimised on, in the state order of ``P`` (default ``P.matrices``,
        the affine model); e.g. exactly sampled plants,
        :meth:`~ctrl_uncertain.robust.SampledProblem.matrices`.  The final analyses
        use them too (``robust_h2_analysis(..., scenarios=)``: the loop closed point by
        point, no guaranteed bound, which is of the affine model only).  Each row of
        ``deltas`` is asked for once (a memo of up to 200 MB): its matrices must not
        depend on the other rows.
    margins : FRFMargins, optional
        Keep the gain and phase margins and max ``|S|`` on every measured FRF
        (:mod:`~ctrl_uncertain.robust.frf_margins`, eqs. M1, M2: an exterior penalty
        added to the cost from the first stage whose controller is stable on every
        measured loop, so that they keep their Nyquist count, at the latest on the full
        box; the box is accepted only with the margins met); the final controller's data
        checks are in
        ``history["frf_worst"]`` and a warning says when they miss the thresholds.  Needs
        one measurement and two controls (VCM, PZT).  A nominal start that misses them
        is detuned (module docstring; ``history["start_noise"]``: the added noise's RMS
        over the plant's, 0 for the nominal start).
    plants : array_like, optional
        ``(N, n + ny, n + nu)``: generalised plants of the measured drives in the state
        order of ``P`` (e.g. :meth:`~ctrl_uncertain.robust.SampledProblem.plant_matrices`
        of the identified models), optimised and kept stable beside the box: a box of
        ``k`` parameters need not contain the drives themselves.  They are stabilised
        with the full box (a continuation reaches them on the path
        ``S₀ + α (S_j − S₀)`` from the nominal plant).
    progress : bool, optional
        Show a progress bar over the stages (box size, worst cost and
        BFGS iterations as it goes) and the final analyses.
    n_jobs : {1, 2}, optional
        Processes evaluating the scenario costs of the BFGS stages: 2 splits them with
        one worker process (the same design; about 1.5 s to start it, worth it on
        large plants, where these costs take most of the time).

    Returns
    -------
    RobustH2Result
        The controller, analyses of it and of the nominal design, and history.
        ``result.K`` is a :class:`~ctrl_uncertain.robust.controller.Controller`
        labelled like the plant (``["pes"]`` → ``["u_vcm", "u_pzt"]``), named
        ``"K_robust (u = +K y)"``: **u = +K·y** (``y = pes = +position``, the
        positive-feedback LFT); close python-control's negative
        feedback with ``control.feedback(G, result.K.negative)``.

    Notes
    -----
    Times on the dual-stage HDD problem (15 identified drives, 3 parameters, a
    19-state generalised plant, 38-state closed loops; one BLAS thread): with the
    defaults 7.2 s in all (2 stages on the full box, 164 BFGS iterations over up to 25
    scenarios, then the two final analyses of 1,000 samples and 8 vertices, ~1 s each;
    ``benchmarks/readme_robust.py``; the continuation on the box size took 16.4 s, 5
    stages and 445 iterations on the same machine, for the same worst H2 norm to
    0.1 %).  Time grows about
    linearly with ``max_iter``, ``n_samples`` and the number of vertices (``2^k``);
    ``bound=True`` adds the bound's time (see :func:`guaranteed_h2_bound`).

    Warns
    -----
    UserWarning
        If the continuation stalls: the box stays below full size, or a fresh sample
        of the full box is still destabilised (the result is then robust only on the
        box of ``history["stage_alpha"]``); or the nominal controller has a lower
        numerical order than ``order``.

    Raises
    ------
    ValueError
        If the plant or sizes are invalid (see :func:`nominal_h2syn`), ``order``
        is not in ``[1, n]``, the reduced initial controller does not
        stabilise the nominal plant, ``feedthrough`` is invalid for the plant, or
        ``scenarios`` is not callable or returns matrices of the wrong shape.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> g = control.ss(1.0, [[1.0, 0.0, 1.0]], [[1.0], [0.0], [1.0]],
    ...                [[0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])
    >>> S1 = np.zeros((4, 4)); S1[0, 0] = 0.5
    >>> res = robust_h2syn(UncertainStateSpace(g, [S1]), 1, 1, max_iter=20,
    ...                    analysis_samples=50, bound=False)
    >>> bool(res.worst_h2 <= res.analysis_nominal.worst + 1e-9)
    True
    """
    P, nmeas, ncon = _check_plant(P, nmeas, ncon)
    feedthrough = _check_feedthrough(P, nmeas, ncon, feedthrough)
    discrete = _is_discrete(P.dt)
    exact = scenarios  # the final analyses use the given scenarios too
    if scenarios is None:
        scenarios = P.matrices
    elif not callable(scenarios):
        raise ValueError(f"scenarios: expected a callable, got {type(scenarios).__name__}")
    max_iter = check_positive_int(max_iter, "max_iter", minimum=0)
    n_samples = check_positive_int(n_samples, "n_samples", minimum=0)
    max_vertices = check_positive_int(max_vertices, "max_vertices")
    n_worst = check_positive_int(n_worst, "n_worst", minimum=0)
    max_stages = check_positive_int(max_stages, "max_stages")
    if not (np.isfinite(beta) and beta > 0):
        raise ValueError(f"beta: must be a positive number, got {beta}")
    if margins is not None and not isinstance(margins, FRFMargins):
        raise ValueError(f"margins: expected an FRFMargins, got {type(margins).__name__}")
    n, ny, nu = P.shape
    nz, nw = ny - nmeas, nu - ncon
    k = P.n_params
    rng = np.random.default_rng(seed)
    t_start = time.perf_counter()
    K0 = nominal_h2syn(P, nmeas, ncon, feedthrough=feedthrough)
    if order is None:
        order = K0.nstates
    order = check_positive_int(order, "order")
    if n_jobs not in (1, 2) or isinstance(n_jobs, bool):
        raise ValueError(f"n_jobs: expected 1 or 2, got {n_jobs!r}")
    if order > K0.nstates:
        raise ValueError(f"order: must be at most the plant order {K0.nstates}, got {order}")
    sc = _PlantScaling.of_plant(P, nmeas, ncon)
    penalty = None
    if margins is not None:
        penalty = _LoopPenalty.of(margins, sc, P.nominal.input_labels, ncon, nmeas, P.dt)

    def prepare(K):  # the start at the design's order
        return K if order == K.nstates else _reduced_start(K, order, feedthrough)

    Kinit, start_noise = prepare(K0), 0.0
    if margins is not None:  # a start that keeps the data margins (eq. M1)
        Kinit, start_noise = _detuned_start(
            P.nominal, nmeas, ncon, feedthrough, margins, prepare, Kinit
        )
    # the controller of the scaled plant (time, states, controls, measurements)
    Ak, Bk, Ck, Dk = sc.controller_to(Kinit)
    Dk = Dk if feedthrough else None
    # balance the controller states too
    dk = balance_states(Ak) if order else np.ones(0)
    Ak, Bk, Ck = Ak / dk[:, None] * dk[None, :], Bk / dk[:, None], Ck * dk[None, :]

    if 2**k <= max_vertices:
        vert = _corners(k)
    else:
        vert = rng.choice([-1.0, 1.0], size=(max_vertices, k))
    base = np.vstack([np.zeros((1, k)), vert])

    shape = (n + ny, n + nu)
    if exact is not None:  # each δ's exact plant once (also for the final analyses)
        scenarios = exact = _ScenarioMemo(exact, shape)

    fixed = _check_plants(plants, shape)
    S_nom = None if fixed is None else np.asarray(scenarios(np.zeros((1, k))), float)[0]

    def scen_for(deltas, alpha=None):
        # with ``alpha``: the given plants too, on their path S₀ + α (S_j − S₀)
        if deltas.shape[0]:
            S = np.asarray(scenarios(deltas), dtype=float)
        else:
            S = np.zeros((0, *shape))
        if S.shape != (deltas.shape[0], *shape):
            raise ValueError(
                f"scenarios: returned shape {S.shape}, expected {(deltas.shape[0], *shape)}"
            )
        if alpha is not None and fixed is not None:
            S = np.concatenate([S, S_nom + alpha * (fixed - S_nom)])
        if discrete:
            return _DiscreteScenarios(sc.plant(S, n), n, nz, nw)
        return _Scenarios(sc.plant(S, n), n, nz, nw)

    # the controller's parameters: (A_K, B_K, C_K) and, with feedthrough, D_K
    def pack(a, b, c, d):
        th = _pack_theta(a, b, c)
        return np.concatenate([th, d.ravel()]) if feedthrough else th

    def unpack(th, nk):
        m = nk * nk + nk * nmeas + ncon * nk
        a, b, c = _unpack_theta(th[:m], nk, nmeas, ncon)
        return a, b, c, (th[m:].reshape(ncon, nmeas) if feedthrough else None)

    def abscissa(scen, a, b, c, d):
        if pool is not None:  # the eigenvalues in two threads (NumPy's LAPACK calls
            return pool.abscissa(scen, a, b, c, d, discrete)  # run without the GIL)
        return scen.abscissa(a, b, c, d) if discrete else scen.abscissa(a, b, c)

    def cost(scen, a, b, c, d, grad):
        return scen.cost(a, b, c, grad, d) if discrete else scen.cost(a, b, c, grad)

    pool = WorkerPool() if n_jobs == 2 else None  # closed after the stages
    a0 = float(abscissa(scen_for(np.zeros((1, k))), Ak, Bk, Ck, Dk)[0])
    if a0 >= 0:  # a truncated start that does not stabilise the nominal plant
        Ak, Bk, Ck, Dk = _stabilised_start(
            scen_for, abscissa, sc.controller_to(K0), (Ak, Bk, Ck, Dk), pack, unpack,
            k, order, feedthrough, discrete, max_iter,
        )  # fmt: skip
        a0 = float(abscissa(scen_for(np.zeros((1, k))), Ak, Bk, Ck, Dk)[0])
    margin, degree = _margin_and_degree(a0)

    alpha_max = _BoxLimit(scen_for, abscissa, fixed is not None, margin)

    history: dict = {"stage_alpha": [], "stage_worst": [], "cost": [], "n_scenarios": []}
    history["start_noise"] = start_noise
    extra = np.zeros((0, k))
    alpha, n_bad = 0.0, 0
    labels = (P.nominal.input_labels, P.nominal.output_labels, nmeas, ncon)
    pen_on = False  # the data margins' penalty is on (eq. M2)
    jump_failed = False  # a try to stabilise the full box failed
    bar = tqdm(total=max_stages + 1, desc="robust_h2syn", unit="stage", disable=not progress)
    last_refresh = [time.perf_counter()]
    for stage in range(max_stages):
        samp = rng.uniform(-1.0, 1.0, size=(n_samples, k)) if n_samples and k else extra[:0]
        deltas = np.vstack([base, extra, samp])
        a_stab = alpha_max(deltas, Ak, Bk, Ck, Dk)
        if (
            a_stab < 1.0
            and not jump_failed
            and (stage == 0 or _too_slow(history["stage_alpha"], 0.95 * a_stab, max_stages))
        ):
            # stabilise the full box first (HIFOO's two phases), to half the nominal
            # start's stability degree: at the first stage, and again at a later one
            # whose box (with the scenarios added since) the controller no longer
            # stabilises and would not regrow in the stages left; never after a failed
            # try (it costs a stage), so the fallback continuation runs without it
            full = lambda d: scen_for(d, 1.0)  # noqa: E731 - the given plants too
            th_s = stabilise_box(
                full, np.vstack([base, extra]), deltas, pack(Ak, Bk, Ck, Dk), pack, unpack,
                Ak.shape[0], degree, margin, abscissa, discrete, max_iter,
            )  # fmt: skip
            jump_failed = th_s is None
            if th_s is not None:
                Ak, Bk, Ck, Dk = unpack(th_s, Ak.shape[0])
                a_stab = 1.0
        # step the box up; stay slightly inside the stability limit
        alpha = 1.0 if a_stab >= 1.0 else 0.95 * a_stab
        if alpha <= 0:
            warnings.warn(
                "robust_h2syn: the controller destabilises the box at any size", stacklevel=2
            )
            break
        if samp.shape[0]:
            # their costs (no margin, no barrier), split with the worker if any
            Js = StageCost(scen_for(alpha * samp), discrete, None, None, pool)(Ak, Bk, Ck, Dk)[0]
            worst = samp[np.argsort(Js)[::-1][:n_worst]]
            extra = np.vstack([extra, worst])[-4 * n_worst :]
        scen = scen_for(alpha * np.vstack([base, extra]), alpha)
        J0, _ = cost(scen, Ak, Bk, Ck, Dk, False)
        Jref = float(np.max(J0))
        nk = Ak.shape[0]

        # the data margins (eq. M2) from the first stage whose controller is stable on
        # every measured loop (from there on they keep their Nyquist count), at the
        # latest on the full box (the disks then pull a loop that the model and the data
        # see on either side of −1 to the model's, stable, side)
        if penalty is not None and not pen_on:
            K_now = label_controller(sc.controller_back(Ak, Bk, Ck, Dk, P.dt), *labels, "K")
            stable = np.all(frf_loop_checks(margins.batch, K_now, warn=False).stable)
            pen_on = bool(stable) or alpha >= 1.0
        pen = penalty if pen_on else None

        # the barrier (abscissa_barrier) from 10x the margin to the margin
        stage_cost = StageCost(scen, discrete, 10.0 * margin, margin, pool)

        def fun(th, stage_cost=stage_cost, Jref=Jref, nk=nk, pen=pen):
            a, b, c, d = unpack(th, nk)
            # None as soon as a scenario's Schur form shows abscissa (ln ρ) >= -margin
            J, psi, grads = stage_cost(a, b, c, d)
            if J is None:
                return np.inf, None
            f, w = _softmax(J, Jref, beta)
            phi, pg = pen(a, b, c, d) if pen is not None else (0.0, None)  # eq. M2

            def gradient():  # only for an accepted step (_bfgs)
                # softmax weights below e^-40 add nothing: no adjoint for those scenarios
                gs, gp = grads(np.max(J) - 40.0 * Jref / beta)
                gA, gB, gC = (np.tensordot(w, gi, 1) for gi in gs[:3])
                gD = np.tensordot(w, gs[3], 1) if feedthrough else None
                g = pack(gA, gB, gC, gD) / Jref
                for extra_g in (pg, gp):  # the data margins', the barrier's
                    if extra_g is not None:
                        g = g + pack(*extra_g[:3], extra_g[3] if feedthrough else None)
                return g

            return f + phi + psi, gradient

        def stable(th):  # checked by fun on the Schur forms it computes anyway
            return True

        def tick(it, f, stage=stage, alpha=alpha):
            # at most two refreshes a second: the log of a run stays short
            bar.set_postfix_str(f"stage {stage + 1}, box {alpha:.3g}, iteration {it}", False)
            now = time.perf_counter()
            if now - last_refresh[0] > 0.5:
                bar.refresh()
                last_refresh[0] = now

        th = _bfgs(fun, pack(Ak, Bk, Ck, Dk), max_iter, stable, history["cost"], callback=tick)
        Ak, Bk, Ck, Dk = unpack(th, nk)
        Jend, _ = cost(scen, Ak, Bk, Ck, Dk, False)
        history["stage_alpha"].append(alpha)
        history["stage_worst"].append(float(np.sqrt(np.max(Jend) * sc.w0)))
        history["n_scenarios"].append(scen.size)
        bar.update(1)
        bar.set_postfix_str(
            f"box {alpha:.3g}, worst H2 {history['stage_worst'][-1]:.4g}, "
            f"{len(history['cost'])} iterations"
        )
        if alpha >= 1.0 and (stage > 0 or stage == max_stages - 1):
            # accept only if a fresh, larger sample of the box is stable too
            chk = rng.uniform(-1.0, 1.0, size=(max(n_samples, analysis_samples), k))
            if k and chk.shape[0]:
                bad = chk[abscissa(scen_for(chk), Ak, Bk, Ck, Dk) >= -margin]
            else:
                bad = chk[:0]
            n_bad = bad.shape[0]
            # with margins: met, or out of reach (no stage was stable on the data)
            if n_bad == 0 and (pen is None or pen.met(Ak, Bk, Ck, Dk)):
                break
            extra = np.vstack([extra[-3 * n_worst :], bad[: max(n_worst, 1)]])
    if pool is not None:
        pool.close()
    if alpha > 0 and (alpha < 1.0 or n_bad):
        _warn_stalled(history, alpha, n_bad)
    K = label_controller(sc.controller_back(Ak, Bk, Ck, Dk, P.dt), *labels, "K_robust")
    if margins is not None:
        _check_margins(margins, K, history)
    t_opt = time.perf_counter() - t_start
    bar.n = bar.total - 1
    bar.set_postfix_str("final analyses" + (" and bounds" if bound else ""))
    bar.refresh()
    options = {"n_samples": analysis_samples, "seed": seed, "bound": bound, "scenarios": exact}
    an = robust_h2_analysis(P, K, vertices=k <= 16, progress=progress, **options)
    an0 = robust_h2_analysis(P, K0, vertices=k <= 16, progress=progress, **options)
    bar.update(1)
    bar.set_postfix_str(f"worst H2 {an.worst:.4g} (nominal design {an0.worst:.4g})")
    bar.close()
    return RobustH2Result(K, K0, an, an0, history, t_opt)
