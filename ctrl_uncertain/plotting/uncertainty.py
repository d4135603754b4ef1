"""Figures of the uncertainty characterisation (paper Figs. 7–10).

* :func:`plot_characterization_2d` — Fig. 7: two parameters, measurements,
  scalar box (eq. 36) and minimum-volume parallelogram (eqs. 37–38);
* :func:`plot_cost_curve` — Fig. 8: ``J_k`` against ``k`` (eq. 41), log scale;
* :func:`plot_uncertain_bode` — Figs. 9–10: Bode magnitude of random samples of
  an :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace` over measured data;
* :func:`plot_uncertain_bode_comparison` — Figs. 9 and 10 side by side;
* :func:`uncertain_bode_plot` — magnitude and phase of samples by :func:`control.bode_plot`,
  a :class:`control.ControlPlot` (``UncertainStateSpace.bode_plot``).

Frequencies are rad/s in the arguments and Hz on the axes.  Every function
returns the matplotlib figure (and draws on given axes when provided).
"""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np

from .._validation import as_finite_array, check_frequencies, check_positive_int

__all__ = [
    "plot_characterization_2d",
    "plot_cost_curve",
    "plot_uncertain_bode",
    "plot_uncertain_bode_comparison",
    "uncertain_bode_plot",
    "UncertainBodePlot",
]

_TWO_PI = 2.0 * np.pi


def _axes(ax, shape=(1, 1), **kw):
    import matplotlib.pyplot as plt

    if ax is None:
        fig, axes = plt.subplots(*shape, squeeze=False, layout="constrained", **kw)
        return fig, axes
    axes = np.asarray(ax, dtype=object).reshape(shape)
    return axes.flat[0].figure, axes


def _parallelotope(qbar, M) -> np.ndarray:
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1], [-1, -1]], dtype=float)
    return qbar + corners @ np.asarray(M).T


def plot_characterization_2d(
    V,
    scalar=None,
    vectorial=None,
    labels: Sequence[str] = ("$q_1$", "$q_2$"),
    ax=None,
):
    """Fig. 7: two uncertain parameters, box and minimum-volume parallelogram.

    Parameters
    ----------
    V : array_like, shape (n_plants, 2)
        Measurement vectors (eq. 33).
    scalar : (qbar, M), optional
        Scalar characterisation (eq. 36); computed when omitted.
    vectorial : (qbar, M), optional
        Vectorial characterisation (eqs. 37–38); computed when omitted.
    labels : sequence of two str, optional
        Axis labels.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; the legend reports both areas (``4 |det M|``).

    Raises
    ------
    ValueError
        If ``V`` does not have two columns.

    Examples
    --------
    >>> V = [[-1.0, -1.0], [1.0, 1.0], [-0.5, 0.2], [0.5, -0.2], [0.0, 0.1]]
    >>> fig = plot_characterization_2d(V)
    """
    from ..uncertainty.characterize import (
        scalar_characterization,
        vectorial_characterization,
    )

    V = as_finite_array(V, "V", ndim=2)
    if V.shape[1] != 2:
        raise ValueError(f"V: expected 2 parameters (columns), got shape {V.shape}")
    if scalar is None:
        scalar = scalar_characterization(V)
    if vectorial is None:
        vectorial = vectorial_characterization(V)
    qs, Ms = scalar
    qv, Mv = vectorial
    fig, axes = _axes(ax)
    a = axes[0, 0]
    box = _parallelotope(np.asarray(qs), Ms)
    par = _parallelotope(np.asarray(qv), Mv)
    a.plot(
        box[:, 0],
        box[:, 1],
        "k-",
        lw=1.5,
        label=f"scalar box (eq. 36), area {4 * abs(np.linalg.det(Ms)):.3g}",
    )
    a.plot(
        par[:, 0],
        par[:, 1],
        "C3--",
        lw=1.5,
        label=f"min-volume (eqs. 37-38), area {4 * abs(np.linalg.det(Mv)):.3g}",
    )
    a.plot(V[:, 0], V[:, 1], "o", color="C0", ms=5, label="measurements $v_j$")
    a.set_xlabel(labels[0])
    a.set_ylabel(labels[1])
    a.set_title("Uncertainty characterisation of two parameters (Fig. 7)")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(True, alpha=0.3)
    a.legend(loc="best", fontsize="small")
    return fig


