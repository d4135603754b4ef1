"""Track following at the sample rate: the sampled problem and its exact evaluation.

A continuous uncertain plant ``G(δ)``, a sample time ``T`` and a computation delay
``τ`` give two discrete generalised plants with the same states, inputs and outputs:

* the **affine** one, ``track_following_problem(c2d_uncertain(G, T, τ))``, first-order
  accurate in δ (:mod:`ctrl_uncertain.uncertainty.discretize`), for the LFT, the
  closed loop affine in δ and the guaranteed bound;
* the **exact** one at any δ, ``track_following_problem`` of the exactly sampled plant
  ``c2d_exact(G, δ, T, τ)``, for designing on (``robust_h2syn(..., scenarios=
  problem.matrices)``) and for evaluating worst cases.

With ``intersample=N`` the position-error output holds the error at ``N`` points of
each sample interval (exact under the hold and the delay, :mod:`._fine_grid`), so the
discrete H2 norm measures the position over time, not only at the samples.

``P`` is affine in the plant's matrices (every plant block is multiplied only by
certain weights), so the exact problems of ``N`` points come out of one call of the
problem builder on an uncertain plant whose basis holds the ``N`` deviations
``S_d,exact(δ_j) − S_d(0)``, evaluated at the unit vectors.

:func:`sampled_h2_analysis` closes the loop of any discrete controller (a feedthrough
allowed, e.g. a Tustin-discretised continuous design) with the exact sampled plants
at the vertices, at random samples and at given continuous plants (e.g. the identified
ones, each discretised exactly), and reports discrete H2 norms and spectral radii.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
import warnings
from dataclasses import dataclass, field

import control
import numpy as np
from tqdm.auto import tqdm

from .._validation import check_positive_int
from ..data.frf import FRFBatch
from ..uncertainty.discretize import (
    _check_continuous,
    c2d_delay,
    c2d_exact,
    c2d_uncertain,
)
from ..uncertainty.persist import PersistentResult
from ..uncertainty.uss import UncertainStateSpace
from ._fine_grid import fine_problems, with_fine_rows
from .closedloop import ClosedLoopScaling, _check_timebases, closed_loop_points, points_h2
from .controller import as_lft_controller
from .frf_checks import FRFLoopCheck, MarginThresholds, frf_loop_checks
from .nyquist import LoopMargins, NyquistCount
from .problem import TrackFollowingWeights, _track_following

__all__ = ["SampledH2Analysis", "SampledProblem", "sampled_h2_analysis", "sampled_problem"]

_CHUNK = 256  # exact problems built per call of the problem builder


@dataclass(frozen=True, eq=False)
class SampledProblem:
    """The dual-stage track-following problem at the sample rate (module docstring).

    Build it with :func:`sampled_problem`.

    Parameters
    ----------
    plant : UncertainStateSpace
        The continuous uncertain plant.
    Ts : float
        Sample time in s.
    delay : float
        Computation (input) delay in s.
    weights : TrackFollowingWeights
        The weights (discrete equivalents, see
        :func:`~ctrl_uncertain.robust.track_following_problem`).
    plant_d : UncertainStateSpace
        The affine discrete plant, ``c2d_uncertain(plant, Ts, delay)``.
    P : UncertainStateSpace
        The affine discrete generalised plant (``dt = Ts``).
    nmeas : int
        Number of measurements (1).
    ncon : int
        Number of controls (2).
    stroke_states : tuple of int
        Plant states copied for the PZT stroke output (fixed for every point).
    disturbances : tuple or None
        The disturbances of the problem (None: those of ``weights``).
    stroke_limit : float or None
        The PZT stroke limit of the problem (None: ``weights.stroke``).
    delayed_feedthrough : bool
        The plant's ``D`` is sampled as ``D z⁻¹`` (see :func:`sampled_problem`).
    intersample : int
        Points per sample of the fine-grid position error (0: the samples only; see
        :func:`sampled_problem`).

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> _, truth = cu.datasets.dual_stage_hdd(n_plants=3, seed=0)
    >>> uss = cu.UncertainStateSpace.from_models([p.statespace(listed_only=True)
    ...                                           for p in truth.plants])
    >>> sp = sampled_problem(uss, 2.5e-5, delay=1.25e-5)
    >>> sp.P.shape, sp.matrices([[0.5] * uss.n_params]).shape
    ((22, 5, 5), (1, 27, 27))
    """

    plant: UncertainStateSpace
    Ts: float
    delay: float
    weights: TrackFollowingWeights
    plant_d: UncertainStateSpace
    P: UncertainStateSpace
    nmeas: int
    ncon: int
    stroke_states: tuple = field(default=())
    disturbances: tuple | None = None
    stroke_limit: float | None = None
    delayed_feedthrough: bool = False
    intersample: int = 0

    def _exact_problems(self, Sd: np.ndarray, Sc: np.ndarray | None = None) -> np.ndarray:
        nom = self.plant_d.nominal
        S0 = np.block([[nom.A, nom.B], [nom.C, nom.D]])
        out = []
        for i in range(0, Sd.shape[0], _CHUNK):
            dev = Sd[i : i + _CHUNK] - S0
            g = UncertainStateSpace(nom, list(dev))
            with warnings.catch_warnings():  # said once, when the problem was built
                warnings.filterwarnings("ignore", "disturbances:", UserWarning)
                Pt, _ = _track_following(
                    g, self.weights, self.stroke_states, self.disturbances, self.stroke_limit
                )
            out.append(Pt.matrices(np.eye(dev.shape[0])))
        if not out:
            return np.zeros((0, *self.P.basis.shape[1:]))
        out = np.concatenate(out)
        if self.intersample:
            # the sample-only problem of the exact points, then its fine-grid rows
            out = fine_problems(self, out, Sc)
        return out

    def matrices(self, deltas) -> np.ndarray:
        """Exact sampled generalised plants ``[A B; C D]`` at many δ.

        Parameters
        ----------
        deltas : array_like, shape (N, k)
            Parameter values.

        Returns
        -------
        numpy.ndarray, shape (N, n + ny, n + nu)
            In the state order of :attr:`P` (so ``P.matrices(deltas)`` approximates it).

        Raises
        ------
        ValueError
            If ``deltas`` has the wrong shape.

        Examples
        --------
        >>> import control
        >>> g = control.ss([[0.0, 1.0], [-4e6, -400.0]], [[0.0, 0.0], [1e6, 2e6]],
        ...                [[1.0, 0.0]], [[0.0, 0.0]], inputs=["vcm", "pzt"])
        >>> u = UncertainStateSpace.from_ranges(g, {("A", 1, 0): (-4.4e6, -3.6e6)})
        >>> sp = sampled_problem(u, 1e-4)
        >>> bool(np.allclose(sp.matrices([[0.0]])[0], sp.P.matrices([[0.0]])[0]))
        True
        """
        late = self.delayed_feedthrough
        Sd = c2d_exact(self.plant, deltas, self.Ts, self.delay, delayed_feedthrough=late)
        Sc = self.plant.matrices(deltas) if self.intersample else None
        return self._exact_problems(Sd, Sc)

    def plant_matrices(self, models) -> np.ndarray:
        """Exact sampled generalised plants of certain continuous plants.

        Parameters
        ----------
        models : sequence of control.StateSpace
            Continuous plants in the realisation of :attr:`plant` (same number of
            states, inputs and outputs, e.g. identified modal models).

        Returns
        -------
        numpy.ndarray, shape (len(models), n + ny, n + nu)
            Each plant discretised exactly (:func:`~ctrl_uncertain.uncertainty.c2d_delay`)
            and embedded in the problem, in the state order of :attr:`P`.

        Raises
        ------
        ValueError
            If a model is not continuous time or has other dimensions.

        Examples
        --------
        >>> import control
        >>> g = control.ss([[0.0, 1.0], [-4e6, -400.0]], [[0.0, 0.0], [1e6, 2e6]],
        ...                [[1.0, 0.0]], [[0.0, 0.0]], inputs=["vcm", "pzt"])
        >>> u = UncertainStateSpace.from_ranges(g, {("A", 1, 0): (-4.4e6, -3.6e6)})
        >>> sampled_problem(u, 1e-4).plant_matrices([g]).shape
        (1, 12, 12)
        """
        models = list(models)
        Sd = []
        for i, g in enumerate(models):
            _check_continuous(g, f"models[{i}]")
            dims = (g.nstates, g.noutputs, g.ninputs)
            if dims != self.plant.shape:
                raise ValueError(
                    f"models[{i}]: (states, outputs, inputs) = {dims} differ from the "
                    f"plant's {self.plant.shape}"
                )
            gd = c2d_delay(g, self.Ts, self.delay, delayed_feedthrough=self.delayed_feedthrough)
            Sd.append(np.block([[gd.A, gd.B], [gd.C, gd.D]]))
        nom = self.plant_d.nominal
        shape = (nom.nstates + nom.noutputs, nom.nstates + nom.ninputs)
        Sc = np.array([np.block([[g.A, g.B], [g.C, g.D]]) for g in models]).reshape(
            len(models), *self.plant.basis.shape[1:]
        )
        return self._exact_problems(np.array(Sd).reshape(len(Sd), *shape), Sc)


def sampled_problem(
    plant,
    Ts: float,
    delay: float = 0.0,
    weights=None,
    *,
    disturbances=None,
    stroke_limit: float | None = None,
    delayed_feedthrough: bool | None = None,
    intersample: int = 0,
) -> SampledProblem:
    """The track-following problem of a continuous uncertain plant at the sample rate.

    Parameters
    ----------
    plant : UncertainStateSpace or control.StateSpace
        Continuous dual-stage plant (1 output, inputs vcm and pzt).
    Ts : float
        Sample time in s, > 0.
    delay : float, optional
        Computation (input) delay τ ≥ 0 in s.
    weights : TrackFollowingWeights, optional
        Weights; default ``TrackFollowingWeights()``.
    disturbances : sequence of Disturbance or PeriodicDisturbance, optional
        As for :func:`~ctrl_uncertain.robust.track_following_problem` (continuous
        filters; their discrete equivalents are used).
    stroke_limit : float, optional
        As for :func:`~ctrl_uncertain.robust.track_following_problem`.
    delayed_feedthrough : bool, optional
        Sample the plant's feedthrough ``D`` as ``D z⁻¹`` (the ε → 0⁺ limit of the
        delayed ZOH, :mod:`ctrl_uncertain.uncertainty.discretize`): a ``D`` standing
        for out-of-band stiffness settles within one sample in the real, strictly
        proper plant, so the sample at ``kT`` sees the previous held input.  Then
        ``D₂₂ = 0`` and a controller with feedthrough (``robust_h2syn(...,
        feedthrough=True)``) is possible at ``delay = 0``, without a fake delay.
        Default (None): on for ``delay = 0`` (for ``delay > 0`` the delayed ZOH does it
        already unless the delay is a whole number of samples).  No effect when ``D``
        is zero for every δ.
    intersample : int, optional
        ``N ≥ 2``: an intersample-aware 3σ criterion — the sample's position-error
        output ``z_pes`` is replaced by ``N`` outputs, the error at ``kT + jT/N``
        (``j = 0 … N−1``, exact under the hold and the delay, :mod:`._fine_grid`),
        weighted ``1/√N``, so that the H2 norm holds the mean square of the position
        over time rather than at the samples only (a design on the samples can ring
        between them).  Position disturbances keep their sample-instant value.
        Default 0: the samples only.

    Returns
    -------
    SampledProblem
        The affine discrete problem ``P`` and exact sampled problems on demand.

    Raises
    ------
    ValueError
        If ``plant`` is not continuous time, ``Ts`` is not positive, ``delay`` is
        negative, or the plant or weights are invalid for the problem.

    Examples
    --------
    >>> import control
    >>> g = control.ss([[0.0, 1.0], [-4e6, -400.0]], [[0.0, 0.0], [1e6, 2e6]],
    ...                [[1.0, 0.0]], [[0.0, 0.0]], inputs=["vcm", "pzt"])
    >>> u = UncertainStateSpace.from_ranges(g, {("A", 1, 0): (-4.4e6, -3.6e6)})
    >>> sampled_problem(u, 1e-4, delay=5e-5).P.dt
    0.0001
    """
    plant = _check_continuous(plant, "plant")
    if delayed_feedthrough is None:
        delayed_feedthrough = isinstance(delay, (int, float, np.number)) and delay == 0
    ud = c2d_uncertain(plant, Ts, delay, delayed_feedthrough=delayed_feedthrough)
    dists = None if disturbances is None else tuple(disturbances)
    P, sel = _track_following(ud, weights, None, dists, stroke_limit)
    if weights is None:
        weights = TrackFollowingWeights()
    sp = SampledProblem(
        plant,
        float(Ts),
        float(delay),
        weights,
        ud,
        P,
        1,
        2,
        tuple(sel),
        dists,
        stroke_limit,
        bool(delayed_feedthrough),
    )
    intersample = check_positive_int(intersample, "intersample", minimum=0)
    if intersample == 1:
        raise ValueError("intersample: use 0 (samples only) or N >= 2 points per sample")
    if intersample:
        sp = with_fine_rows(dataclasses.replace(sp, intersample=intersample))
    return sp


@dataclass(frozen=True, repr=False)
class SampledH2Analysis(PersistentResult):
    """Result of :func:`sampled_h2_analysis` (discrete H2 norms, spectral radii).

    Parameters
    ----------
    nominal : float
        ``‖T‖₂`` at δ = 0 (``inf`` if unstable).
    nominal_radius : float
        Spectral radius of the nominal closed loop.
    vertex_h2 : numpy.ndarray
        ``‖T‖₂`` at the exactly sampled vertices (``inf`` where unstable).
    vertex_radius : numpy.ndarray
        Their spectral radii.
    vertex_deltas : numpy.ndarray
        The vertices, shape (2^k, k).
    sample_h2 : numpy.ndarray
        ``‖T‖₂`` at the exactly sampled random points.
    sample_radius : numpy.ndarray
        Their spectral radii.
    sample_deltas : numpy.ndarray
        The samples, shape (N, k).
    model_h2 : numpy.ndarray
        ``‖T‖₂`` with each given continuous plant, discretised exactly.
    model_radius : numpy.ndarray
        Their spectral radii.
    times : dict
        Seconds spent building the sampled problems and evaluating the loops.
    data_checks : FRFLoopCheck or None
        The model-free checks of the loop on every measured FRF
        (:func:`~ctrl_uncertain.robust.frf_loop_checks`), when the data were given: the
        evidence that overrides the model (:attr:`stable` is False when a measured
        loop is Nyquist-unstable).

    Examples
    --------
    >>> SampledH2Analysis.__name__
    'SampledH2Analysis'
    """

    nominal: float
    nominal_radius: float
    vertex_h2: np.ndarray
    vertex_radius: np.ndarray
    vertex_deltas: np.ndarray
    sample_h2: np.ndarray
    sample_radius: np.ndarray
    sample_deltas: np.ndarray
    model_h2: np.ndarray
    model_radius: np.ndarray
    times: dict = field(default_factory=dict)
    data_checks: FRFLoopCheck | None = None

    @classmethod
    def _persist_types(cls) -> dict[str, type]:
        types = (FRFLoopCheck, MarginThresholds, LoopMargins, NyquistCount)
        return {t.__name__: t for t in types}

    @staticmethod
    def _max(x: np.ndarray) -> float:
        return float(np.max(x)) if x.size else float("nan")

    @property
    def worst_vertex(self) -> float:
        """Largest vertex H2 norm (``nan`` if none)."""
        return self._max(self.vertex_h2)

    @property
    def worst_sample(self) -> float:
        """Largest sampled H2 norm (``nan`` if none)."""
        return self._max(self.sample_h2)

    @property
    def worst_model(self) -> float:
        """Largest H2 norm over the given plants (``nan`` if none)."""
        return self._max(self.model_h2)

    @property
    def worst(self) -> float:
        """Largest H2 norm over the nominal, vertices, samples and plants."""
        vals = [self.nominal, *self.vertex_h2, *self.sample_h2, *self.model_h2]
        return float(np.max(vals))

    @property
    def model_stable(self) -> bool:
        """Every evaluated model loop (nominal, vertices, samples, plants) has ρ < 1."""
        radii = [self.nominal_radius, *self.vertex_radius, *self.sample_radius]
        return bool(np.all(np.array([*radii, *self.model_radius]) < 1.0))

    @property
    def data_stable(self) -> bool | None:
        """Every measured loop is Nyquist-stable (None: no data given)."""
        if self.data_checks is None:
            return None
        return bool(np.all(self.data_checks.stable))

    @property
    def stable(self) -> bool:
        """Every model loop is stable **and** no measured FRF says otherwise.

        The data are the evidence: a loop the measured FRFs show unstable is never
        called stable, however the model points look.
        """
        return self.model_stable and self.data_stable is not False

    def summary(self) -> str:
        """One line: the worst discrete H2 norms and whether every loop is stable.

        Returns
        -------
        str
            Text for ``print(result)``.
        """
        radii = np.array(
            [self.nominal_radius, *self.vertex_radius, *self.sample_radius, *self.model_radius]
        )
        text = (
            f"SampledH2Analysis: H2 nominal {self.nominal:.6g}, worst vertex "
            f"{self.worst_vertex:.6g}, worst of {self.sample_h2.size} samples "
            f"{self.worst_sample:.6g}, worst of {self.model_h2.size} plants "
            f"{self.worst_model:.6g}; largest spectral radius {radii.max():.6g} "
            f"({'all stable' if self.model_stable else 'UNSTABLE points'})"
        )
        if self.data_checks is None:
            return text + "; measured FRFs not checked"
        w = self.data_checks.worst
        n = len(self.data_checks.plants)
        data = (
            f"measured FRFs: {w['n_unstable']} of {n} loops unstable (Nyquist), worst GM "
            f"{w['gain_margin_db']:.3g} dB, PM {w['phase_margin_deg']:.3g} deg, max |S| "
            f"{w['max_sensitivity_db']:.3g} dB"
        )
        verdict = "robustly stable" if self.stable else "NOT robustly stable"
        if self.model_stable and not self.data_stable:
            verdict += " (the data contradict the model)"
        return f"{text}; {data}; verdict: {verdict}"


def sampled_h2_analysis(
    problem: SampledProblem,
    K,
    n_samples: int = 1000,
    seed=0,
    models=None,
    vertices: bool = True,
    progress: bool = False,
    data: FRFBatch | None = None,
) -> SampledH2Analysis:
    """Discrete closed-loop H2 of a controller on exactly sampled plants.

    The loop is closed point by point (:func:`~ctrl_uncertain.robust.closed_loop_points`,
    any discrete controller, also with a feedthrough) with the exact sampled problem
    (:meth:`SampledProblem.matrices`) at δ = 0, at every vertex, at ``n_samples``
    uniform random δ, and with each plant of ``models`` discretised exactly; the H2 norm
    is the Stein-equation one (:mod:`ctrl_uncertain.robust.closedloop`).

    Parameters
    ----------
    problem : SampledProblem
        From :func:`sampled_problem`.
    K : control.StateSpace
        Discrete controller with ``dt = problem.Ts`` (1 input, 2 outputs).
    n_samples : int, optional
        Number of random δ (0 for none).
    seed : int, numpy.random.Generator or None, optional
        Seed of the samples (the draws of ``problem.plant.sample_delta``).
    models : sequence of control.StateSpace, optional
        Continuous plants (e.g. identified ones) in the plant's realisation.
    vertices : bool, optional
        Evaluate the ``2^k`` vertices (refused above 16 parameters).
    progress : bool, optional
        Show a progress bar over the two steps (exact sampled plants, closed loops).
    data : FRFBatch, optional
        The measured, sampled FRFs (``sample_time = problem.Ts``): the loop is also
        checked on each of them (:func:`~ctrl_uncertain.robust.frf_loop_checks`, with
        the problem's disturbances for the predicted 3σ, warnings on), and the
        verdict :attr:`SampledH2Analysis.stable` is False if any measured loop is
        unstable.  Without it the verdict rests on the model alone.

    Returns
    -------
    SampledH2Analysis
        Norms and spectral radii per point, and the data checks.

    Notes
    -----
    On the dual-stage HDD problem (3 parameters, 22-state sampled plant, a 22-state
    controller with feedthrough; 2 shared cores) 1,000 samples, the 8 vertices and 15
    plants take about 2 s, half of it building the exact sampled plants.

    Raises
    ------
    ValueError
        If ``problem`` is not a :class:`SampledProblem`, ``K`` is not a discrete
        controller of the problem's sample time and size, ``data`` is not an FRFBatch
        sampled at ``problem.Ts``, or the arguments are invalid.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.robust import nominal_h2syn
    >>> g = control.ss([[0.0, 1.0], [-4e6, -400.0]], [[0.0, 0.0], [1e6, 2e6]],
    ...                [[1.0, 0.0]], [[0.0, 0.0]], inputs=["vcm", "pzt"])
    >>> u = UncertainStateSpace.from_ranges(g, {("A", 1, 0): (-4.4e6, -3.6e6)})
    >>> sp = sampled_problem(u, 1e-4, delay=5e-5)
    >>> K = nominal_h2syn(sp.P, sp.nmeas, sp.ncon, feedthrough=True)
    >>> sampled_h2_analysis(sp, K, n_samples=5, models=[g]).stable
    True
    """
    if not isinstance(problem, SampledProblem):
        raise ValueError(f"problem: expected a SampledProblem, got {type(problem).__name__}")
    if not isinstance(K, control.StateSpace):
        raise ValueError(f"K: expected a control.StateSpace, got {type(K).__name__}")
    if not K.isdtime(strict=True):
        raise ValueError(
            "K: is continuous time but the problem is sampled at "
            f"Ts = {problem.Ts:g} s; discretise it first (e.g. control.c2d(K, Ts, 'tustin'))"
        )
    _check_timebases(problem.P, K)
    _check_data(data, problem.Ts)
    n_samples = check_positive_int(n_samples, "n_samples", minimum=0)
    k = problem.plant.n_params
    if vertices and k > 16:
        raise ValueError(f"vertices: {k} parameters give 2**{k} vertices; pass vertices=False")
    bar = tqdm(total=2, desc="sampled_h2_analysis", unit="step", disable=not progress)
    bar.set_postfix_str("exact sampled plants")
    t0 = time.perf_counter()
    vd = np.array(list(itertools.product((-1.0, 1.0), repeat=k))) if vertices and k else None
    vd = vd if vd is not None else np.zeros((0, k))
    sd = problem.plant.sample_delta(n_samples, seed) if n_samples and k else np.zeros((0, k))
    S = problem.matrices(np.vstack([np.zeros((1, k)), vd, sd]))
    Sm = problem.plant_matrices(models) if models is not None else S[:0]
    t_build = time.perf_counter() - t0
    bar.update(1)
    bar.set_postfix_str("closed loops")
    n, dt = problem.P.shape[0], problem.Ts
    cl = closed_loop_points(np.concatenate([S, Sm]), n, K, problem.nmeas, problem.ncon)
    n_cl = n + K.nstates
    scaling = ClosedLoopScaling.from_matrix(cl[0, :n_cl, :n_cl], True)
    h, a = points_h2(cl, n_cl, dt, scaling)
    rho = np.exp(a * dt)
    bar.update(1)
    bar.close()
    nv, ns = vd.shape[0], sd.shape[0]
    iv, is_, im = slice(1, 1 + nv), slice(1 + nv, 1 + nv + ns), slice(1 + nv + ns, None)
    return SampledH2Analysis(
        nominal=float(h[0]),
        nominal_radius=float(rho[0]),
        vertex_h2=h[iv],
        vertex_radius=rho[iv],
        vertex_deltas=vd,
        sample_h2=h[is_],
        sample_radius=rho[is_],
        sample_deltas=sd,
        model_h2=h[im],
        model_radius=rho[im],
        times={"build": t_build, "evaluate": time.perf_counter() - t0 - t_build},
        data_checks=_data_checks(data, K, problem),
    )


def _check_data(data, Ts: float) -> None:
    if data is None:
        return
    if not isinstance(data, FRFBatch):
        raise ValueError(f"data: expected an FRFBatch, got {type(data).__name__}")
    m = data.measurement
    if m is None or m.sample_time is None or not np.isclose(m.sample_time, Ts, rtol=1e-9):
        got = None if m is None else m.sample_time
        raise ValueError(f"data: must be sampled at Ts = {Ts:g} s (measurement), got {got}")


def _data_checks(data, K, problem: SampledProblem) -> FRFLoopCheck | None:
    """The model-free checks on the measured FRFs, u = +K·y (warns when fragile)."""
    if data is None:
        return None
    dists = problem.disturbances
    return frf_loop_checks(data, as_lft_controller(K), 1, disturbances=dists)
