"""Bad input at the public API gets a ValueError naming the argument (issue 16).

Each case used to return a silently wrong result or escape as a raw TypeError,
RecursionError, LinAlgError, MemoryError or an internal message.
"""

from __future__ import annotations

import json

import control
import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.app.config import parse_config

MODES = cu.load_modes(cu.datasets.DUAL_STAGE_MODES_FILE)


@pytest.fixture(scope="module")
def uss():
    _, truth = cu.datasets.dual_stage_hdd(n_plants=4, n_freq=100)
    models = [p.statespace(listed_only=True) for p in truth.plants]
    models = [control.ss(m.A, m.B, m.C, m.D, inputs=["vcm", "pzt"], outputs=["y"]) for m in models]
    return cu.UncertainStateSpace.from_models(models), models


# ---------------------------------------------------------------------------- item 10
def test_from_models_refuses_disagreeing_labels(uss):
    _, models = uss
    other = control.ss(*(getattr(models[1], k) for k in "ABCD"), inputs=["pzt", "vcm"])
    with pytest.raises(ValueError, match=r"models\[1\]: inputs \['pzt', 'vcm'\].*differ"):
        cu.UncertainStateSpace.from_models([models[0], other, *models[2:]])


@pytest.mark.parametrize(
    ("key", "value", "match"),
    [
        ("names", "abc", "names = 'abc' is not a list of strings"),
        ("states", 10.7, "states = 10.7 is not a non-negative integer"),
        ("states", True, "states = True is not a non-negative integer"),
        ("version", 1.0, "unsupported .* version 1.0"),
        ("entries", 5, "entries = '5' is not a list of strings"),
        ("input_labels", "vp", "input_labels = 'vp' is not a list of strings"),
    ],
)
def test_tampered_json_is_refused(uss, tmp_path, key, value, match):
    u, _ = uss
    u.save(tmp_path / "u.json")
    doc = json.loads((tmp_path / "u.json").read_text(encoding="utf-8"))
    doc[key] = value
    (tmp_path / "t.json").write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(ValueError, match=match):
        cu.UncertainStateSpace.load(tmp_path / "t.json")


def test_deeply_nested_json_is_refused(tmp_path):
    """Deep nesting gave a RecursionError (item 18)."""
    text = '{"format": "ctrl_uncertain.UncertainStateSpace", "basis": ' + "[" * 100_000
    (tmp_path / "deep.json").write_text(text + "]" * 100_000 + "}", encoding="utf-8")
    with pytest.raises(ValueError, match="deep.json"):
        cu.UncertainStateSpace.load(tmp_path / "deep.json")


# ---------------------------------------------------------------------------- item 16
def test_uncertain_model_api_messages(uss):
    u, models = uss
    k = u.n_params
    with pytest.raises(ValueError, match=rf"delta: no rows; .* shape \(N, {k}\)"):
        u.frequency_response(np.array([1e3, 2e3]), delta=np.zeros((0, k)))
    with pytest.raises(ValueError, match="tol: must be a non-negative finite number, got 'a'"):
        u.contains(models[0], tol="a")
    with pytest.raises(ValueError, match=rf"delta: expected {k} values .* got None"):
        u(None)


def test_fit_modal_messages(monkeypatch):
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=2, n_freq=400)
    with pytest.raises(ValueError, match="modes: expected a list of ModeSpec"):
        cu.fit_modal(batch, None, progress=False)
    frf = np.array(batch.frf)
    frf[1, 0, 1] = 0.0
    dead = cu.FRFBatch(batch.omega, frf, batch.inputs, batch.outputs, batch.plants)
    # checked before any fit (LinAlgError inside plant 1's nominal fit before)
    monkeypatch.setattr("ctrl_uncertain.modal.fit.map_plants", lambda *a, **k: pytest.fail())
    with pytest.raises(ValueError, match=r"channel y/pzt has no signal \(all zero\).*drive1"):
        cu.fit_modal(dead, MODES, progress=False)