def plot_cost_curve(result, ax=None, mark: int | None = None):
    """Fig. 8: perturbation approximation cost ``J_k`` against ``k`` (eq. 41).

    Parameters
    ----------
    result : DimensionReduction, Characterization or array_like
        Anything with a ``cost_curve`` (``J_k`` for ``k = 0 … m``), or that array.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on.
    mark : int, optional
        A chosen ``k`` to highlight.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; ``J_k = 0`` (exact, beyond the rank) is drawn at the bottom
        edge as open markers since a log axis cannot show 0.

    Raises
    ------
    ValueError
        If the cost curve is not a finite non-negative 1-d array.

    Examples
    --------
    >>> fig = plot_cost_curve([3.0, 1.0, 0.1, 0.0])
    """
    cost = getattr(result, "cost_curve", result)
    cost = as_finite_array(cost, "cost_curve", ndim=1)
    if np.any(cost < 0):
        raise ValueError("cost_curve: J_k must be non-negative")
    fig, axes = _axes(ax)
    a = axes[0, 0]
    k = np.arange(cost.size)
    pos = cost > 0
    a.semilogy(k[pos], cost[pos], "o-", color="C0", label="$J_k^o$ (eq. 41)")
    if (~pos).any():
        floor = cost[pos].min() / 10 if pos.any() else 1.0
        a.semilogy(
            k[~pos],
            np.full((~pos).sum(), floor),
            "o",
            mfc="none",
            color="C0",
            label="$J_k^o = 0$ (exact)",
        )
    if mark is not None and 0 <= mark < cost.size and cost[mark] > 0:
        a.semilogy(
            [mark], [cost[mark]], "s", color="C3", ms=9, mfc="none", label=f"chosen k = {mark}"
        )
    from matplotlib.ticker import MaxNLocator

    a.xaxis.set_major_locator(MaxNLocator(integer=True))
    a.set_xlabel("dimension k of the reduced subspace")
    a.set_ylabel("approximation cost $J_k$")
    a.set_title("Perturbation approximation cost vs. dimension (Fig. 8)")
    a.grid(True, which="both", alpha=0.3)
    a.legend(loc="best", fontsize="small")
    return fig


def _default_omega(uss) -> np.ndarray:
    wn = np.abs(np.linalg.eigvals(uss.nominal.A)) if uss.shape[0] else np.zeros(0)
    wn = wn[wn > 0]
    lo, hi = (wn.min() / 10, wn.max() * 3) if wn.size else (1.0, 1e5)
    return np.logspace(np.log10(lo), np.log10(hi), 1500)


def _check_data(data, ny: int, nu: int):
    if data is None:
        return None
    if not isinstance(data, (tuple, list)) or len(data) != 2:
        raise ValueError("data: expected a tuple (omega, frf)")
    omega = check_frequencies(data[0], "data[0] (omega)")
    frf = as_finite_array(data[1], "data[1] (frf)", dtype=complex)
    if frf.ndim == 3:
        frf = frf[None]
    if frf.ndim != 4 or frf.shape[1:] != (ny, nu, omega.size):
        raise ValueError(
            f"data[1] (frf): expected shape (P, {ny}, {nu}, {omega.size}), got {frf.shape}"
        )
    return omega, frf


