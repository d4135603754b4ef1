"""Figures of the uncertainty characterisation (paper Figs. 7–10).

* :func:`plot_characterization_2d` — Fig. 7: two parameters, measurements,
  scalar box (eq. 36) and minimum-volume parallelogram (eqs. 37–38);
* :func:`plot_cost_curve` — Fig. 8: ``J_k`` against ``k`` (eq. 41), log scale;
* :func:`plot_uncertain_bode` — Figs. 9–10: Bode magnitude of random samples of
  an :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace` over measured data;
* :func:`plot_uncertain_bode_comparison` — Figs. 9 and 10 side by side;

Frequencies are rad/s in the arguments and Hz on the axes.  Every function
returns the matplotlib figure (and draws on given axes when provided).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .._validation import as_finite_array, check_frequencies, check_positive_int

__all__ = [
    "min_area_parallelogram",
    "plot_characterization_2d",
    "plot_cost_curve",
    "plot_uncertain_bode",
    "plot_uncertain_bode_comparison",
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


def min_area_parallelogram(V) -> tuple[np.ndarray, float]:
    """The exact minimum-area parallelogram enclosing 2-D points.

    For a fixed direction of one pair of sides, the area ``w₁ w(θ) / |sin(θ − θ₁)|``
    (strip widths ``w`` perpendicular to the sides) is monotone in ``θ`` between two
    directions of edges of the convex hull (on such an interval ``w(θ) = r cos(θ − φ)``
    and the derivative of ``cos(θ − φ) / sin(θ − θ₁)`` is ``−cos(θ₁ − φ) / sin²``), so
    both pairs of sides of a minimal parallelogram lie along hull edges; every pair of
    hull-edge directions is tried.  This is the true minimum of eq. 34 in 2-D, against
    which the paper's convex formulation (eqs. 37–38: ``M⁻¹`` symmetric positive
    definite) is an upper bound.

    Parameters
    ----------
    V : array_like, shape (n, 2)
        Points (at least three, not collinear).

    Returns
    -------
    corners : numpy.ndarray, shape (5, 2)
        The closed outline.
    area : float
        Its area.

    Raises
    ------
    ValueError
        If ``V`` is not an (n, 2) array of at least three non-collinear points.

    Examples
    --------
    >>> corners, area = min_area_parallelogram([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])
    >>> round(area, 12)
    1.0
    """
    from scipy.spatial import ConvexHull, QhullError

    V = as_finite_array(V, "V", ndim=2)
    if V.shape[1] != 2 or V.shape[0] < 3:
        raise ValueError(f"V: expected at least three 2-d points, got shape {V.shape}")
    try:
        hull = V[ConvexHull(V).vertices]
    except QhullError as exc:
        raise ValueError(f"V: the points are collinear ({exc})") from exc
    edges = np.roll(hull, -1, axis=0) - hull
    d = edges / np.linalg.norm(edges, axis=1)[:, None]
    normals = np.stack([-d[:, 1], d[:, 0]], axis=1)
    proj = V @ normals.T  # (n, edges)
    lo, hi = proj.min(axis=0), proj.max(axis=0)
    width = hi - lo
    cross = np.abs(d[:, None, 0] * d[None, :, 1] - d[:, None, 1] * d[None, :, 0])
    with np.errstate(divide="ignore"):
        area = np.where(cross > 1e-12, width[:, None] * width[None, :] / cross, np.inf)
    i, j = np.unravel_index(np.argmin(area), area.shape)
    N = np.stack([normals[i], normals[j]])
    corners = [
        np.linalg.solve(N, [a, b]) for a, b in ((lo[i], lo[j]), (hi[i], lo[j]), (hi[i], hi[j]))
    ]
    corners.append(np.linalg.solve(N, [lo[i], hi[j]]))
    corners.append(corners[0])
    return np.array(corners), float(area[i, j])


def plot_characterization_2d(
    V,
    scalar=None,
    vectorial=None,
    labels: Sequence[str] = ("$q_1$", "$q_2$"),
    ax=None,
):
    """Fig. 7: two uncertain parameters, box, the paper's SDP parallelogram, exact minimum.

    The SDP of eqs. 37–38 minimises the volume over shape matrices with ``M⁻¹``
    symmetric positive definite (the paper's convex formulation), which is not the
    minimum over all parallelograms; in 2-D the exact minimum is drawn beside it
    (:func:`min_area_parallelogram`).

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
        The figure; the legend reports the areas (``4 |det M|``).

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
        label=f"paper's SDP, eqs. 37-38 (M⁻¹ symmetric), area {4 * abs(np.linalg.det(Mv)):.3g}",
    )
    try:
        exact, area = min_area_parallelogram(V)
    except ValueError:  # collinear points: no parallelogram of positive area
        exact = None
    if exact is not None:
        a.plot(
            exact[:, 0],
            exact[:, 1],
            "-",
            color="C2",
            lw=1.2,
            label=f"exact minimum area (2-D), area {area:.3g}",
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
    spread: bool = False,
    spread_max: float | None = None,
):
    """Figs. 9–10: Bode magnitude of ``n`` random samples of an uncertain model.

    Samples are thin translucent lines, measured data (optional) small dots over
    them and the nominal model a thick line on top; one panel per input/output pair.
    On a 100 dB magnitude axis two models whose spreads differ by a dB look alike, so
    ``spread=True`` adds, below each panel, the spread itself: ``20 log10(max/min)``
    of the magnitude across the samples (and across the measured plants) against
    frequency, on an axis that two figures can share (``spread_max``).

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
    spread : bool, optional
        Add a row per output with the spread across samples and across the data.
    spread_max : float, optional
        Upper limit of the spread axes in dB (e.g. the same for Figs. 9 and 10).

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
    rows = 2 * ny if spread else ny
    fig, axes = _axes(ax, (rows, nu), figsize=(5.5 * nu, 3.6 * rows), sharex=True)
    hz = omega / _TWO_PI
    in_names = list(uss.nominal.input_labels)
    out_names = list(uss.nominal.output_labels)
    for i in range(ny):
        for j in range(nu):
            a = axes[2 * i if spread else i, j]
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
            if spread:
                _spread_panel(axes[2 * i + 1, j], hz, mag, data, i, j, spread_max)
            if i == ny - 1:
                axes[rows - 1, j].set_xlabel("frequency (Hz)")
    axes[0, 0].legend(loc="best", fontsize="small")
    if title is None:
        title = f"{n} random samples, {uss.n_params} uncertain parameters"
    fig.suptitle(title)
    return fig


def _spread_panel(a, hz, mag, data, i, j, spread_max) -> None:
    """Spread ``max − min`` (dB) of the samples' and the data's magnitudes vs frequency."""
    a.semilogx(hz, mag.max(axis=0) - mag.min(axis=0), color="C0", lw=1.2, label="samples")
    if data is not None and data[1].shape[0] > 1:
        dmag = 20 * np.log10(np.maximum(np.abs(data[1][:, i, j]), 1e-300))
        a.semilogx(
            data[0] / _TWO_PI,
            dmag.max(axis=0) - dmag.min(axis=0),
            color="k",
            lw=0.8,
            label="measured plants",
        )
    med = float(np.median(mag.max(axis=0) - mag.min(axis=0)))
    a.axhline(med, color="C0", ls=":", lw=1.0, label=f"samples, median {med:.2f} dB")
    a.set_ylabel("spread max/min (dB)")
    if spread_max is not None:
        a.set_ylim(0, spread_max)
    else:
        a.set_ylim(bottom=0)
    a.grid(True, which="both", alpha=0.3)
    a.legend(loc="upper left", fontsize="x-small")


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
