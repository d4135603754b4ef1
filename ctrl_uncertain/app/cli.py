"""Command line: ``ctrl-uncertain demo | run | suggest-modes | sample``.

Nothing in the package imports this module.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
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


#: Disk space of the outputs, checked before a run: figures and report about 2 MB,
#: model.json about 5 kB per plant (measured on the demo), taken with a margin of 5
_OUTPUT_BYTES = 10e6
_OUTPUT_BYTES_PER_PLANT = 25e3


def _check_output(config) -> Path:
    """The output folder may be written and the disk can hold the outputs (before compute)."""
    from .._resources import check_free_space
    from ..report import check_output_folder

    folder = check_output_folder(config.output["folder"])
    synthetic = config.data.get("synthetic") or {}
    need = _OUTPUT_BYTES + _OUTPUT_BYTES_PER_PLANT * synthetic.get("n_plants", 15)
    check_free_space(folder.parent, need, f"output folder {str(folder)!r}")
    return folder


def _run_config(config, args, banner: str | None = None) -> int:
    from ..report import write_outputs
    from .pipeline import run_pipeline

    _check_output(config)
    if banner:
        _say(args, banner)
    start = time.perf_counter()
    result = run_pipeline(config, progress=not args.quiet)
    folder = write_outputs(result, config.output["folder"], progress=not args.quiet)
    _say(
        args,
        f"done in {time.perf_counter() - start:.1f} s: {result.batch.n_plants} plants, "
        f"{result.models[0].nstates} states, {result.uncertain.n_params} uncertain parameters\n"
        f"wrote {folder}/report.html (open it in a browser), model.json, uncertain.json, "
        "lft.mat, figures/",
    )
    return 0


def _out_folder(value: str) -> str:
    if not value.strip():
        raise ValueError(f"--out: expected a folder name, got {value!r}")
    return str(Path(value).expanduser().absolute())


def _cmd_run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from .config import load_config

    config = load_config(args.config)
    if args.out is not None:
        config = replace(config, output={**config.output, "folder": _out_folder(args.out)})
    return _run_config(config, args)


def _cmd_demo(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ..data.datasets import DEMO_CONFIG_FILE
    from .config import load_config

    config = load_config(DEMO_CONFIG_FILE)
    config = replace(config, output={**config.output, "folder": _out_folder(args.out)})
    banner = f"demo: {DEMO_CONFIG_FILE.name} on the synthetic dual-stage HDD batch"
    return _run_config(config, args, banner)


def _cmd_suggest(args: argparse.Namespace) -> int:
    from ..data.frf import FRFBatch
    from ..modal.spec import modes_table, save_modes
    from ..modal.suggest import suggest_modes

    if args.out is not None:
        _check_new_file(args.out, "--out")
    batch = FRFBatch.load(args.file, frequency_unit=args.frequency_unit, require_unit=True)
    modes = suggest_modes(batch)
    print(modes_table(modes))
    if args.out:
        save_modes(modes, args.out, unit="Hz")
        _say(args, f"wrote {args.out}: edit it, then set [modes] file = ... in your config")
    return 0


def _check_new_file(path: str, option: str, suffixes=None) -> None:
    """A file may be written at ``path`` (checked before any work or output)."""
    target = Path(path)
    if not path.strip():
        raise ValueError(f"{option}: expected a file name, got {path!r}")
    if target.is_dir():
        raise ValueError(f"{option}: {path!r} is a folder, not a file name")
    if not target.parent.is_dir():
        raise ValueError(f"{option}: folder {str(target.parent)!r} does not exist")
    if suffixes is not None and target.suffix.lower().lstrip(".") not in suffixes:
        raise ValueError(
            f"{option}: cannot tell the image format of {path!r}; use one of "
            f"{', '.join('.' + s for s in sorted(suffixes))}"
        )


#: rows of δ printed per chunk: ``sample --n`` streams, so any n runs in bounded memory
_PRINT_CHUNK = 10_000


def _cmd_sample(args: argparse.Namespace) -> int:
    import numpy as np

    from ..uncertainty import UncertainStateSpace

    if args.n < 1:
        raise ValueError(f"--n: expected a positive number of samples, got {args.n}")
    if args.seed < 0:
        raise ValueError(f"--seed: expected a non-negative integer, got {args.seed}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        from matplotlib.figure import Figure

        _check_new_file(args.plot, "--plot", set(Figure().canvas.get_supported_filetypes()))
    uss = UncertainStateSpace.load(args.file)
    if args.plot:  # drawn and written first: a refused or failed plot prints nothing
        from ..atomic import atomic_path

        fig = uss.bode_plot(n=args.n, seed=args.seed)
        suffix = Path(args.plot).suffix
        with atomic_path(args.plot, suffix=suffix) as tmp:
            fig.savefig(tmp, dpi=110, format=suffix.lstrip(".").lower())
    rng = np.random.default_rng(args.seed)
    print(f"{uss.n_params} parameters {list(uss.names)}; {args.n} samples (seed {args.seed})")
    print("# " + " ".join(uss.names))
    # the same draws as uss.sample_delta(n, seed): one generator, consumed in order
    for start in range(0, args.n, _PRINT_CHUNK):
        rows = uss.sample_delta(min(_PRINT_CHUNK, args.n - start), seed=rng)
        np.savetxt(sys.stdout, rows, fmt="%+.6f")
    if args.plot:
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
    suggest.add_argument(
        "--frequency-unit",
        choices=("Hz", "rad/s"),
        help="unit of the file's frequencies (needed for files that do not store it)",
    )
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


class _Terminated(BaseException):
    """SIGTERM, raised like KeyboardInterrupt so that every cleanup handler runs."""


def _on_sigterm(signum, frame):
    raise _Terminated


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError):
        where = f" {exc.filename!r}" if exc.filename else ""
        return f"cannot access{where}: {exc.strerror or exc}"
    if isinstance(exc, MemoryError):
        return "out of memory; ask for fewer samples, plants or frequencies"
    return " ".join(str(exc).split()) or type(exc).__name__


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``ctrl-uncertain`` console script.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 on success, 2 on invalid input (with one clear message, never
        a traceback), 130 on Ctrl-C and 143 on SIGTERM (after cleaning up: a run
        that is stopped leaves the previous outputs and no temporary files).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return args.func(args)
    except (ValueError, OSError, MemoryError) as exc:
        if isinstance(exc, BrokenPipeError):
            return _broken_pipe()
        print(f"ctrl-uncertain: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ctrl-uncertain: interrupted", file=sys.stderr)
        return 130
    except _Terminated:
        print("ctrl-uncertain: terminated", file=sys.stderr)
        return 143
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _broken_pipe() -> int:
    """The reader of stdout went away (``... | head``): stop quietly."""
    with contextlib.suppress(OSError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    return 141


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
