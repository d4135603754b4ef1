"""Command line: ``ctrl-uncertain demo | run | suggest-modes | sample``.

Nothing in the package imports this module.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["main", "build_parser"]

_EPILOG = """examples:
  ctrl-uncertain demo --out demo_out          the whole method on the bundled 15-drive batch
  ctrl-uncertain run my_config.toml           the same on your files (see examples/*.toml)
  ctrl-uncertain suggest-modes batch.npz --out modes.toml
  ctrl-uncertain sample demo_out/uncertain.json --n 100 --plot samples.png
"""


def _say(args, text: str) -> None:
    if not args.quiet:
        print(text, file=sys.stderr)


def _run_config(config, args) -> int:
    from ..report import write_outputs
    from .pipeline import run_pipeline

    start = time.perf_counter()
    result = run_pipeline(config, progress=not args.quiet)
    folder = write_outputs(result, config.output["folder"])
    _say(
        args,
        f"done in {time.perf_counter() - start:.1f} s: {result.batch.n_plants} plants, "
        f"{result.models[0].nstates} states, {result.uncertain.n_params} uncertain parameters\n"
        f"wrote {folder}/report.html (open it in a browser), model.json, uncertain.json, "
        "lft.mat, figures/",
    )
    return 0


def _cmd_run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from .config import load_config

    config = load_config(args.config)
    if args.out:
        config = replace(config, output={**config.output, "folder": str(Path(args.out).resolve())})
    return _run_config(config, args)


def _cmd_demo(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ..data.datasets import DEMO_CONFIG_FILE
    from .config import load_config

    config = load_config(DEMO_CONFIG_FILE)
    config = replace(config, output={**config.output, "folder": str(Path(args.out).resolve())})
    _say(args, f"demo: {DEMO_CONFIG_FILE.name} on the synthetic dual-stage HDD batch")
    return _run_config(config, args)


def _cmd_suggest(args: argparse.Namespace) -> int:
    from ..data.frf import FRFBatch
    from ..modal.spec import modes_table, save_modes
    from ..modal.suggest import suggest_modes

    batch = FRFBatch.load(args.file)
    modes = suggest_modes(batch)
    print(modes_table(modes))
    if args.out:
        save_modes(modes, args.out, unit="Hz")
        _say(args, f"wrote {args.out}: edit it, then set [modes] file = ... in your config")
    return 0


def _cmd_sample(args: argparse.Namespace) -> int:
    import numpy as np

    from ..uncertainty import UncertainStateSpace

    uss = UncertainStateSpace.load(args.file)
    deltas = uss.sample_delta(args.n, seed=args.seed)
    print(f"{uss.n_params} parameters {list(uss.names)}; {args.n} samples (seed {args.seed})")
    np.savetxt(sys.stdout, deltas, fmt="%+.6f", header=" ".join(uss.names))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        fig = uss.bode_plot(n=args.n, seed=args.seed)
        fig.savefig(args.plot, dpi=110)
        _say(args, f"wrote {args.plot}")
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
    raw = argparse.RawDescriptionHelpFormatter

    demo = sub.add_parser(
        "demo",
        help="run the whole method on the bundled synthetic dual-stage HDD batch",
        description="Run examples/dual_stage_hdd.toml on the bundled synthetic batch of 15 "
        "drives and write the report, models and figures.",
        epilog="example:\n  ctrl-uncertain demo --out demo_out",
        formatter_class=raw,
    )
    demo.add_argument("--out", default="ctrl_uncertain_demo", help="output folder")
    demo.set_defaults(func=_cmd_demo)

    run = sub.add_parser(
        "run",
        help="run the method on the files a config names",
        description="Run every stage on the data a TOML config names and write model.json, "
        "uncertain.json, lft.mat, figures/ and report.html into its output folder. "
        "See ctrl_uncertain.app.config for the keys.",
        epilog="example:\n  ctrl-uncertain run my_config.toml --out results",
        formatter_class=raw,
    )
    run.add_argument("config", help="TOML run configuration")
    run.add_argument("--out", help="output folder (overrides [output] folder)")
    run.set_defaults(func=_cmd_run)

    suggest = sub.add_parser(
        "suggest-modes",
        help="propose a mode table from the peaks of a batch",
        description="Print a first-draft mode table (bands from the batch-averaged peaks) "
        "and optionally write it as TOML for editing.",
        epilog="example:\n  ctrl-uncertain suggest-modes batch.npz --out modes.toml",
        formatter_class=raw,
    )
    suggest.add_argument("file", help="FRF batch file (.npz, .mat, .csv, .uff)")
    suggest.add_argument("--out", help="write the table to this TOML file")
    suggest.set_defaults(func=_cmd_suggest)

    sample = sub.add_parser(
        "sample",
        help="draw random members of a saved uncertain model",
        description="Print uniform random δ in the unit box and optionally plot the Bode "
        "magnitudes of the sampled plants.",
        epilog="example:\n  ctrl-uncertain sample out/uncertain.json --n 100 --plot s.png",
        formatter_class=raw,
    )
    sample.add_argument("file", help="uncertain.json written by run or demo")
    sample.add_argument("--n", type=int, default=100, help="number of samples (100)")
    sample.add_argument("--seed", type=int, default=0, help="random seed (0)")
    sample.add_argument("--plot", help="write a Bode plot of the samples to this PNG")
    sample.set_defaults(func=_cmd_sample)

    for p in (demo, run, suggest, sample):
        p.add_argument("--quiet", action="store_true", help="no progress output")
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
        Exit status: 0 on success, 2 on invalid input (with one clear message).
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
