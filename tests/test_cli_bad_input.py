"""The command line on bad input: exit status 2, one line naming the problem, no traceback.

Every case of issue 16 that fails before any compute is run as its own process: a
driver imports the package once and forks one child per case, which runs the CLI's
``main`` as ``python -m ctrl_uncertain.app.cli`` would (an exception escaping it is
printed as a traceback and exits 1, as the interpreter does), so the whole table
takes seconds. A few cases also run through ``python -m ctrl_uncertain.app.cli``
itself. Nothing may be written where the user looks, and the user's files stay as
they were.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

import ctrl_uncertain as cu

ROOT = Path(cu.__file__).resolve().parents[1]
MODES = str(cu.datasets.DUAL_STAGE_MODES_FILE)

DRIVER = textwrap.dedent(
    """
    import json, os, sys, traceback
    import ctrl_uncertain, ctrl_uncertain.app.pipeline, ctrl_uncertain.report  # warm
    from ctrl_uncertain.app import cli
    results = []
    for case in json.loads(sys.stdin.read()):
        err = os.path.join(case["cwd"], ".stderr")
        out = os.path.join(case["cwd"], ".stdout")
        pid = os.fork()
        if pid == 0:  # the child is one run of the command line
            os.chdir(case["cwd"])
            os.environ.update(case.get("env", {}))
            os.dup2(os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), 2)
            os.dup2(os.open(out, os.O_WRONLY | os.O_CREAT | os.O_TRUNC), 1)
            try:
                code = cli.main(case["argv"])
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else 1
            except BaseException:
                traceback.print_exc()
                code = 1
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(code)
        _, status = os.waitpid(pid, 0)
        with open(err, encoding="utf-8") as fe, open(out, encoding="utf-8") as fo:
            results.append([os.waitstatus_to_exitcode(status), fe.read(), fo.read()])
        os.unlink(err)
        os.unlink(out)
    print(json.dumps(results))
    """
)


def _env():
    env = {k: v for k, v in os.environ.items() if not k.startswith("CTRL_UNCERTAIN_TEST")}
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    env.update(MPLBACKEND="Agg", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    env["DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT"] = "1s"  # an unreachable scheduler
    return env


def _config(folder: Path, name: str, body: str) -> str:
    path = folder / name
    path.write_text(textwrap.dedent(body), encoding="utf-8")
    return str(path)


def _synthetic(folder: Path, name: str, extra: str = "", out: str = "out") -> str:
    return _config(
        folder,
        name,
        f"""
        [data]
        synthetic = {{ n_plants = 4, n_freq = 400 }}
        [modes]
        file = "{MODES}"
        [output]
        folder = "{out}"
        {extra}
        """,
    )


def _files(folder: Path, name: str, data: str, tail: str = "") -> str:
    body = f'[data]\nfiles = ["{data}"]\n[modes]\nfile = "{MODES}"\n[output]\nfolder = "out"\n'
    return _config(folder, name, body + tail)


def _samples(folder: Path) -> str:
    return _config(
        folder,
        "big.toml",
        f"""
        [data]
        synthetic = {{ n_plants = 3, n_freq = 400 }}
        [modes]
        file = "{MODES}"
        [output]
        samples = 1000000000
        """,
    )


def _npz(path: Path, batch, **override):
    fields = {
        "omega": batch.omega,
        "omega_unit": np.array("rad/s"),
        "frf": batch.frf,
        "inputs": np.array(batch.inputs),
        "outputs": np.array(batch.outputs),
        "plants": np.array(batch.plants),
    }
    fields.update(override)
    np.savez(path, **{k: v for k, v in fields.items() if v is not None})


def _mat(path: Path, batch, **override):
    import scipy.io

    fields = {"omega": batch.omega, "omega_unit": "rad/s", "frf": batch.frf}
    for key in ("inputs", "outputs", "plants"):
        cell = np.empty(len(getattr(batch, key)), dtype=object)
        cell[:] = list(getattr(batch, key))
        fields[key] = cell
    fields.update(override)
    scipy.io.savemat(path, fields)


def _bomb(path: Path):
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        with archive.open("frf.npy", "w") as member:
            header = {"descr": "<c16", "fortran_order": False, "shape": (10**11,)}
            np.lib.format.write_array_header_1_0(member, header)


def _v73(path: Path):
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 ."
    header = header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02" + b"IM"
    path.write_bytes(header.ljust(512, b"\x00") + b"\x89HDF\r\n\x1a\n" + b"\x00" * 100)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A user's folder: their notes, data files (good and bad) and configs."""
    home = tmp_path_factory.mktemp("home")
    (home / "notes.txt").write_text("my notes", encoding="utf-8")
    (home / "results").mkdir()
    (home / "results" / "thesis.tex").write_text("years of work", encoding="utf-8")
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=3, n_freq=400, seed=2)
    d = home / "data"
    d.mkdir()
    batch.save(d / "good.npz")
    batch.save(d / "good.uff")
    batch[0].save(d / "one.npz")
    _npz(d / "unitless.npz", batch, omega_unit=None)
    _npz(d / "complex.npz", batch, omega=batch.omega + 1j)
    _npz(d / "omega2d.npz", batch, omega=np.stack([batch.omega, batch.omega]))
    names = cu.FRFBatch(batch.omega, batch.frf, ["v/cm", "pzt"], ["y"])
    names.save(d / "slash.npz")
    dotted = cu.FRFBatch(batch.omega, batch.frf, ["vcm", "p.zt"], ["y"])
    dotted.save(d / "dot.npz")
    _mat(d / "transposed.mat", batch, frf=np.transpose(batch.frf))
    _mat(d / "emptytag.mat", batch, format=np.empty((0,), dtype=object))
    _v73(d / "v73.mat")
    good_mat = d / "good.mat"
    batch.save(good_mat)
    (d / "truncated.mat").write_bytes(good_mat.read_bytes()[:600])
    np.save(d / "array.npy", np.zeros(3))
    (d / "array.npy").rename(d / "array.npz")
    (d / "random.npz").write_bytes(np.random.default_rng(0).bytes(4000))
    _bomb(d / "bomb.npz")
    uff = (d / "good.uff").read_bytes()
    (d / "cut.uff").write_bytes(uff[: int(0.7 * len(uff))])
    (d / "twice.uff").write_bytes(uff + uff)
    batch.save(d / "good.csv")
    lines = (d / "good.csv").read_text(encoding="utf-8").splitlines()
    lines[7] = lines[7].rsplit(",", 3)[0]
    (d / "ragged.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    rng = np.random.default_rng(1)
    noise = rng.standard_normal(batch.frf.shape) + 1j * rng.standard_normal(batch.frf.shape)
    cu.FRFBatch(batch.omega, noise, batch.inputs, batch.outputs).save(d / "noise.npz")
    _, truth = cu.datasets.dual_stage_hdd(n_plants=3, n_freq=100)
    uss = cu.UncertainStateSpace.from_models([p.statespace() for p in truth.plants])
    uss.save(d / "u.json")
    doc = json.loads((d / "u.json").read_text(encoding="utf-8"))
    (d / "names.json").write_text(json.dumps({**doc, "names": "abc"}), encoding="utf-8")
    (d / "entries.json").write_text(json.dumps({**doc, "entries": 5}), encoding="utf-8")
    deep = '{"format": "ctrl_uncertain.UncertainStateSpace", "basis": ' + "[" * 50_000
    (d / "deep.json").write_text(deep + "]" * 50_000 + "}", encoding="utf-8")
    (home / "binary.toml").write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe\x00")
    return home


def _cases(home: Path) -> list[tuple[str, list[str], str]]:
    """(id, argv, a pattern the one error line must contain)."""
    d = home / "data"
    c = home / "cfg"
    c.mkdir(exist_ok=True)
    ok = _synthetic(c, "ok.toml")
    files = lambda name, data, **kw: _files(c, name, str(d / data), **kw)  # noqa: E731
    return [
        # item 1: never replace what the package did not write
        ("out-dot", ["run", ok, "--out", "."], "working folder"),
        ("out-empty", ["run", ok, "--out", ""], "--out: expected a folder name"),
        ("out-root", ["run", ok, "--out", "/"], "over the root"),
        ("out-file", ["run", ok, "--out", str(home / "notes.txt")], "exists and is not a folder"),
        ("out-foreign", ["run", ok, "--out", str(home / "results")], "thesis.tex"),
        ("cfg-dot", ["run", _synthetic(c, "dot.toml", out=".")], "cfg'.*refusing to replace"),
        ("cfg-empty", ["run", _synthetic(c, "e.toml", out="")], "output.folder is empty"),
        ("demo-dot", ["demo", "--out", "."], "working folder"),
        # item 9: values that used to run to a wrong result
        ("delay", ["run", _synthetic(c, "d.toml", "[identification]\ndelay = -1e-5")], ">= 0"),
        (
            "lowpass-inf",
            ["run", _synthetic(c, "w.toml", "[reduction]\nweight_lowpass_hz = inf")],
            "weight_lowpass_hz must be a finite",
        ),
        # item 13: config types, binary config, unreachable Dask scheduler
        (
            "compute-3",
            [
                "run",
                _config(
                    c,
                    "c.toml",
                    f'compute = 3\n[data]\nsynthetic = {{}}\n[modes]\nfile = "{MODES}"\n',
                ),
            ],
            r"\[compute\] must be a table, got 3",
        ),
        (
            "noise-high",
            [
                "run",
                _config(
                    c,
                    "n.toml",
                    f'[data]\nsynthetic = {{noise = "high"}}\n[modes]\nfile = "{MODES}"\n',
                ),
            ],
            "data.synthetic.noise must be",
        ),
        (
            "seed-neg",
            [
                "run",
                _config(
                    c, "s.toml", f'[data]\nsynthetic = {{seed = -1}}\n[modes]\nfile = "{MODES}"\n'
                ),
            ],
            "data.synthetic.seed must be >= 0",
        ),
        ("binary-config", ["run", str(home / "binary.toml")], "binary.toml' is not a UTF-8"),
        (
            "dask-unreachable",
            [
                "run",
                _synthetic(
                    c, "k.toml", '[compute]\nmode = "dask"\nscheduler = "tcp://127.0.0.1:9"'
                ),
            ],
            "cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'.*scheduler = 'local'",
        ),
        # item 14: names that broke a late stage
        ("name-slash", ["run", files("sl.toml", "slash.npz")], "input name 'v/cm' contains '/'"),
        ("name-dot", ["run", files("do.toml", "dot.npz")], "input name 'p.zt' contains '.'"),
        # item 15: known before the first fit
        (
            "order-1000",
            ["run", _synthetic(c, "o.toml", '[reduction]\nroute = "truncation"\norder = 1000')],
            "reduction.order = 1000 exceeds the 16 states",
        ),
        (
            "one-plant-all",
            ["run", files("one.toml", "one.npz", tail='[uncertainty]\nn_params = "all"\n')],
            "1 plant; the uncertain model needs at least two plants",
        ),
        # item 19: resources, refused with the estimate
        (
            "samples-1e9",
            ["run", _samples(c)],
            r"output.samples = 1000000000: needs about .* TB of memory",
        ),
        ("npz-bomb", ["suggest-modes", str(d / "bomb.npz")], "needs about 1.6 TB"),
        (
            "sample-huge-plot",
            ["sample", str(d / "u.json"), "--n", str(10**12), "--plot", str(home / "s.png")],
            "needs about .* PB of memory",
        ),
        # items 5-8, 12, 20: files
        ("mat-transposed", ["suggest-modes", str(d / "transposed.mat")], "transposed"),
        ("mat-emptytag", ["suggest-modes", str(d / "emptytag.mat")], "format tag ''"),
        ("mat-v73", ["suggest-modes", str(d / "v73.mat")], r"v7.3 \(HDF5\).*save with -v7"),
        ("mat-truncated", ["suggest-modes", str(d / "truncated.mat")], "corrupt or unreadable"),
        ("npz-is-npy", ["suggest-modes", str(d / "array.npz")], "single NumPy array"),
        ("npz-random", ["suggest-modes", str(d / "random.npz")], "is not an npz archive"),
        ("uff-cut", ["suggest-modes", str(d / "cut.uff")], "incomplete.*4 of 6 records"),
        ("uff-twice", ["suggest-modes", str(d / "twice.uff")], "records 1 and 7 are both"),
        ("csv-ragged", ["suggest-modes", str(d / "ragged.csv")], r"row 7 \(line 8\) has"),
        ("omega-complex", ["suggest-modes", str(d / "complex.npz")], "omega is complex"),
        ("omega-2d", ["suggest-modes", str(d / "omega2d.npz")], "omega has shape"),
        (
            "unit-unknown",
            ["suggest-modes", str(d / "unitless.npz")],
            "does not store the unit.*--frequency-unit",
        ),
        ("unit-config", ["run", files("u.toml", "unitless.npz")], "data.files.0.*frequency_unit"),
        ("missing-file", ["suggest-modes", str(d / "absent.npz")], "no such file"),
        # item 16: API messages through the command line
        ("noise", ["suggest-modes", str(d / "noise.npz")], "no resonances found"),
        (
            "modes-out-missing-folder",
            ["suggest-modes", str(d / "good.npz"), "--out", str(home / "no" / "m.toml")],
            "--out: folder .* does not exist",
        ),
        (
            "plot-missing-folder",
            ["sample", str(d / "u.json"), "--plot", str(home / "no" / "s.png")],
            "--plot: folder .* does not exist",
        ),
        (
            "plot-bad-suffix",
            ["sample", str(d / "u.json"), "--plot", str(home / "s.xyz")],
            "cannot tell the image format",
        ),
        ("sample-n0", ["sample", str(d / "u.json"), "--n", "0"], "--n: expected a positive"),
        # items 10, 18: tampered uncertain.json
        ("json-names", ["sample", str(d / "names.json")], "names = 'abc' is not a list"),
        ("json-entries", ["sample", str(d / "entries.json")], "entries = '5' is not a list"),
        ("json-deep", ["sample", str(d / "deep.json")], "deep.json"),
    ]


def _run_table(home: Path, cases) -> list:
    payload = json.dumps([{"argv": argv, "cwd": str(home)} for _, argv, _ in cases])
    proc = subprocess.run(
        [sys.executable, "-c", DRIVER],
        input=payload,
        capture_output=True,
        text=True,
        env=_env(),
        cwd=home,  # not the source tree: the package comes from PYTHONPATH
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.splitlines()[-1])


def _tree(folder: Path) -> dict:
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and "cfg" not in p.parts
    }


