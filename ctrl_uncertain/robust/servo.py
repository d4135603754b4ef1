"""Robust track-following design at the servo rate, Tustin only on request (issue 15.5).

The data of a servo are sampled: the controller runs at ``T`` behind a hold and a
computation delay.  :func:`servo_design` therefore designs **at the servo rate** by
default — :func:`~ctrl_uncertain.robust.sampled_problem` (exact ZOH with the delay, a
feedthrough ``D`` one sample later at zero delay) and the discrete
:func:`~ctrl_uncertain.robust.robust_h2syn` on the exactly sampled scenarios — whenever
a sample time is known (given, or the ``measurement`` of an FRF batch), on the
intersample-aware 3σ criterion (the position error on a grid of 8 points a sample,
exact under the hold and the delay) unless ``intersample=0``.

The continuous route (``track_following_problem`` + continuous ``robust_h2syn``, then a
Tustin discretisation) ignores the hold, the delay and everything that aliases; it is
available on request (``route="tustin"``), and :func:`tustin_controller` checks the
discretised controller on the exactly sampled model (nominal, vertices and samples,
:func:`~ctrl_uncertain.robust.sampled_h2_analysis`) and warns when it is unstable there.

Every controller returned is a :class:`~ctrl_uncertain.robust.controller.Controller`,
**u = +K·y** (LFT; y = pes = +position): ``control.feedback(G, K.negative)``.
"""

from __future__ import annotations

import dataclasses
import warnings

import control
import numpy as np

from ..data.frf import FRFBatch
from .analysis import RobustH2Analysis
from .controller import Controller
from .frf_checks import MarginThresholds
from .frf_margins import FRFMargins
from .problem import track_following_problem
from .results import RobustH2Result
from .sampled import SampledH2Analysis, SampledProblem, sampled_h2_analysis, sampled_problem
from .synthesis import robust_h2syn

__all__ = ["servo_design", "tustin_controller"]

_ROUTES = ("sampled", "tustin", "continuous")


def _sampling(sampling) -> tuple[float | None, float]:
    """``(Ts, delay)`` from a number, a Measurement, an FRFBatch or None."""
    meas = getattr(sampling, "measurement", sampling)
    if meas is None:
        return None, 0.0
    if hasattr(meas, "sample_time"):
        if meas.sample_time is None:
            return None, 0.0
        return float(meas.sample_time), float(meas.delay)
    if isinstance(sampling, (int, float, np.number)) and not isinstance(sampling, bool):
        if not (np.isfinite(sampling) and sampling > 0):
            raise ValueError(f"sampling: sample time must be positive, got {sampling!r}")
        return float(sampling), None
    raise ValueError(
        "sampling: expected a sample time in s, a Measurement, an FRFBatch or None, got "
        f"{type(sampling).__name__}"
    )


def _margins(margins, sampling, route: str) -> FRFMargins | None:
    """The data margins of a design (the ``margins`` argument of :func:`servo_design`)."""
    batch = sampling if isinstance(sampling, FRFBatch) else None
    if margins is None:  # on whenever the batch can constrain the route's design
        sampled = batch is not None and batch.measurement is not None and batch.measurement.sampled
        margins = batch is not None and route == ("sampled" if sampled else "continuous")
    if margins is False:
        return None
    if route == "tustin":
        raise ValueError(
            "margins: the Tustin route designs in continuous time; sampled FRFs constrain "
            "the sampled route only (route='sampled')"
        )
    if isinstance(margins, FRFMargins):
        return margins
    if margins is True or isinstance(margins, MarginThresholds):
        if batch is None:
            raise ValueError("margins: needs the measured FRFs, pass the batch as sampling=")
        t = MarginThresholds() if margins is True else margins
        return FRFMargins(batch, t)
    raise ValueError(
        "margins: expected a MarginThresholds, an FRFMargins or a bool, got "
        f"{type(margins).__name__}"
    )


def _as_analysis(sa: SampledH2Analysis, Ts: float) -> RobustH2Analysis:
    """A :class:`SampledH2Analysis` in the form of the design's analyses (``ln ρ / T``)."""

    def absc(rho):
        return np.log(np.maximum(np.asarray(rho, float), 1e-300)) / Ts

    return RobustH2Analysis(
        nominal=float(sa.nominal),
        vertex_h2=sa.vertex_h2,
        vertex_deltas=sa.vertex_deltas,
        sample_h2=sa.sample_h2,
        sample_deltas=sa.sample_deltas,
        bound=None,
        vertex_abscissa=absc(sa.vertex_radius),
        sample_abscissa=absc(sa.sample_radius),
        closed_loop=None,
        times=dict(sa.times),
    )


