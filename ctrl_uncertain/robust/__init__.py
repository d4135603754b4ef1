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
  sampled) and the evaluation of a discrete controller on exactly sampled plants;
* :mod:`.disturbances`, :mod:`.spectral` — disturbances as the user knows them (LTI models,
  measured PSDs and their spectral factors, RRO harmonics) for the problem and evaluators;
* :mod:`.nyquist`, :mod:`.frf_checks` — model-free closed-loop checks on measured FRFs
  (Nyquist count on a finite band, all margins, max ``|S|``, predicted PES);
  :mod:`.frf_margins` — the same margins as a constraint of the robust design;
* :mod:`.servo` — the design at the servo rate by default (Tustin only on request,
  checked on the sampled model);
* :mod:`.classical` — a classical dual-stage baseline designed from the FRFs;
* :mod:`.intersample`, :mod:`.simulate` — the expected 3σ of the true continuous position
  of the sampled loop (exact periodic covariance), and its time-domain check;
* :mod:`.controller` — controllers that state their sign convention (u = +K·y, and
  ``K.negative`` for ``control.feedback``);
* :mod:`.results` — the design's result, printable and kept by ``save``/``load``.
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
from .classical import ClassicalDesign, Notch, classical_design
from .closedloop import closed_loop_points, points_h2
from .controller import Controller
from .disturbances import Disturbance, PeriodicDisturbance, rigid_body_gain
from .frf_checks import FRFLoopCheck, MarginThresholds, controller_response, frf_loop_checks
from .frf_margins import FRFMargins
from .intersample import SampledPES, sampled_pes
from .nyquist import LoopMargins, NyquistCount, loop_margins, low_grid, nyquist_count
from .problem import TrackFollowingWeights, default_disturbances, track_following_problem
from .sampled import SampledH2Analysis, SampledProblem, sampled_h2_analysis, sampled_problem
from .servo import servo_design, tustin_controller
from .simulate import SimulatedPES, simulate_sampled_loop
from .spectral import SpectralFit, fit_spectral_factor, psd_of
from .synthesis import RobustH2Result, nominal_h2syn, robust_h2syn

__all__ = [
    "ClassicalDesign",
    "ClosedLoopScaling",
    "Controller",
    "Disturbance",
    "FRFLoopCheck",
    "FRFMargins",
    "LoopMargins",
    "MarginThresholds",
    "Notch",
    "NyquistCount",
    "PeriodicDisturbance",
    "SampledPES",
    "SimulatedPES",
    "SpectralFit",
    "classical_design",
    "controller_response",
    "default_disturbances",
    "fit_spectral_factor",
    "frf_loop_checks",
    "loop_margins",
    "low_grid",
    "nyquist_count",
    "psd_of",
    "rigid_body_gain",
    "sampled_pes",
    "simulate_sampled_loop",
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
    "servo_design",
    "select",
    "series",
    "track_following_problem",
    "tustin_controller",
]
