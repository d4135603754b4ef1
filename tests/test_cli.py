import html.parser
import json
import os
import textwrap

import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.app.cli import main
from ctrl_uncertain.app.config import load_config, parse_config
from ctrl_uncertain.report import FIGURES

MODES = str(cu.datasets.DUAL_STAGE_MODES_FILE)


def _write_config(tmp_path, body: str):
    path = tmp_path / "run.toml"
    path.write_text(textwrap.dedent(body))
    return path


def _small(tmp_path, extra=""):
    return _write_config(
        tmp_path,
        f"""
        [data]
        synthetic = {{ n_plants = 5, noise = 0.005, seed = 1, n_freq = 2500 }}
        [modes]
        file = "{MODES}"
        [uncertainty]
        n_params = 2
        [output]
        folder = "out"
        samples = 20
        {extra}
        """,
    )


class _Parser(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.images = [], 0

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "img" and dict(attrs)["src"].startswith("data:image/png;base64,"):
            self.images += 1


@pytest.mark.slow
def test_demo_config_parses_and_runs(tmp_path):
    assert main(["demo", "--out", str(tmp_path / "demo"), "--quiet"]) == 0


def test_run_writes_every_file(tmp_path):
    config = _small(tmp_path)
    assert main(["run", str(config), "--quiet"]) == 0
    out = tmp_path / "out"
    for name in ("model.json", "uncertain.json", "lft.mat", "report.html"):
        assert (out / name).stat().st_size > 0
    for name in FIGURES:
        assert (out / "figures" / name).stat().st_size > 0, name
    parser = _Parser()
    parser.feed((out / "report.html").read_text())
    assert parser.images == len(FIGURES)  # self-contained
    assert {"table", "h2", "pre"} <= set(parser.tags)
    model = json.loads((out / "model.json").read_text())
    assert len(model["plants"]) == 5 and model["plants"][0]["modes"][1]["name"] == "coil"
    uss = cu.UncertainStateSpace.load(out / "uncertain.json")
    assert uss.n_params == 2 and uss.nominal.nstates == 10
    # no temp folders left beside the output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "run.toml"]
    # running again replaces the folder it wrote as a whole
    (out / "figures" / "fig01_frf.png").unlink()
    assert main(["run", str(config), "--quiet"]) == 0
    assert (out / "figures" / "fig01_frf.png").stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "run.toml"]
    # but not once the user put a file of their own in it: refused before any compute
    (out / "notes.txt").write_text("mine")
    assert main(["run", str(config), "--quiet"]) == 2
    assert (out / "notes.txt").read_text() == "mine"