def tustin_controller(
    K, problem: SampledProblem, n_samples: int = 200, seed=0, method: str = "tustin"
) -> Controller:
    """Discretise a continuous controller and check it on the exactly sampled model.

    Parameters
    ----------
    K : control.StateSpace or Controller
        Continuous controller of the problem's plant (u = +K·y unless a
        :class:`Controller` says otherwise; the sign is kept).
    problem : SampledProblem
        The sampled problem (:func:`~ctrl_uncertain.robust.sampled_problem`) the
        controller will run on.
    n_samples : int, optional
        Random δ of the check (besides the nominal and the vertices).
    seed : int, numpy.random.Generator or None, optional
        Seed of those samples.
    method : str, optional
        :func:`control.c2d` method (default ``"tustin"``).

    Returns
    -------
    Controller
        ``control.c2d(K, problem.Ts, method)``, same labels and sign convention
        (``u = +K·pes``, ``pes = +position``, unless ``K`` is a Controller of sign −1).

    Warns
    -----
    UserWarning
        If the discretised controller does not stabilise every exactly sampled point
        of the check (it ignores the hold, the delay and aliased dynamics): design at
        the servo rate instead (:func:`servo_design`).

    Raises
    ------
    ValueError
        If ``K`` is not a continuous ``control.StateSpace`` or ``problem`` is not a
        :class:`SampledProblem`.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.robust import nominal_h2syn, sampled_problem
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> g = control.ss([[0.0, 1.0], [-4e6, -400.0]], [[0.0, 0.0], [1e6, 2e6]],
    ...                [[1.0, 0.0]], [[0.0, 0.0]], inputs=["vcm", "pzt"])
    >>> u = UncertainStateSpace.from_ranges(g, {("A", 1, 0): (-4.4e6, -3.6e6)})
    >>> Kc = nominal_h2syn(track_following_problem(u)[0], 1, 2)
    >>> tustin_controller(Kc, sampled_problem(u, 1e-5), n_samples=5).dt
    1e-05
    """
    if not isinstance(problem, SampledProblem):
        raise ValueError(f"problem: expected a SampledProblem, got {type(problem).__name__}")
    if not isinstance(K, control.StateSpace) or not K.isctime(strict=True):
        raise ValueError("K: expected a continuous-time control.StateSpace controller")
    Kd = control.c2d(K, problem.Ts, method=method)
    if not isinstance(Kd, Controller):
        Kd = Controller(Kd.A, Kd.B, Kd.C, Kd.D, Kd.dt, inputs=list(K.input_labels),
                        outputs=list(K.output_labels), name=K.name)  # fmt: skip
    sa = sampled_h2_analysis(problem, Kd.positive, n_samples=n_samples, seed=seed)
    if not sa.stable:
        radii = [sa.nominal_radius, *sa.vertex_radius, *sa.sample_radius]
        n_bad = int(np.sum(np.array(radii) >= 1))
        warnings.warn(
            f"tustin_controller: the {method} discretisation of the continuous design is "
            f"unstable on the exactly sampled model ({n_bad} of {len(radii)} points, "
            f"largest spectral radius {max(radii):.4g}; nominal "
            f"{sa.nominal_radius:.4g}): it ignores the hold, the delay and the aliased "
            "dynamics; design at the servo rate (servo_design, route='sampled')",
            stacklevel=2,
        )
    return Kd


