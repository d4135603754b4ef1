"""Robust H2 on the affine uncertain model (issue 7).

* :mod:`.interconnect` — series, parallel, feedback, LFT of an
  :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace` with certain systems,
  affine in δ where the algebra allows (exact test of every product);
* :mod:`.problem` — the dual-stage track-following generalised plant;
* :mod:`.closedloop` — the closed loop and its H2 norm at points of the box;
* :mod:`.bound` — a guaranteed H2 bound over the box from Lyapunov-certificate SDPs;
* :mod:`.analysis` — nominal, vertices, samples and bound together;
* :mod:`.synthesis` — nominal ``h2syn`` on the scaled plant and a worst-case
  gradient design over the box;
* :mod:`.discrete` — discrete time (issue 9): the nominal H2 controller from two
  discrete Riccati equations, Stein-equation scenario costs and gradients;
* :mod:`.sampled` — the track-following problem at the sample rate (affine and exactly
  sampled) and the evaluation of a discrete controller on exactly sampled plants.
"""

from ..uncertainty.interconnect import append, feedback, lft, parallel, select, series
from .analysis import (
    ClosedLoopScaling,
    GuaranteedBound,
    RobustH2Analysis,
    closed_loop,
    closed_loop_h2,
    guaranteed_h2_bound,
    robust_h2_analysis,
)
from .closedloop import closed_loop_points, points_h2
from .problem import TrackFollowingWeights, track_following_problem
from .sampled import SampledH2Analysis, SampledProblem, sampled_h2_analysis, sampled_problem
from .synthesis import RobustH2Result, nominal_h2syn, robust_h2syn

__all__ = [
    "ClosedLoopScaling",
    "GuaranteedBound",
    "RobustH2Analysis",
    "RobustH2Result",
    "SampledH2Analysis",
    "SampledProblem",
    "TrackFollowingWeights",
    "append",
    "closed_loop",
    "closed_loop_h2",
    "closed_loop_points",
    "feedback",
    "guaranteed_h2_bound",
    "lft",
    "nominal_h2syn",
    "parallel",
    "points_h2",
    "robust_h2_analysis",
    "robust_h2syn",
    "sampled_h2_analysis",
    "sampled_problem",
    "select",
    "series",
    "track_following_problem",
]