@pytest.mark.parametrize("seed", range(5))
def test_suggest_modes_on_pure_noise(seed):
    """Pure noise: 'no resonances found', not an internal invalid-band error."""
    rng = np.random.default_rng(seed)
    omega = 2 * np.pi * np.geomspace(100.0, 20e3, int(rng.integers(100, 3000)))
    shape = (int(rng.integers(2, 20)), 1, 2, omega.size)
    noise = rng.standard_normal(shape) + 1j * rng.standard_normal(shape)
    with pytest.raises(ValueError, match="no resonances found"):
        cu.suggest_modes(cu.FRFBatch(omega, noise))


@pytest.mark.parametrize("n_freq", [40, 200, 3000])
def test_suggest_modes_still_finds_real_modes_on_coarse_grids(n_freq):
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=3, n_freq=n_freq, noise=0.02)
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert cu.suggest_modes(batch)  # the whiteness test passes real data


# ---------------------------------------------------------------------------- item 19
def test_sampling_refuses_what_cannot_fit(uss, monkeypatch):
    u, _ = uss
    with pytest.raises(ValueError, match=r"sample: n = 1000000000000 samples: needs about .* PB"):
        u.sample(10**12)
    with pytest.raises(ValueError, match=r"frequency_response: 1000000000 samples x 1000 freq"):
        u.frequency_response(np.geomspace(1e2, 1e5, 1000), n=10**9)
    monkeypatch.setattr("ctrl_uncertain._resources.available_memory", lambda: 10**6)
    with pytest.raises(ValueError, match=r"needs about .* but only 1 MB is available"):
        u.sample(1000)
    assert len(u.sample(10)) == 10  # small requests still run


# ---------------------------------------------------------------------------- items 9, 13
def _config(**tables):
    table = {"data": {"synthetic": {}}, "modes": {"suggest": True}}
    for name, value in tables.items():
        table[name] = value if not isinstance(table.get(name), dict) else {**value}
    return table


@pytest.mark.parametrize(
    ("tables", "match"),
    [
        ({"identification": {"delay": -1e-5}}, "identification.delay must be .* >= 0"),
        ({"identification": {"delay": float("nan")}}, "identification.delay"),
        ({"reduction": {"weight_lowpass_hz": float("inf")}}, "weight_lowpass_hz must be a fin"),
        ({"compute": 3}, r"\[compute\] must be a table, got 3"),
        ({"data": {"synthetic": {"noise": "high"}}}, "data.synthetic.noise must be a"),
        ({"data": {"synthetic": {"seed": -1}}}, "data.synthetic.seed must be >= 0"),
        ({"data": {"synthetic": {"n_plants": 1}}}, "data.synthetic.n_plants must be >= 2"),
        ({"data": {"synthetic": {"n_freq": 2.5}}}, "data.synthetic.n_freq must be an integer"),
        ({"data": {"synthetic": {}, "frequency_unit": "kHz"}}, "frequency_unit must be 'Hz'"),
        ({"output": {"folder": ""}}, "output.folder is empty"),
        ({"uncertainty": {"auto_fraction": float("nan")}}, "auto_fraction"),
    ],
)
def test_config_values_are_checked(tmp_path, tables, match):
    with pytest.raises(ValueError, match=match):
        parse_config(_config(**tables), base=tmp_path)


def test_binary_config_names_the_file(tmp_path):
    from ctrl_uncertain.app.config import load_config

    path = tmp_path / "run.toml"
    path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe")
    with pytest.raises(ValueError, match=r"run.toml' is not a UTF-8 text file"):
        load_config(path)
    path.write_bytes(b"\xef\xbb\xbf[data]\nsynthetic = {}\n[modes]\nsuggest = true\n")
    assert load_config(path).modes["suggest"]  # a BOM is fine


# ---------------------------------------------------------------------------- item 21
def test_mode_file_follows_the_umask(tmp_path):
    """save_modes wrote through mkstemp: 0600 whatever the umask."""
    import os

    old = os.umask(0o022)
    try:
        cu.save_modes(MODES, tmp_path / "m.toml")
    finally:
        os.umask(old)
    assert (tmp_path / "m.toml").stat().st_mode & 0o777 == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["m.toml"]
    with pytest.raises(ValueError, match="does not exist"):
        cu.save_modes(MODES, tmp_path / "no" / "m.toml")
