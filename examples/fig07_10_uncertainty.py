"""Figs. 7-10: box vs minimum-volume characterisation, cost curve, uncertain Bode plots.

Fig. 7: two correlated modal parameters of the batch (sway mode natural frequency and
damping) with the scalar box (eq. 36) and the minimum-volume parallelogram (eqs. 37-38).
Fig. 8: approximation cost J_k against the number k of uncertain parameters (eq. 41).
Figs. 9-10: 100 random samples of the uncertain model with 3 parameters and with every
parameter kept, over the measured data.

    python examples/fig07_10_uncertainty.py --out figures --plants 15
"""

import argparse
from pathlib import Path

import matplotlib
import numpy as np

matplotlib.use("Agg")

import ctrl_uncertain as cu  # noqa: E402
from ctrl_uncertain.plotting import (  # noqa: E402
    plot_characterization_2d,
    plot_cost_curve,
    plot_uncertain_bode_comparison,
)

MODES = cu.datasets.DUAL_STAGE_MODES_FILE  # mode table of the synthetic drives


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="examples_out", help="output folder for PNGs")
    parser.add_argument("--plants", type=int, default=15, help="number of drives")
    parser.add_argument("--params", type=int, default=3, help="uncertain parameters kept")
    parser.add_argument("--samples", type=int, default=100, help="Bode samples per model")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    batch, _ = cu.datasets.dual_stage_hdd(n_plants=args.plants, seed=args.seed)
    fit = cu.fit_modal(batch, cu.load_modes(MODES), fuse=True, progress=False)

    # Fig. 7: two modal parameters that vary together, in the normalised coordinates
    # y = M^-1 (v - qbar) of eq. 44, so that both axes span [-1, 1].
    names, table = fit.parameters()
    V = table[:, [names.index("sway.wn"), names.index("sway.zeta")]]
    qbar, M = cu.scalar_characterization(V)
    Y = (V - qbar) / np.diag(M)
    fig = plot_characterization_2d(
        Y, labels=(r"sway $\omega_n$, normalised", r"sway $\zeta$, normalised")
    )
    fig.savefig(out / "fig07_characterization.png", dpi=120)

    # Figs. 8-10: the uncertain state-space models of the whole batch.
    models = fit.statespaces()
    few = cu.UncertainStateSpace.from_models(models, n_params=args.params)
    every = cu.UncertainStateSpace.from_models(models)
    fig = plot_cost_curve(few.characterization, mark=args.params)
    fig.savefig(out / "fig08_cost_curve.png", dpi=120)
    fig = plot_uncertain_bode_comparison(
        [few, every],
        labels=[f"{few.n_params} uncertain parameters", f"all {every.n_params} parameters"],
        n=args.samples,
        seed=args.seed,
        data=(batch.omega, batch.frf),
    )
    fig.savefig(out / "fig09_10_uncertain_bode.png", dpi=120)

    contained = sum(every.contains(m) for m in models)
    ch = few.characterization
    print(
        f"{len(models)} plants: {ch.fixed.size} non-zero entries of [A B; C D], "
        f"{int(ch.fixed.sum())} of them equal on every plant"
    )
    print(
        f"k = {few.n_params}: J_k = {ch.cost_curve[few.n_params]:.3g}; "
        f"all {every.n_params} parameters contain {contained}/{len(models)} plants"
    )
    for name in ("fig07_characterization", "fig08_cost_curve", "fig09_10_uncertain_bode"):
        print(f"wrote {out / (name + '.png')}")


if __name__ == "__main__":
    main()
