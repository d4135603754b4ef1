"""Figs. 5-6: pointwise refinement against data, balanced truncation + H2 refinement.

Fig. 5: the fused circle-fit model of one drive (10 states) with B and C refined against
the measured FRF, weight 1/|F| (eqs. 11-21). Fig. 6: the unfused 16-state model cut to
10 states by balanced truncation, then B and C refined in the H2 sense (eqs. 22-31).

    python examples/fig05_06_refinement.py --out figures
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import ctrl_uncertain as cu  # noqa: E402
from ctrl_uncertain.plotting import plot_pointwise_refinement, plot_reduction  # noqa: E402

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
    drive = batch[0]
    modes = cu.load_modes(MODES)

    # Fig. 5: pointwise refinement of the fused circle-fit model (A fixed).
    fused = cu.fit_modal(drive, modes, fuse=True, polish=False, progress=False)
    start = fused.statespaces()[0]
    point = cu.refine_pointwise(start, drive, weight="inverse")
    print(
        f"pointwise: J^p_mr {point.cost[0]:.3g} -> {point.cost[-1]:.3g} "
        f"in {point.n_iter} iterations"
    )
    fig = plot_pointwise_refinement(point, start, title="pointwise refinement (paper Fig. 5)")
    fig.savefig(out / "fig05_pointwise.png", dpi=120)

    # Fig. 6: balanced truncation of the unfused model, then H2 refinement.
    separate = cu.fit_modal(drive, modes, fuse=False, polish=False, progress=False)
    full = separate.statespaces()[0]
    truncated = cu.balanced_truncation(full, start.nstates)
    h2 = cu.refine_h2(full, truncated)
    print(
        f"balanced truncation {full.nstates} -> {truncated.nstates} states; "
        f"H2 refinement: J_mr {h2.cost[0]:.3g} -> {h2.cost[-1]:.3g}"
    )
    fig = plot_reduction(full, truncated, h2.sys, title="model reduction (paper Fig. 6)")
    fig.savefig(out / "fig06_reduction.png", dpi=120)
    print(f"wrote {out / 'fig05_pointwise.png'} and {out / 'fig06_reduction.png'}")


if __name__ == "__main__":
    main()
