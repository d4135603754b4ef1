"""Bode plots of an uncertain model drawn by python-control (``UncertainStateSpace.bode_plot``).

:func:`uncertain_bode_plot` returns python-control's :class:`control.ControlPlot` with
magnitude and phase: the samples as one set (one legend entry), measured data, the
nominal model.  For the paper's magnitude-only Figs. 9–10 see
:func:`~ctrl_uncertain.plotting.plot_uncertain_bode`.
"""

from __future__ import annotations

import control

from .._validation import check_frequencies, check_positive_int
from .uncertainty import _check_data, _default_omega

__all__ = ["UncertainBodePlot", "uncertain_bode_plot"]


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
    >>> import numpy as np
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