def servo_design(
    plant,
    sampling=None,
    *,
    delay: float | None = None,
    route: str | None = None,
    weights=None,
    disturbances=None,
    stroke_limit: float | None = None,
    feedthrough: bool = True,
    intersample: int = 8,
    margins=None,
    models=None,
    **options,
) -> RobustH2Result:
    """Robust dual-stage track-following controller, at the servo rate when sampled.

    Parameters
    ----------
    plant : UncertainStateSpace
        Continuous uncertain dual-stage plant (1 output, inputs vcm and pzt).
    sampling : float, Measurement, FRFBatch or None, optional
        The servo's sample time in s, or the measurement (or FRF batch) it comes
        from (its ``sample_time`` and ``delay``); None: a continuous design.
    delay : float, optional
        Computation delay in s; default the measurement's (0 for a number).
    route : {"sampled", "tustin", "continuous"}, optional
        ``"sampled"`` (the default when a sample time is known): discrete design on the
        exactly sampled plants.  ``"tustin"``: continuous design, then
        :func:`tustin_controller` (warns when unstable on the sampled model).
        ``"continuous"``: the continuous design (the default without a sample time).
    weights : TrackFollowingWeights, optional
        As for :func:`~ctrl_uncertain.robust.track_following_problem`.
    disturbances : sequence of Disturbance or PeriodicDisturbance, optional
        As for :func:`~ctrl_uncertain.robust.track_following_problem`.
    stroke_limit : float, optional
        As for :func:`~ctrl_uncertain.robust.track_following_problem`.
    feedthrough : bool, optional
        Route ``"sampled"``: allow ``D_K`` (``u_k`` uses ``y_k``; needs ``D₂₂ = 0``,
        which the sampled problem gives).
    intersample : int, optional
        Sampled routes: points per sample of the intersample-aware 3σ criterion
        (:func:`~ctrl_uncertain.robust.sampled_problem`; default 8: the position
        error over time, not only at the samples, where a design can ring unseen);
        0 for the samples only.
    margins : MarginThresholds, FRFMargins or bool, optional
        Keep these margins on every measured FRF during the design
        (:class:`~ctrl_uncertain.robust.FRFMargins`, eqs. M1, M2).  Default: when
        ``sampling`` is an FRF batch, its data with the thresholds of
        :func:`~ctrl_uncertain.robust.frf_loop_checks` (GM 4 dB, PM 30°, max ``|S|``
        6 dB); ``False`` designs without.  A ``MarginThresholds`` needs ``sampling`` to
        be the batch.  Routes ``"sampled"`` and ``"continuous"`` (continuous data) only.
        A nominal H2 start that misses them is detuned first (an added sensor noise,
        the least that meets them: :func:`~ctrl_uncertain.robust.robust_h2syn`).
    models : sequence of control.StateSpace, optional
        Route ``"sampled"``: the identified drives in the realisation of ``plant`` (e.g.
        ``fit.statespaces(data=batch)``, the models ``plant`` was characterised from);
        their exactly sampled problems are designed on and kept stable beside the box
        (``robust_h2syn(plants=)``): a box of few parameters need not contain them.
    **options
        Passed to :func:`~ctrl_uncertain.robust.robust_h2syn` (``max_iter``,
        ``n_samples``, ``seed``, ``progress``, ...).

    Returns
    -------
    RobustH2Result
        Controllers **u = +K·y** (LFT, y = pes = +position; ``K.negative`` for
        ``control.feedback``).  Route ``"sampled"``: analysed on the exactly sampled
        scenarios.  Route ``"tustin"``: the Tustin controllers, analysed on the exactly
        sampled model (:func:`~ctrl_uncertain.robust.sampled_h2_analysis`; ``inf``
        where unstable), history and time of the continuous design.  With margins,
        ``history["frf_worst"]`` holds the final controller's data checks (worst GM, PM,
        max ``|S|``, Nyquist-unstable count over the FRFs).

    Raises
    ------
    ValueError
        If ``route`` is unknown, ``"sampled"``/``"tustin"`` is asked without a sample
        time, or the arguments are invalid for the problem and the synthesis.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> g = control.ss([[0.0, 1.0], [-4e6, -400.0]], [[0.0, 0.0], [1e6, 2e6]],
    ...                [[1.0, 0.0]], [[0.0, 0.0]], inputs=["vcm", "pzt"])
    >>> u = UncertainStateSpace.from_ranges(g, {("A", 1, 0): (-4.4e6, -3.6e6)})
    >>> res = servo_design(u, 1e-4, max_iter=5, n_samples=10, analysis_samples=10,
    ...                    progress=False)
    >>> res.K.dt, res.analysis.robustly_stable
    (0.0001, True)
    """
    Ts, d0 = _sampling(sampling)
    if route is None:
        route = "continuous" if Ts is None else "sampled"
    if route not in _ROUTES:
        raise ValueError(f"route: expected one of {_ROUTES}, got {route!r}")
    if Ts is None and route != "continuous":
        raise ValueError(f"route: {route!r} needs a sample time (sampling=)")
    delay = (d0 or 0.0) if delay is None else delay
    margins = _margins(margins, sampling, route)
    problem_kw = {"disturbances": disturbances, "stroke_limit": stroke_limit}
    sampled_kw = {**problem_kw, "intersample": intersample}
    if models is not None and route != "sampled":
        raise ValueError(f"models: used by the sampled route only, not {route!r}")
    if route == "sampled":
        sp = sampled_problem(plant, Ts, delay, weights, **sampled_kw)
        return robust_h2syn(
            sp.P,
            sp.nmeas,
            sp.ncon,
            feedthrough=feedthrough,
            scenarios=sp.matrices,
            margins=margins,
            plants=None if models is None else sp.plant_matrices(models),
            **options,
        )
    Pc, nm, nc = track_following_problem(plant, weights, **problem_kw)
    res = robust_h2syn(Pc, nm, nc, margins=margins, **options)
    if route == "continuous":
        return res
    sp = sampled_problem(plant, Ts, delay, weights, **sampled_kw)
    n_check = int(options.get("analysis_samples", 1000))
    seed = options.get("seed", 0)
    Kd = tustin_controller(res.K, sp, n_samples=n_check, seed=seed)
    K0d = control.c2d(res.K_nominal, Ts, method="tustin")
    an, an0 = (
        _as_analysis(sampled_h2_analysis(sp, K.positive, n_samples=n_check, seed=seed), Ts)
        for K in (Kd, K0d)
    )
    return dataclasses.replace(res, K=Kd, K_nominal=K0d, analysis=an, analysis_nominal=an0)