def test_bad_input_table(world):
    import re

    cases = _cases(world)
    before = _tree(world)
    results = _run_table(world, cases)
    failures = []
    for (name, _, pattern), (rc, err, out) in zip(cases, results, strict=True):
        lines = [line for line in err.splitlines() if line.strip()]
        ok = (
            rc == 2
            and len(lines) == 1
            and lines[0].startswith("ctrl-uncertain: error: ")
            and "Traceback" not in err
            and re.search(pattern, lines[0])
            and not out.strip()  # nothing printed before the error
        )
        if not ok:
            failures.append(f"{name}: rc={rc} stdout={out[:200]!r} stderr={err[-800:]!r}")
    assert not failures, "\n".join(failures)
    # nothing written where the user looks, nothing of theirs touched
    assert _tree(world) == before
    assert sorted(p.name for p in world.iterdir()) == [
        "binary.toml",
        "cfg",
        "data",
        "notes.txt",
        "results",
    ]
    assert sorted(p.name for p in (world / "cfg").iterdir() if p.suffix != ".toml") == []


@pytest.mark.parametrize(
    ("argv", "pattern"),
    [
        (["run", "{ok}", "--out", "."], "working folder"),
        (["run", "{home}/binary.toml"], "is not a UTF-8 text file"),
        (["suggest-modes", "{home}/data/random.npz"], "is not an npz archive"),
        (["sample", "{home}/data/names.json"], "is not a list of strings"),
    ],
)
def test_real_command_line(world, argv, pattern):
    """The same through ``python -m ctrl_uncertain.app.cli`` itself."""
    ok = _synthetic(world / "cfg", "ok.toml")
    argv = [a.format(ok=ok, home=world) for a in argv]
    proc = subprocess.run(
        [sys.executable, "-m", "ctrl_uncertain.app.cli", *argv],
        capture_output=True,
        text=True,
        env=_env(),
        cwd=world,
        timeout=120,
    )
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and pattern in proc.stderr, proc.stderr


