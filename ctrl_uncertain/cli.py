"""Command line: ``ctrl-uncertain demo`` and friends.

Nothing in the package imports this module.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]

_EPILOG = """examples:
  ctrl-uncertain demo --out demo_out      synthetic dual-stage HDD batch -> figures
"""


def _cmd_demo(args: argparse.Namespace) -> int:
    import matplotlib

    matplotlib.use("Agg")
    from . import datasets
    from .plotting import plot_batch

    out = Path(args.out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    batch, _ = datasets.dual_stage_hdd(n_plants=args.plants, noise=args.noise, seed=args.seed)
    batch.save(out / "batch.npz")
    fig = plot_batch(batch)
    fig.savefig(out / "figures" / "fig01_frf.png", dpi=120)
    if not args.quiet:
        print(f"wrote {out / 'batch.npz'} and {out / 'figures' / 'fig01_frf.png'}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``ctrl-uncertain``.

    Returns
    -------
    argparse.ArgumentParser
        Parser with one sub-command per job.
    """
    parser = argparse.ArgumentParser(
        prog="ctrl-uncertain",
        description="Uncertain low-order models from batches of measured FRFs.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser(
        "demo",
        help="run the pipeline on the bundled synthetic dual-stage HDD batch",
        description="Generate the synthetic dual-stage HDD batch and write its figures.",
    )
    demo.add_argument("--out", default="ctrl_uncertain_demo", help="output folder")
    demo.add_argument("--plants", type=int, default=15, help="number of drives (default 15)")
    demo.add_argument("--noise", type=float, default=0.005, help="relative noise (0.005)")
    demo.add_argument("--seed", type=int, default=0, help="random seed (0)")
    demo.add_argument("--quiet", action="store_true", help="no progress output")
    demo.set_defaults(func=_cmd_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ctrl-uncertain`` console script.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"ctrl-uncertain: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