def plot_uncertain_bode(
    uss,
    n: int = 100,
    omega=None,
    seed=0,
    data=None,
    ax=None,
    title: str | None = None,
):
    """Figs. 9–10: Bode magnitude of ``n`` random samples of an uncertain model.

    Samples are thin translucent lines, measured data (optional) small dots over
    them and the nominal model a thick line on top; one panel per input/output pair.

    Parameters
    ----------
    uss : UncertainStateSpace
        The uncertain model.
    n : int, optional
        Number of random samples (δ uniform in the box, drawn with ``seed``).
    omega : array_like, optional
        Frequencies in rad/s; default: the data's grid, else a log grid around the
        nominal model's natural frequencies.
    seed : int, numpy.random.Generator or None, optional
        Seed of the samples.
    data : tuple (omega, frf), optional
        Measured FRFs: ``omega`` (L,) rad/s and ``frf`` (P, ny, nu, L) or (ny, nu, L).
    ax : matplotlib Axes or array of Axes, optional
        ``ny × nu`` axes to draw on.
    title : str, optional
        Figure title; default states the number of samples and parameters.

    Returns
    -------
    matplotlib.figure.Figure
        The figure (x axis in Hz, magnitude in dB).

    Raises
    ------
    ValueError
        If ``n``, ``omega`` or ``data`` are invalid.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2) * 0.1])
    >>> fig = plot_uncertain_bode(u, n=5)
    """
    n = check_positive_int(n, "n")
    _, ny, nu = uss.shape
    data = _check_data(data, ny, nu)
    if omega is None:
        omega = data[0] if data is not None else _default_omega(uss)
    omega = check_frequencies(omega, "omega")
    frf = uss.frequency_response(omega, n=n, seed=seed)
    nom = uss.frequency_response(omega)[0]
    fig, axes = _axes(ax, (ny, nu), figsize=(5.5 * nu, 3.6 * ny), sharex=True)
    hz = omega / _TWO_PI
    in_names = list(uss.nominal.input_labels)
    out_names = list(uss.nominal.output_labels)
    for i in range(ny):
        for j in range(nu):
            a = axes[i, j]
            if data is not None:
                dmag = 20 * np.log10(np.maximum(np.abs(data[1][:, i, j]), 1e-300))
                for p in range(dmag.shape[0]):
                    # thin dark lines on top of the samples: the data stay readable and
                    # the spread of the samples shows around them (Figs. 9-10)
                    a.semilogx(
                        data[0] / _TWO_PI,
                        dmag[p],
                        "-",
                        color="k",
                        lw=0.4,
                        alpha=0.6,
                        label="measured" if p == 0 else None,
                        zorder=3,
                    )
            mag = 20 * np.log10(np.maximum(np.abs(frf[:, i, j]), 1e-300))
            a.semilogx(hz, mag.T, color="C0", lw=0.8, alpha=0.35, zorder=2)
            a.plot([], [], color="C0", lw=0.8, alpha=0.6, label=f"{n} random samples")
            a.semilogx(
                hz,
                20 * np.log10(np.maximum(np.abs(nom[i, j]), 1e-300)),
                color="C3",
                lw=1.6,
                label="nominal",
                zorder=4,
            )
            a.set_title(f"{in_names[j]} → {out_names[i]}", fontsize="medium")
            a.set_ylabel("magnitude (dB)")
            a.grid(True, which="both", alpha=0.3)
            if i == ny - 1:
                a.set_xlabel("frequency (Hz)")
    axes[0, 0].legend(loc="best", fontsize="small")
    if title is None:
        title = f"{n} random samples, {uss.n_params} uncertain parameters"
    fig.suptitle(title)
    return fig


def plot_uncertain_bode_comparison(
    models: Sequence,
    labels: Sequence[str] | None = None,
    n: int = 100,
    omega=None,
    seed=0,
    data=None,
):
    """Figs. 9 and 10 side by side: the same data under several uncertain models.

    Parameters
    ----------
    models : sequence of UncertainStateSpace
        E.g. the 3-parameter model (Fig. 9) and the all-parameter model (Fig. 10).
    labels : sequence of str, optional
        Panel titles; default from the parameter counts.
    n : int, optional
        Samples per model.
    omega : array_like, optional
        Frequencies in rad/s (see :func:`plot_uncertain_bode`).
    seed : int, numpy.random.Generator or None, optional
        Seed of the samples.
    data : tuple (omega, frf), optional
        Measured data overlaid on every panel.

    Returns
    -------
    matplotlib.figure.Figure
        One row per input/output pair, one column per model per input.

    Raises
    ------
    ValueError
        If ``models`` is empty or the models differ in size.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2) * 0.1])
    >>> fig = plot_uncertain_bode_comparison([u, u], n=5)
    """
    import matplotlib.pyplot as plt

    models = list(models)
    if not models:
        raise ValueError("models: need at least one model")
    _, ny, nu = models[0].shape
    if any(m.shape[1:] != (ny, nu) for m in models):
        raise ValueError("models: all models must have the same inputs and outputs")
    if labels is None:
        labels = [f"{m.n_params} uncertain parameters" for m in models]
    if len(labels) != len(models):
        raise ValueError(f"labels: expected {len(models)} labels, got {len(labels)}")
    fig, axes = plt.subplots(
        ny,
        nu * len(models),
        squeeze=False,
        sharex=True,
        sharey="row",
        layout="constrained",
        figsize=(4.5 * nu * len(models), 3.6 * ny),
    )
    for c, (model, label) in enumerate(zip(models, labels, strict=True)):
        sub = axes[:, c * nu : (c + 1) * nu]
        plot_uncertain_bode(model, n=n, omega=omega, seed=seed, data=data, ax=sub)
        for a in sub[0]:
            a.set_title(f"{label}\n{a.get_title()}", fontsize="medium")
    fig.suptitle(f"{n} random samples of each uncertain model (Figs. 9-10)")
    return fig


