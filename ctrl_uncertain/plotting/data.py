"""Fig. 1: the measured FRFs of every plant of a batch."""

from __future__ import annotations

from ._style import db, hz, new_figure, phase_deg, plant_colors

__all__ = ["plot_batch"]


def plot_batch(batch, *, channels=None, title=None):
    """Magnitude and phase of every plant's FRF, one column per channel (paper Fig. 1).

    Parameters
    ----------
    batch : FRFBatch
        The measured data.
    channels : sequence of (output, input), optional
        Channels to show, by name or index; default every output/input pair.
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
        The figure; ``fig.axes`` holds magnitude axes (top row) and phase axes
        (bottom row), frequency in Hz.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> from ctrl_uncertain.plotting import plot_batch
    >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=3)
    >>> fig = plot_batch(batch)
    """
    if channels is None:
        channels = [(i, j) for i in range(batch.n_outputs) for j in range(batch.n_inputs)]
    pairs = [batch.channel_index(o, i) for o, i in channels]
    fig, axes = new_figure(2, len(pairs), figsize=(5.5 * len(pairs) + 1.5, 6.0))
    colors = plant_colors(batch.n_plants)
    f = hz(batch.omega)
    for col, (i, j) in enumerate(pairs):
        mag, phase = axes[0, col], axes[1, col]
        phases = phase_deg(batch.frf[:, i, j])
        for p in range(batch.n_plants):
            g = batch.frf[p, i, j]
            label = batch.plants[p] if batch.n_plants <= 15 and col == 0 else None
            mag.semilogx(f, db(g), color=colors[p], lw=0.8, label=label)
            phase.semilogx(f, phases[p], color=colors[p], lw=0.8)
        mag.set_title(f"{batch.inputs[j]} → {batch.outputs[i]}")
        mag.set_ylabel("magnitude [dB]")
        phase.set_ylabel("phase [deg]")
        phase.set_xlabel("frequency [Hz]")
        for ax in (mag, phase):
            ax.grid(True, which="both", alpha=0.3)
    if batch.n_plants <= 15:
        fig.legend(loc="outside right upper", fontsize="small", title=f"{batch.n_plants} plants")
    else:
        axes[0, -1].text(
            0.98, 0.95, f"{batch.n_plants} plants", transform=axes[0, -1].transAxes, ha="right"
        )
    fig.suptitle(title or "Measured frequency responses (paper Fig. 1)")
    return fig
