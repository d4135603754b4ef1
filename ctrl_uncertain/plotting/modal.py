"""Figs. 2–4: circle fit, model vs data with and without fusion, sweep rates."""

from __future__ import annotations

import numpy as np

from ._style import db, hz, new_figure

__all__ = ["plot_circle_fit", "plot_modal_fit", "plot_sweep_rates"]


def _mode_and_channel(fit, p, mode, channel):
    model = fit.models[p]
    found = model.mode(mode)
    labels = [k for k, v in found.diagnostics.items() if isinstance(v, dict) and "circle" in v]
    if not labels:
        raise ValueError(f"mode: {mode!r} has no circle-fit diagnostics (a rigid-body mode?)")
    if channel is None:
        label = labels[-1]
    else:
        out, inp = channel
        label = f"{out}/{inp}"
        if label not in labels:
            raise ValueError(f"channel: mode {mode!r} was fitted on {labels}, not {label}")
    out, inp = label.split("/")
    c = (model.outputs.index(out), model.inputs.index(inp))
    return found, label, c


def plot_circle_fit(fit, batch, p=0, mode=None, channel=None):
    """Nyquist-plane circle fit of one mode on one channel (paper Fig. 2).

    Parameters
    ----------
    fit : ModalFit
        Result of :func:`~ctrl_uncertain.fit_modal`.
    batch : FRFBatch
        The data the fit used.
    p : int, optional
        Plant index.
    mode : str, optional
        Mode name; default the first resonant mode.
    channel : tuple of str, optional
        ``(output, input)`` names; default the mode's last channel.

    Returns
    -------
    matplotlib.figure.Figure
        Measured points in the band, dense nominal points, fitted circle and the
        point at ωn; the title gives the circle fit's fn and ζ (before the joint
        polish) and, for a polished fit, the final values of the tables.
    """
    if mode is None:
        mode = next(m.name for m in fit.models[p].modes if m.kind == "resonant")
    found, label, c = _mode_and_channel(fit, p, mode, channel)
    circle = found.diagnostics[label]["circle"]
    fig, axes = new_figure(1, 1, figsize=(6.0, 5.5), sharex=False)
    ax = axes[0, 0]
    lo, hi = circle.omega[0], circle.omega[-1]
    in_band = (batch.omega >= lo) & (batch.omega <= hi)
    data = batch.frf[p][c][in_band]
    t = np.linspace(0, 2 * np.pi, 400)
    ring = circle.center + circle.radius * np.exp(1j * t)
    ax.plot(ring.real, ring.imag, "-", color="0.6", lw=1.0, label="fitted circle (Hyper)")
    ax.plot(
        circle.points.real,
        circle.points.imag,
        "-",
        color="C0",
        lw=1.5,
        label=f"nominal curve, {circle.omega.size} dense points",
    )
    ax.plot(data.real, data.imag, "o", color="C3", ms=4, label=f"measured, {data.size} points")
    g_n = np.interp(circle.wn, circle.omega, circle.points.real) + 1j * np.interp(
        circle.wn, circle.omega, circle.points.imag
    )
    ax.plot(
        [g_n.real],
        [g_n.imag],
        "k*",
        ms=12,
        label=f"ωn = {circle.wn / (2 * np.pi):.1f} Hz (max sweep rate)",
    )
    ax.plot([circle.center.real], [circle.center.imag], "k+", ms=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("real part")
    ax.set_ylabel("imaginary part")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small", loc="best")
    # the circle fit's own ωn, ζ (eqs. 2-5) are the values before the joint polish, which
    # the tables and models report; say which is which
    title = (
        f"{fit.models[p].name}: {mode} on {label}, arc {np.degrees(circle.arc_span):.0f}°\n"
        f"circle fit (before polish): fn = {circle.wn / (2 * np.pi):.1f} Hz, "
        f"ζ = {circle.zeta:.4f}"
    )
    if getattr(fit, "polish", False):
        title += (
            f"\nafter the joint polish (tables): fn = {found.wn / (2 * np.pi):.1f} Hz, "
            f"ζ = {found.zeta:.5f}"
        )
    ax.set_title(title, fontsize="medium")
    return fig


def plot_modal_fit(batch, p, fits, labels=None):
    """Model magnitude against data, one panel per channel (paper Fig. 3).

    Parameters
    ----------
    batch : FRFBatch
        Measured data.
    p : int
        Plant index.
    fits : sequence of ModalFit
        Fits to compare, e.g. without and with data fusion.
    labels : sequence of str, optional
        Legend entries, default ``"<states> states"``.

    Returns
    -------
    matplotlib.figure.Figure
        Magnitude in dB against frequency in Hz.
    """
    fits = list(fits)
    pairs = [(i, j) for i in range(batch.n_outputs) for j in range(batch.n_inputs)]
    fig, axes = new_figure(len(pairs), 1, figsize=(8.0, 3.2 * len(pairs)))
    f = hz(batch.omega)
    for row, (i, j) in enumerate(pairs):
        ax = axes[row, 0]
        ax.semilogx(f, db(batch.frf[p, i, j]), ".", color="0.55", ms=2, label="data")
        for k, fit in enumerate(fits):
            model = fit.models[p]
            resp = model.frequency_response(batch.omega)[i, j]
            n = model.n_states
            label = labels[k] if labels is not None else f"model, {n} states"
            ax.semilogx(f, db(resp), "-", lw=1.2, color=f"C{k}", label=label)
        ax.set_ylabel("magnitude [dB]")
        ax.set_title(f"{batch.inputs[j]} → {batch.outputs[i]}")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="small")
    axes[-1, 0].set_xlabel("frequency [Hz]")
    fig.suptitle(f"{batch.plants[p]}: modal model vs data (paper Fig. 3)")
    return fig


def plot_sweep_rates(fit, p=0, mode=None):
    """Sweep rate γ(ω²) of a shared mode on each channel and fused (paper Fig. 4).

    Parameters
    ----------
    fit : ModalFit
        A fit made with ``fuse=True``.
    p : int, optional
        Plant index.
    mode : str, optional
        Name of a fused mode; default the first one.

    Returns
    -------
    matplotlib.figure.Figure
        Magnitude of γ against frequency in Hz, each channel with its fusion weight.

    Raises
    ------
    ValueError
        If the mode was not fused.
    """
    model = fit.models[p]
    fused_modes = [m for m in model.modes if "fused" in m.diagnostics]
    if not fused_modes:
        raise ValueError("fit: no fused mode (fit with fuse=True and shared modes)")
    found = fused_modes[0] if mode is None else model.mode(mode)
    if "fused" not in found.diagnostics:
        raise ValueError(f"mode: {found.name!r} was not fused")
    fused = found.diagnostics["fused"]
    weights = found.diagnostics["fusion_weights"]
    fig, axes = new_figure(1, 1, figsize=(7.0, 4.5))
    ax = axes[0, 0]
    for k, (label, weight) in enumerate(weights.items()):
        w_mid, gamma = found.diagnostics[label]["circle"].sweep()
        ax.plot(
            hz(w_mid),
            np.abs(gamma),
            "-",
            color=f"C{k}",
            lw=1.0,
            label=f"{label} (weight {weight:.3f})",
        )
    ax.plot(hz(fused.omega_mid), np.abs(fused.gamma), "k--", lw=1.5, label="fused (eq. 10)")
    ax.axvline(hz(fused.wn), color="0.5", lw=0.8)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("sweep rate |dθ/d(ω²)| [s²/rad]")  # rad / (rad/s)²
    ax.set_title(f"{model.name}: {found.name}, sweep rates (paper Fig. 4)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return fig
