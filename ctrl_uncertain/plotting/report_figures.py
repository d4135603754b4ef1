"""The figures of a run's report (paper Figs. 1–10), drawn from a ``PipelineResult``.

:func:`draw_report_figures` writes one PNG per figure of :data:`FIGURES` that the run
has data for; :mod:`ctrl_uncertain.report` embeds them in ``report.html``.  Figs. 9
and 10 carry a row with the spread across samples on a common axis, so that the
difference between the k-parameter and the all-parameter model shows; Fig. 7 draws the
paper's SDP parallelogram beside the exact minimum-area one.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

__all__ = ["FIGURES", "draw_report_figures"]

#: File names of the figures, in the paper's order.
FIGURES = (
    "fig01_frf.png",
    "fig02_circle_fit.png",
    "fig03_fusion.png",
    "fig04_sweep_rate.png",
    "fig05_pointwise.png",
    "fig06_truncation.png",
    "fig07_characterization.png",
    "fig08_cost_curve.png",
    "fig09_samples_k.png",
    "fig10_samples_all.png",
)


def draw_report_figures(result, folder: Path, progress: bool = False) -> float:
    """Draw every figure of a run into ``folder``.

    Parameters
    ----------
    result : PipelineResult
        What :func:`~ctrl_uncertain.app.pipeline.run_pipeline` returned.
    folder : pathlib.Path
        Existing folder for the PNG files.
    progress : bool, optional
        Show a progress bar over the figures.

    Returns
    -------
    float
        Seconds spent drawing.
    """
    import matplotlib.pyplot as plt
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    spread_max = _spread_max(result)

    from .. import plotting

    batch, fit = result.batch, result.fit
    draw = {
        "fig01_frf.png": lambda: plotting.plot_batch(batch),
        "fig02_circle_fit.png": lambda: plotting.plot_circle_fit(fit, batch, 0),
        "fig03_fusion.png": lambda: plotting.plot_modal_fit(
            batch, 0, [result.fit_separate, fit], labels=_fit_labels(result)
        ),
        "fig04_sweep_rate.png": lambda: plotting.plot_sweep_rates(fit, 0),
        "fig05_pointwise.png": lambda: plotting.plot_pointwise_refinement(
            result.pointwise[0], title=f"{batch.plants[0]}: pointwise refinement (paper Fig. 5)"
        ),
        "fig06_truncation.png": lambda: plotting.plot_reduction(
            result.truncation["full"],
            result.truncation["truncated"],
            result.truncation["refined"],
            omega=batch.omega,
        ),
        "fig07_characterization.png": lambda: _fig07(result),
        "fig08_cost_curve.png": lambda: plotting.plot_cost_curve(
            result.uncertain_all.characterization, mark=result.uncertain.n_params
        ),
        "fig09_samples_k.png": lambda: _samples_figure(
            result,
            result.uncertain,
            f"{result.uncertain.n_params} uncertain parameters",
            9,
            spread_max,
        ),
        "fig10_samples_all.png": lambda: _samples_figure(
            result,
            result.uncertain_all,
            f"all {result.uncertain_all.n_params} parameters",
            10,
            spread_max,
        ),
    }
    for name in tqdm(FIGURES, desc="figures", unit="figure", disable=not progress):
        if name == "fig05_pointwise.png" and not result.pointwise:
            continue
        if name == "fig06_truncation.png" and not result.truncation:
            continue
        if name == "fig04_sweep_rate.png" and not any(
            "fused" in m.diagnostics for m in fit.models[0].modes
        ):
            continue  # no mode was fused (fuse = false, or no shared mode)
        fig = draw[name]()
        fig = fig if hasattr(fig, "savefig") else fig.figure
        fig.savefig(folder / name, dpi=110)
        plt.close(fig)
    return time.perf_counter() - t0


def _samples_figure(result, uss, what: str, number: int, spread_max: float):
    """Bode magnitudes of random samples over the data, with the spread (Figs. 9, 10).

    The spread row (max/min across samples, dB) shares its axis between the two
    figures, so the difference between the models shows.
    """
    from .uncertainty import plot_uncertain_bode

    batch = result.batch
    return plot_uncertain_bode(
        uss,
        n=result.config.output["samples"],
        omega=batch.omega,
        data=(batch.omega, batch.frf),
        title=f"{result.config.output['samples']} random samples, {what} (paper Fig. {number})",
        spread=True,
        spread_max=spread_max,
    )


def _sample_spread(uss, result, n: int) -> np.ndarray:
    """``20 log10(max/min)`` of the samples' magnitudes, (ny, nu, L)."""
    mag = np.abs(uss.frequency_response(result.batch.omega, n=n, seed=0))
    return 20 * np.log10(mag.max(0) / mag.min(0))


def _spread_max(result) -> float:
    """A common upper limit (dB) for the spread rows of Figs. 9 and 10."""
    n = result.config.output["samples"]
    peaks = [
        np.percentile(_sample_spread(u, result, n), 99.5)
        for u in (result.uncertain, result.uncertain_all)
    ]
    return 1.15 * float(max(peaks)) if max(peaks) > 0 else 1.0


def _fit_labels(result):
    return [
        f"no fusion, {result.fit_separate.models[0].n_states} states",
        f"{'fusion' if result.fit.fuse else 'no fusion'}, {result.fit.models[0].n_states} states",
    ]


def _fig07_pair(result):
    """The two most correlated varying entries, normalised as in eq. 44, and their labels."""
    from ..uncertainty import scalar_characterization

    entries = result.uncertain_all.entries
    values = np.array([[_entry(sys, e) for e in entries] for sys in result.models])
    varying = np.flatnonzero(values.std(0) > 0)
    corr = np.corrcoef(values[:, varying].T)
    np.fill_diagonal(corr, 0)
    a, b = np.unravel_index(np.argmax(np.abs(corr)), corr.shape)
    i, j = varying[a], varying[b]
    # normalised as in eq. 44, so the box is [-1, 1]² and the correlation shows (Fig. 7)
    raw = values[:, [i, j]]
    qbar, m = scalar_characterization(raw)
    pair = (raw - qbar) / np.diag(m)
    labels = [f"{entries[i]}, normalised (eq. 44)", f"{entries[j]}, normalised (eq. 44)"]
    return pair, labels


def _fig07(result):
    """Two most correlated varying entries: box, the paper's SDP, the exact minimum (Fig. 7)."""
    from ..uncertainty import scalar_characterization, vectorial_characterization
    from .uncertainty import plot_characterization_2d

    pair, labels = _fig07_pair(result)
    return plot_characterization_2d(
        pair, scalar_characterization(pair), vectorial_characterization(pair), labels=labels
    )


def _entry(sys, label: str) -> float:
    """Value of an entry labelled like ``"B[3, 1]"`` (UncertainStateSpace.entries)."""
    matrix, rest = label.split("[", 1)
    i, j = (int(v) for v in rest.rstrip("]").split(","))
    return float(np.asarray(getattr(sys, matrix))[i, j])
