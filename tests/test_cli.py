import html.parser
import json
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
