"""Figs. 5 and 6: pointwise-refined model against data, and model reduction.

Only reads results of :mod:`ctrl_uncertain.reduction.pointwise` and
:mod:`ctrl_uncertain.reduction.truncation`.
"""

from __future__ import annotations

import numpy as np

from ..linalg import balance_states, time_scale
from ._style import TWO_PI, db, hz, new_figure, phase_deg

__all__ = ["plot_pointwise_refinement", "plot_reduction"]


def _response(sys, omega: np.ndarray) -> np.ndarray:
    """Frequency response (ny, nu, L) of a state-space model, evaluated with numpy."""
    a, b, c, d = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n = a.shape[0]
    if n == 0:
        return np.broadcast_to(d[..., None], d.shape + omega.shape).astype(complex)
    # time-scale + diagonal balancing keeps the solve accurate for HDD-scale models
    w0 = time_scale(a)
    scale = balance_states(a / w0)
    ab, bb, cb = a / scale[:, None] * scale[None, :], b / scale[:, None], c * scale[None, :]
    x = np.linalg.solve(1j * omega[:, None, None] * np.eye(n) - ab[None], bb[None])
    return np.moveaxis(cb[None] @ x, 0, -1) + d[..., None]


def _channels(ny: int, nu: int, channels):
    if channels is None:
        return [(i, j) for i in range(ny) for j in range(nu)]
    return [(int(i), int(j)) for i, j in channels]


def _channel_title(sys, i: int, j: int) -> str:
    """``"vcm → y"`` from the system's labels (python-control's default ``u[0]``, ``y[0]``)."""
    return f"{sys.input_labels[j]} → {sys.output_labels[i]}"


def plot_pointwise_refinement(result, start=None, *, channels=None, title=None):
    """Pointwise-refined model against the data it was fitted to (paper Fig. 5).

    Magnitude (with the weight ``|W|`` of eq. 11 on a second axis) and phase,
    one column per channel, frequency in Hz.

    Parameters
    ----------
    result : RefinementResult
        Output of :func:`ctrl_uncertain.reduction.pointwise.refine_pointwise` (carries the
        data, the frequencies and the weight).
    start : control.StateSpace, optional
        Model before refinement, drawn dashed for comparison.
    channels : sequence of (int, int), optional
        (output, input) index pairs to show; default all.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; top row magnitude, bottom row phase.

    Raises
    ------
    ValueError
        If ``result`` carries no FRF data (it is not a pointwise result).

    Examples
    --------
    >>> import control, numpy as np
    >>> from ctrl_uncertain.reduction.pointwise import refine_pointwise
    >>> g = control.ss([[0, 1], [-1e8, -2e2]], [[0], [1e8]], [[1, 0]], [[0]])
    >>> w = np.linspace(1e3, 2e4, 200)
    >>> res = refine_pointwise(control.ss(g.A, 1.2 * g.B, g.C, g.D), control.frd(g(1j * w), w))
    >>> fig = plot_pointwise_refinement(res)
    """
    if result.data is None or result.omega is None:
        raise ValueError("result: not a pointwise refinement result (no data/omega)")
    omega, data = result.omega, result.data
    pairs = _channels(data.shape[0], data.shape[1], channels)
    fig, axes = new_figure(2, len(pairs), figsize=(5.5 * len(pairs) + 1.0, 6.0))
    f = hz(omega)
    model = _response(result.sys, omega)
    first = None if start is None else _response(start, omega)
    for col, (i, j) in enumerate(pairs):
        mag, ph = axes[0, col], axes[1, col]
        mag.semilogx(f, db(data[i, j]), ".", ms=2, color="0.5", label="data")
        mag.semilogx(f, db(model[i, j]), color="C0", lw=1.2, label="refined model")
        curves = [data[i, j], model[i, j]]
        if first is not None:
            mag.semilogx(f, db(first[i, j]), "--", color="C1", lw=1.0, label="start model")
            curves.append(first[i, j])
        phases = phase_deg(np.stack(curves))
        ph.semilogx(f, phases[0], ".", ms=2, color="0.5")
        ph.semilogx(f, phases[1], color="C0", lw=1.2)
        if first is not None:
            ph.semilogx(f, phases[2], "--", color="C1", lw=1.0)
        wax = mag.twinx()
        wax.semilogx(f, db(result.weight[i, j]), ":", color="C2", lw=1.0, label="weight |W|")
        wax.set_ylabel("weight |W| [dB]", color="C2")
        mag.set_title(_channel_title(start if start is not None else result.sys, i, j))
        mag.set_ylabel("magnitude [dB]")
        ph.set_ylabel("phase [deg]")
        ph.set_xlabel("frequency [Hz]")
        for ax in (mag, ph):
            ax.grid(True, which="both", alpha=0.3)
        if col == 0:
            h1, l1 = mag.get_legend_handles_labels()
            h2, l2 = wax.get_legend_handles_labels()
            mag.legend(h1 + h2, l1 + l2, fontsize="small", loc="lower left")
    fig.suptitle(
        title
        or f"Pointwise refinement (eqs. 11-21), J: {result.cost[0]:.3g} → {result.cost[-1]:.3g}"
    )
    return fig