class UncertainBodePlot(control.ControlPlot):
    """python-control's :class:`control.ControlPlot` plus ``savefig`` of its figure.

    Parameters
    ----------
    lines : numpy.ndarray
        Line lists per axes (as in ``control.ControlPlot``).
    axes : numpy.ndarray
        The axes.
    figure : matplotlib.figure.Figure
        The figure.
    legend : numpy.ndarray, optional
        Legends per axes.
    """

    def savefig(self, *args, **kwargs):
        """Save the figure (:meth:`matplotlib.figure.Figure.savefig`).

        Parameters
        ----------
        *args, **kwargs
            Passed to ``self.figure.savefig``.

        Returns
        -------
        None
            What matplotlib returns.
        """
        return self.figure.savefig(*args, **kwargs)


def uncertain_bode_plot(uss, n: int = 20, omega=None, seed=0, data=None, ax=None, **kwargs):
    """Bode plot (magnitude and phase) of an uncertain model, drawn by python-control.

    :func:`control.bode_plot` of ``uss.frd(omega, n, seed)``: the ``n`` random
    samples as one light-grey set with a single legend entry, measured data (optional)
    as dotted lines (one entry), the nominal model as a black line on top.  Frequency
    in Hz unless ``Hz=False`` is passed.

    Parameters
    ----------
    uss : UncertainStateSpace
        The uncertain model.
    n : int, optional
        Number of random samples (0: the nominal only).
    omega : array_like, optional
        Frequencies in rad/s; default the data's grid, else a log grid around the
        nominal model's natural frequencies.
    seed : int, numpy.random.Generator or None, optional
        Seed of the samples.
    data : tuple (omega, frf), optional
        Measured FRFs: ``omega`` (L,) rad/s and ``frf`` (P, ny, nu, L) or (ny, nu, L).
    ax : array of matplotlib Axes, optional
        ``2 ny × nu`` axes (magnitude and phase rows), as for :func:`control.bode_plot`.
    **kwargs
        Passed to :func:`control.bode_plot` (``Hz``, ``title``, ``dB``, …).

    Returns
    -------
    UncertainBodePlot
        A :class:`control.ControlPlot` (``.figure``, ``.axes``, ``.lines``,
        ``.legend``) with ``savefig``.

    Raises
    ------
    ValueError
        If ``n``, ``omega`` or ``data`` are invalid.

    Examples
    --------
    >>> import control
    >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
    >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.2, 0.0])])
    >>> cp = uncertain_bode_plot(u, n=5)
    >>> [t.get_text() for t in cp.legend[0, 0].get_texts()]
    ['5 samples', 'nominal']
    """
    n = check_positive_int(n, "n", minimum=0)
    _, ny, nu = uss.shape
    data = _check_data(data, ny, nu)
    if omega is None:
        omega = data[0] if data is not None else _default_omega(uss)
    omega = check_frequencies(omega, "omega")
    resp = uss.frd(omega, n=n, seed=seed)
    kwargs.setdefault("Hz", True)
    kwargs.setdefault(
        "title",
        f"Bode plot: nominal and {n} random samples, {uss.n_params} uncertain parameters",
    )

    # python-control labels lines by system name and leaves names starting with "_"
    # out of the legend: one visible name per set (its label= argument mis-broadcasts
    # for systems with more inputs than outputs in control 0.10.2)
    def renamed(systems, first: str, rest: str):
        for i, sys in enumerate(systems):
            sys.name = sys.sysname = first if i == 0 else f"_{rest} {i}"
        return list(systems)

    if ax is None:  # python-control draws into the current figure if its axes fit
        import matplotlib.pyplot as plt

        plt.figure()
    if n:
        cp = control.bode_plot(
            renamed(resp[1:], f"{n} samples", "sample"),
            ax=ax,
            color="0.65",
            linewidth=0.6,
            **kwargs,
        )
        ax = cp.axes
    if data is not None:
        measured = [
            control.FrequencyResponseData(
                frf, data[0], inputs=uss.input_labels, outputs=uss.output_labels
            )
            for frf in data[1]
        ]
        cp = control.bode_plot(
            renamed(measured, "measured", "measured"),
            ax=ax,
            color="C0",
            linestyle=":",
            linewidth=0.8,
            **kwargs,
        )
        ax = cp.axes
    cp = control.bode_plot(resp[0], ax=ax, color="k", linewidth=1.4, **kwargs)
    return UncertainBodePlot(cp.lines, cp.axes, cp.figure, cp.legend)