def test_sample_streams_and_stops_quietly_when_the_reader_goes(world):
    """``sample --n 10**12 | head``: bounded memory, no BrokenPipe traceback (item 19)."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "ctrl_uncertain.app.cli",
            "sample",
            str(world / "data" / "u.json"),
            "--n",
            str(10**12),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=_env(),
        cwd=world,
    )
    head = [proc.stdout.readline() for _ in range(5)]
    proc.stdout.close()  # the reader goes away, like head
    _, err = proc.communicate(timeout=120)
    k = cu.UncertainStateSpace.load(world / "data" / "u.json").n_params
    assert head[0].startswith(b"%d parameters" % k) and head[1].startswith(b"# delta1")
    assert len(head[2].split()) == k
    assert proc.returncode == 141 and b"Traceback" not in err, err


def test_sample_output_equals_sample_delta(world, capsys, monkeypatch):
    """Streaming in chunks prints the draws of sample_delta(n, seed)."""
    from ctrl_uncertain.app import cli

    monkeypatch.setattr(cli, "_PRINT_CHUNK", 7)
    assert cli.main(["sample", str(world / "data" / "u.json"), "--n", "30", "--seed", "4"]) == 0
    rows = [r for r in capsys.readouterr().out.splitlines()[2:]]
    uss = cu.UncertainStateSpace.load(world / "data" / "u.json")
    np.testing.assert_allclose(np.loadtxt(rows), uss.sample_delta(30, seed=4), atol=5e-7)


def test_full_disk_is_refused_before_compute(world, capsys, monkeypatch):
    """The free space is checked before the work, with the estimate (item 15)."""
    from collections import namedtuple

    from ctrl_uncertain.app import cli

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**9, 10**9 - 1000, 1000))
    monkeypatch.setattr(
        "ctrl_uncertain.app.pipeline.run_pipeline", lambda *a, **k: pytest.fail("computed")
    )
    ok = _synthetic(world / "cfg", "ok.toml")
    assert cli.main(["run", ok, "--out", str(world / "fresh"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "needs about 10.1 MB of disk space" in err and "only 1 kB free" in err
    assert not (world / "fresh").exists()


def test_read_only_output_location_is_refused_before_compute(world, tmp_path):
    prefix = []
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("root without setpriv: permissions are not enforced")
        prefix = [shutil.which("setpriv"), "--bounding-set=-dac_override,-dac_read_search"]
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    ok = _synthetic(world / "cfg", "ok.toml")
    try:
        proc = subprocess.run(
            [
                *prefix,
                sys.executable,
                "-m",
                "ctrl_uncertain.app.cli",
                "run",
                ok,
                "--out",
                str(ro / "out"),
            ],
            capture_output=True,
            text=True,
            env=_env(),
            cwd=tmp_path,
            timeout=120,
        )
    finally:
        ro.chmod(0o755)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert f"cannot write in '{ro}' (Permission denied)" in proc.stderr, proc.stderr