def plot_reduction(
    full, truncated, refined=None, *, omega=None, channels=None, labels=None, title=None
):
    """Bode magnitude of full, balanced-truncated and H2-refined models (paper Fig. 6).

    Parameters
    ----------
    full : control.StateSpace
        Full-order model.
    truncated : control.StateSpace
        Balanced-truncated model.
    refined : control.StateSpace, optional
        H2-refined reduced model (eqs. 22-31).
    omega : array_like, optional
        Frequencies in rad/s; default 100 Hz to 30 kHz, log spaced.
    channels : sequence of (int, int), optional
        (output, input) index pairs to show; default all.
    labels : sequence of str, optional
        Legend labels for (full, truncated, refined).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        Per channel, the magnitudes (top) and the relative error of each reduced
        model against the full one (bottom, dB), frequency in Hz.

    Examples
    --------
    >>> import control
    >>> g = control.ss([[-1e3, 0], [0, -5e4]], [[1e3], [1e2]], [[1.0, 1.0]], [[0.0]])
    >>> r = control.ss([[-1e3]], [[1e3]], [[1.0]], [[0.0]])
    >>> fig = plot_reduction(g, r)
    """
    if omega is None:
        omega = TWO_PI * np.geomspace(100.0, 30e3, 2000)
    omega = np.asarray(omega, dtype=float)
    labels = (
        list(labels)
        if labels is not None
        else [
            f"full ({full.nstates} states)",
            f"balanced truncation ({truncated.nstates} states)",
            f"H2-refined ({refined.nstates} states)" if refined is not None else "",
        ]
    )
    models = [full, truncated] + ([refined] if refined is not None else [])
    styles = [dict(color="k", lw=1.6), dict(color="C3", ls="--", lw=1.2), dict(color="C0", lw=1.2)]
    pairs = _channels(full.noutputs, full.ninputs, channels)
    fig, axes = new_figure(2, len(pairs), figsize=(5.5 * len(pairs) + 1.0, 6.4))
    f = hz(omega)
    resp = [_response(m, omega) for m in models]
    for col, (i, j) in enumerate(pairs):
        ax, err = axes[0, col], axes[1, col]
        for r, lab, sty in zip(resp, labels, styles, strict=False):
            ax.semilogx(f, db(r[i, j]), label=lab, **sty)
        # the reduced models lie on top of the full one: their error shows the difference
        ref = np.abs(resp[0][i, j])
        for r, lab, sty in zip(resp[1:], labels[1:], styles[1:], strict=False):
            rel = np.abs(r[i, j] - resp[0][i, j]) / np.maximum(ref, np.finfo(float).tiny)
            err.semilogx(f, db(rel), label=f"{lab} − full", **sty)
        ax.set_title(_channel_title(full, i, j))
        ax.set_ylabel("magnitude [dB]")
        err.set_ylabel("|reduced − full| / |full| [dB]")
        err.set_xlabel("frequency [Hz]")
        for a in (ax, err):
            a.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize="small", loc="lower left")
    axes[1, 0].legend(fontsize="small", loc="best")
    fig.suptitle(title or "Model reduction (paper §IV, Fig. 6)")
    return fig
