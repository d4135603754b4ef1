"""Fig. 1: the FRF batch, VCM and PZT to off-track position, every plant overlaid.

python examples/fig01_batch.py --out figures --plants 15
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import ctrl_uncertain as cu  # noqa: E402
from ctrl_uncertain.plotting import plot_batch  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="examples_out", help="output folder for PNGs")
    parser.add_argument("--plants", type=int, default=15, help="number of drives")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    batch, truth = cu.datasets.dual_stage_hdd(n_plants=args.plants, seed=args.seed)
    fig = plot_batch(batch, title=f"{batch.n_plants} synthetic dual-stage drives (paper Fig. 1)")
    fig.savefig(out / "fig01_batch.png", dpi=120)
    print(f"wrote {out / 'fig01_batch.png'}")


if __name__ == "__main__":
    main()
