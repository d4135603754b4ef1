"""The result of a robust H2 design, short to print and keepable on disk."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..uncertainty.persist import PersistentResult
from .analysis import RobustH2Analysis
from .controller import Controller

__all__ = ["RobustH2Result"]


@dataclass(frozen=True, repr=False)
class RobustH2Result(PersistentResult):
    """Result of :func:`~ctrl_uncertain.robust.robust_h2syn` (H2 norms in the plant's units).

    Both controllers are :class:`~ctrl_uncertain.robust.controller.Controller` objects
    in the LFT convention **u = +K·y** with ``y = pes = +position`` (positive feedback,
    ``P.lft(K)``, ``robust_h2_analysis(P, K)``),
    labelled with the plant's measurement and control names (``["pes"]`` →
    ``["u_vcm", "u_pzt"]`` for the dual-stage problem).  For python-control's negative
    feedback use ``K.negative`` (= −K): ``control.feedback(G, result.K.negative)`` is
    the stable loop.  ``print(result)`` gives a few lines; :meth:`save` / :meth:`load`
    keep the whole result (controllers, analyses, history) in versioned JSON.

    Parameters
    ----------
    K : Controller
        The robust controller (strictly proper, or with a feedthrough in discrete time),
        u = +K·y.
    K_nominal : Controller
        The nominal ``h2syn`` controller the design started from, u = +K·y.
    analysis : RobustH2Analysis
        Analysis of ``K`` (nominal, vertices, samples, bound).
    analysis_nominal : RobustH2Analysis
        The same analysis of ``K_nominal``.
    history : dict
        ``"stage_alpha"``, ``"stage_worst"`` (worst scenario H2 norm at the end
        of each stage, on that stage's box), ``"cost"`` (smoothed cost per
        iteration) and ``"n_scenarios"``.
    time : float
        Seconds spent optimising (excluding the final analyses).

    Examples
    --------
    >>> RobustH2Result.__name__
    'RobustH2Result'
    """

    K: Controller
    K_nominal: Controller
    analysis: RobustH2Analysis
    analysis_nominal: RobustH2Analysis
    history: dict = field(default_factory=dict)
    time: float = 0.0

    @property
    def nominal_h2(self) -> float:
        """Closed-loop H2 norm of ``K`` at δ = 0."""
        return self.analysis.nominal

    @property
    def worst_h2(self) -> float:
        """Worst H2 norm of ``K`` found at the vertices and samples."""
        return self.analysis.worst

    @property
    def bound(self) -> float:
        """Guaranteed H2 bound of ``K`` over the box (``nan`` if not computed)."""
        b = self.analysis.bound
        return b.bound if b is not None else float("nan")

    @property
    def K_feedback(self) -> Controller:
        """``K.negative``: the robust controller for ``control.feedback(G, K_feedback)``."""
        return self.K.negative

    @classmethod
    def _persist_types(cls) -> dict[str, type]:
        return RobustH2Analysis._persist_types() | {"RobustH2Analysis": RobustH2Analysis}

    def summary(self) -> str:
        """A few lines: the controllers, their worst cases and the design's time.

        Returns
        -------
        str
            Text for ``print(result)``.
        """
        stages = self.history.get("stage_alpha", [])
        lines = [
            f"RobustH2Result: {self.K.name}, {self.K.nstates} states, inputs "
            f"{list(self.K.input_labels)}, outputs {list(self.K.output_labels)}; "
            "for control.feedback(G, K) use result.K.negative",
            f"  robust : {self.analysis.summary()}",
            f"  nominal: {self.analysis_nominal.summary()}",
            f"  {len(stages)} stage(s), box sizes {[round(a, 3) for a in stages]}, "
            f"{len(self.history.get('cost', []))} iterations, {self.time:.1f} s",
        ]
        return "\n".join(lines)