def test_truncation_route(tmp_path):
    config = _small(
        tmp_path, extra="[reduction]\nroute = 'truncation'\norder = 10\npointwise = false\n"
    )
    assert main(["run", str(config), "--quiet"]) == 0
    uss = cu.UncertainStateSpace.load(tmp_path / "out" / "uncertain.json")
    assert uss.nominal.nstates == 10
    # the rigid-body double pole is kept exactly
    assert np.sum(np.abs(np.linalg.eigvals(uss.nominal.A)) < 1e-9) == 2


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        ("[reduction]\nordr = 3\n", "unknown key reduction.'ordr'.*did you mean 'order'"),
        ("[reductoin]\n", "unknown key 'reductoin'.*'reduction'"),
        ("[uncertainty]\nn_params = 9\n", "larger than possible"),
        ("[reduction]\nroute = 'magic'\n", "reduction.route"),
        ("[identification]\nfuse = 'yes'\n", "identification.fuse must be true/false"),
    ],
)
def test_bad_config_fails_before_work(tmp_path, extra, match, capsys):
    body = _small(tmp_path).read_text()
    body = body.replace("[uncertainty]\nn_params = 2\n", "") if "n_params" in extra else body
    path = tmp_path / "bad.toml"
    path.write_text(body + extra)
    assert main(["run", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1
    import re

    assert re.search(match, err), err
    assert not (tmp_path / "out").exists()


def test_missing_files_and_band_outside_data(tmp_path, capsys):
    path = _write_config(tmp_path, '[data]\nfiles = ["nope.npz"]\n[modes]\nsuggest = true\n')
    with pytest.raises(ValueError, match="data.files.*no such file"):
        load_config(path)
    with pytest.raises(ValueError, match="no such file"):
        load_config(tmp_path / "absent.toml")
    (tmp_path / "broken.toml").write_text("[data\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_config(tmp_path / "broken.toml")
    modes = tmp_path / "modes.toml"
    modes.write_text(
        'unit = "Hz"\n[[mode]]\nname = "far"\nband = [40000, 50000]\nchannels = [["y", "vcm"]]\n'
    )
    config = _write_config(
        tmp_path,
        f"""
        [data]
        synthetic = {{ n_plants = 3 }}
        [modes]
        file = "{modes}"
        [output]
        folder = "out2"
        """,
    )
    assert main(["run", str(config), "--quiet"]) == 2
    assert "far" in capsys.readouterr().err
    assert not (tmp_path / "out2").exists()


def test_parse_config_defaults(tmp_path):
    cfg = parse_config({"data": {"synthetic": {}}, "modes": {"suggest": True}}, base=tmp_path)
    assert cfg.reduction["route"] == "fusion" and cfg.uncertainty["n_params"] == 3
    with pytest.raises(ValueError, match="exactly one of 'files' or 'synthetic'"):
        parse_config({"data": {}, "modes": {"suggest": True}})


def test_suggest_and_sample_commands(tmp_path, capsys):
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=4, n_freq=2000)
    batch.save(tmp_path / "b.npz")
    assert main(["suggest-modes", str(tmp_path / "b.npz"), "--out", str(tmp_path / "m.toml")]) == 0
    assert "torsion" not in capsys.readouterr().out  # names are generic: mode1, ...
    assert len(cu.load_modes(tmp_path / "m.toml")) == 5
    config = _small(tmp_path)
    assert main(["run", str(config), "--quiet"]) == 0
    png = tmp_path / "s.png"
    uss_file = str(tmp_path / "out" / "uncertain.json")
    assert main(["sample", uss_file, "--n", "7", "--plot", str(png), "--quiet"]) == 0
    rows = [r for r in capsys.readouterr().out.splitlines() if not r.startswith(("#", "2 "))]
    assert len(rows) == 7 and png.stat().st_size > 0
    with pytest.raises(SystemExit):
        main(["sample", "--help"])


# ---------------------------------------------------------------------------- issue 16
HOSTILE = {
    "inputs": ["<img src=x onerror=alert(1)>", "pzt\"'&<b>"],
    "outputs": ["<svg onload=alert(2)>"],
    "plants": ["</title><script>alert(3)</script>", "p&amp;1", "<!--"],
}
USER_FILES = ["batch.npz", "modes.toml", "out", "run.toml"]
SAFE_TAGS = {"html", "head", "meta", "title", "style", "body", "h1", "h2", "p", "b", "sub"}
SAFE_TAGS |= {"table", "thead", "tbody", "tr", "th", "td", "img", "pre", "code"}
SAFE_TAGS |= {"nav", "ol", "li", "a"}  # the table of contents (issue 17)


class _Tags(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.attrs, self.text = set(), [], []

    def handle_starttag(self, tag, attrs):
        self.tags.add(tag)
        self.attrs += [(tag, name, value) for name, value in attrs]

    def handle_data(self, data):
        self.text.append(data)


@pytest.fixture(scope="module")
def hostile_run(tmp_path_factory):
    """One small run, in process, on a batch and mode table with hostile names."""
    from ctrl_uncertain.app import cli, pipeline

    folder = tmp_path_factory.mktemp("hostile")
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=3, n_freq=1500, seed=1)
    named = cu.FRFBatch(batch.omega, batch.frf, **HOSTILE)
    named.save(folder / "batch.npz")
    modes = []
    for m in cu.load_modes(MODES):
        rename = {"y": HOSTILE["outputs"][0], "vcm": HOSTILE["inputs"][0]}
        rename["pzt"] = HOSTILE["inputs"][1]
        channels = [[rename[o], rename[i]] for o, i in m.channels]
        modes.append(cu.ModeSpec(f"{m.name}<i onclick=alert(5)>", m.band, channels, m.kind))
    cu.save_modes(modes, folder / "modes.toml", unit="rad/s")
    config = _write_config(
        folder,
        """
        [data]
        files = ["batch.npz"]
        [modes]
        file = "modes.toml"
        [uncertainty]
        n_params = 1
        [output]
        folder = "out"
        samples = 10
        """,
    )
    results = []
    real = pipeline.run_pipeline

    def spy(*args, **kwargs):
        results.append(real(*args, **kwargs))
        return results[-1]

    mp = pytest.MonkeyPatch()
    mp.setattr(pipeline, "run_pipeline", spy)
    old = os.umask(0o027)
    try:
        assert cli.main(["run", str(config), "--quiet"]) == 0
    finally:
        os.umask(old)
        mp.undo()
    return folder, results[0]


def test_report_escapes_hostile_names(hostile_run):
    """Names never become markup in report.html (item 2, end to end)."""
    folder, _ = hostile_run
    parser = _Tags()
    parser.feed((folder / "out" / "report.html").read_text(encoding="utf-8"))
    assert parser.tags <= SAFE_TAGS, parser.tags - SAFE_TAGS
    allowed = ("alt", "src", "charset", "id", "href", "class")
    assert all(name in allowed for _, name, _ in parser.attrs), parser.attrs
    assert all(v.startswith("data:image/png;base64,") for t, n, v in parser.attrs if n == "src")
    # the table of contents links to the page's own sections only
    ids = {v for _, n, v in parser.attrs if n == "id"}
    assert all(v[1:] in ids for _, n, v in parser.attrs if n == "href")
    assert {v for _, n, v in parser.attrs if n == "class"} <= {"warn"}
    text = "".join(parser.text)
    for name in [*HOSTILE["inputs"], *HOSTILE["outputs"], HOSTILE["plants"][0]]:
        assert name in text  # shown as text
    assert "coil<i onclick=alert(5)>" in text


def test_outputs_follow_the_umask_and_list_themselves(hostile_run):
    """uncertain.json and lft.mat were 0600 (item 21); the manifest lists every file."""
    folder, _ = hostile_run
    out = folder / "out"
    modes = {p.relative_to(out).as_posix(): p.stat().st_mode & 0o777 for p in out.rglob("*")}
    modes["."] = out.stat().st_mode & 0o777
    assert {m for p, m in modes.items() if (out / p).is_dir()} == {0o750}
    assert {m for p, m in modes.items() if (out / p).is_file()} == {0o640}
    manifest = json.loads((out / "ctrl_uncertain_manifest.json").read_text(encoding="utf-8"))
    assert set(manifest["files"]) == set(modes) - {"."}
    assert sorted(p.name for p in folder.iterdir()) == USER_FILES


@pytest.mark.parametrize(("signum", "code"), [("SIGTERM", 143), ("SIGINT", 130)])
def test_signal_while_writing_keeps_the_old_outputs(
    hostile_run, monkeypatch, capsys, request, signum, code
):
    """SIGTERM is handled like SIGINT: cleaned up, the previous outputs stay (items 3-4)."""
    import signal

    from ctrl_uncertain import atomic
    from ctrl_uncertain.app import cli, pipeline

    folder, result = hostile_run
    before = (folder / "out" / "report.html").read_bytes()
    monkeypatch.setattr(pipeline, "run_pipeline", lambda *a, **k: result)
    # a process started in the background of a script ignores SIGINT (and Python then
    # installs no KeyboardInterrupt handler): give this test the interactive default
    old_int = signal.signal(signal.SIGINT, signal.default_int_handler)
    if old_int is not None:
        request.addfinalizer(lambda: signal.signal(signal.SIGINT, old_int))

    def interrupt(step):
        if step == "written":  # every file of the new run is in the staging folder
            os.kill(os.getpid(), getattr(signal, signum))

    monkeypatch.setattr(atomic, "fault_hook", interrupt)
    assert cli.main(["run", str(folder / "run.toml"), "--quiet"]) == code
    err = capsys.readouterr().err
    assert err.strip() in ("ctrl-uncertain: terminated", "ctrl-uncertain: interrupted")
    assert (folder / "out" / "report.html").read_bytes() == before
    assert sorted(p.name for p in folder.iterdir()) == USER_FILES
