"""Figs. 2-4: SDOF circle fit, model with and without data fusion, fused sweep rates.

Fits one drive twice with the paper's method (circle fits, no joint polish): once with
every mode fitted on each channel separately (16 states), once with shared modes fused
(10 states, eqs. 7-10).

    python examples/fig02_04_circle_fusion.py --out figures
"""

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import ctrl_uncertain as cu  # noqa: E402
from ctrl_uncertain.plotting import (  # noqa: E402
    plot_circle_fit,
    plot_modal_fit,
    plot_sweep_rates,
)

MODES = cu.datasets.DUAL_STAGE_MODES_FILE  # mode table of the synthetic drives


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="examples_out", help="output folder for PNGs")
    parser.add_argument("--plants", type=int, default=1, help="number of drives generated")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    batch, _ = cu.datasets.dual_stage_hdd(n_plants=args.plants, seed=args.seed)
    drive = batch[0]  # one-plant batch: the figures show a single drive
    modes = cu.load_modes(MODES)
    separate = cu.fit_modal(drive, modes, fuse=False, polish=False, progress=False)
    fused = cu.fit_modal(drive, modes, fuse=True, polish=False, progress=False)

    figures = {
        "fig02_circle_fit.png": plot_circle_fit(
            fused, drive, mode="torsion1", channel=("y", "pzt")
        ),
        "fig03_modal_fit.png": plot_modal_fit(
            drive,
            0,
            [separate, fused],
            labels=[
                f"without fusion, {separate.models[0].n_states} states",
                f"with fusion, {fused.models[0].n_states} states",
            ],
        ),
        "fig04_sweep_rates.png": plot_sweep_rates(fused, mode="torsion1"),
    }
    for name, fig in figures.items():
        fig.savefig(out / name, dpi=120)
        print(f"wrote {out / name}")
    for m in fused.models[0].modes:
        print(f"  {m.name:9s} fn = {m.wn / (2 * math.pi):8.1f} Hz  zeta = {m.zeta:.4f}")


if __name__ == "__main__":
    main()
