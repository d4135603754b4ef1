import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.modal.spec import (
    ModeSpec,
    check_modes,
    load_modes,
    modes_table,
    save_modes,
)
from ctrl_uncertain.modal.suggest import suggest_modes

TWO_PI = 2.0 * np.pi
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "dual_stage_hdd_modes.toml"
RESONANCES = ("coil", "torsion1", "torsion2", "sway")


def hz(lo, hi):
    return (TWO_PI * lo, TWO_PI * hi)


@pytest.fixture(scope="module")
def hdd():
    return cu.datasets.dual_stage_hdd(n_plants=15, noise=0.005, seed=0)


# ----------------------------------------------------------------------------- ModeSpec
def test_modespec_fields_and_band_hz():
    m = ModeSpec("sway", hz(14e3, 15.7e3), [["y", "vcm"], ("y", 1)])
    assert m.channels == (("y", "vcm"), ("y", 1))
    assert m.kind == "resonant"
    assert isinstance(m.band[0], float)
    np.testing.assert_allclose(m.band_hz, (14e3, 15.7e3), rtol=1e-14)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.name = "other"
    rigid = ModeSpec("rigid", (0, 1e4), [(0, np.int64(0))], kind="rigid")
    assert rigid.band == (0.0, 1e4) and rigid.channels == ((0, 0),)
    assert hash(rigid) == hash(ModeSpec("rigid", (0.0, 1e4), [(0, 0)], "rigid"))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(name=""), "mode name: expected a non-empty string"),
        (dict(name="  "), "mode name"),
        (dict(name=3), "mode name"),
        (dict(band=(2.0, 1.0)), r"mode 'sway': band must satisfy 0 <= lo < hi"),
        (dict(band=(5.0, 5.0)), "mode 'sway': band must satisfy"),
        (dict(band=(-1.0, 1.0)), "mode 'sway': band must satisfy"),
        (dict(band=(1.0, math.inf)), "mode 'sway': band must satisfy"),
        (dict(band=(math.nan, 1.0)), "mode 'sway': band must satisfy"),
        (dict(band=(0.0, 1.0)), "mode 'sway': band starts at 0, allowed only for a rigid"),
        (dict(band=(1.0, 2.0, 3.0)), "mode 'sway': band must be a pair of numbers"),
        (dict(band="ab"), "mode 'sway': band must be a pair"),
        (dict(band=(True, 2.0)), "mode 'sway': band must be a pair"),
        (dict(band=("1", 2.0)), "mode 'sway': band must be a pair"),
        (dict(band=5.0), "mode 'sway': band must be a pair"),
        (dict(channels=[]), "mode 'sway': channels must be a non-empty list"),
        (dict(channels="y"), "mode 'sway': channels must be a non-empty list"),
        (dict(channels=[("y",)]), r"mode 'sway': channels\[0\] must be \(output, input\)"),
        (dict(channels=[("y", "vcm"), ("y", 1.5)]), r"channels\[1\] must be"),
        (dict(channels=[("y", True)]), r"channels\[0\] must be"),
        (dict(channels=["yv"]), r"channels\[0\] must be"),
        (dict(channels=[("y", "vcm"), ["y", "vcm"]]), "mode 'sway': channels repeated"),
        (dict(kind="flexible"), "mode 'sway': kind must be one of"),
        (dict(kind=None), "mode 'sway': kind must be one of"),
    ],
)
def test_modespec_rejects(kwargs, match):
    args = dict(name="sway", band=(1.0, 2.0), channels=[("y", "vcm")], kind="resonant")
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ModeSpec(**args)


def test_resolve(hdd):
    batch, _ = hdd
    m = ModeSpec("m", hz(5e3, 6e3), [("y", "pzt"), (0, 0), (-1, -1)])
    # (-1, -1) is the last output/last input = (0, 1): same as ("y", "pzt")
    with pytest.raises(ValueError, match="mode 'm': channels .* repeat a channel"):
        m.resolve(batch)
    m = ModeSpec("m", hz(5e3, 6e3), [("y", "pzt"), (0, 0)])
    assert m.resolve(batch) == ((0, 1), (0, 0))
    with pytest.raises(ValueError, match="mode 'x': channel \\('y', 'piezo'\\).*unknown name"):
        ModeSpec("x", hz(5e3, 6e3), [("y", "piezo")]).resolve(batch)
    with pytest.raises(ValueError, match="mode 'x': channel \\(0, 2\\).*out of range"):
        ModeSpec("x", hz(5e3, 6e3), [(0, 2)]).resolve(batch)
    with pytest.raises(ValueError, match="batch: expected an FRFBatch"):
        m.resolve(batch.frf)


# ----------------------------------------------------------------------------- check_modes
def test_check_modes_accepts_and_clips(hdd):
    batch, _ = hdd
    modes = [
        ModeSpec("rigid", (0.0, TWO_PI * 1500), [("y", "vcm")], "rigid"),
        ModeSpec("a", hz(5e3, 6e3), [("y", "vcm"), ("y", "pzt")]),
        ModeSpec("b", hz(6e3, 7e3), [("y", "vcm")]),  # touches a: allowed
        ModeSpec("c", hz(6.5e3, 8e3), [("y", "pzt")]),  # overlaps b, other channel: allowed
        ModeSpec("top", hz(19.5e3, 30e3), [(0, 1)]),  # partly above the data: clipped
    ]
    out = check_modes(modes, batch)
    assert [m.name for m, _ in out] == ["rigid", "a", "b", "c", "top"]
    assert [ch for _, ch in out] == [((0, 0),), ((0, 0), (0, 1)), ((0, 0),), ((0, 1),), ((0, 1),)]
    assert out[0][0].band == (batch.omega[0], TWO_PI * 1500)
    assert out[4][0].band == (TWO_PI * 19.5e3, batch.omega[-1])
    assert out[1][0] is modes[1]  # inside the data: returned unchanged


@pytest.mark.parametrize(
    ("modes", "match"),
    [
        ([ModeSpec("a", hz(5e3, 6e3), [("y", "piezo")])], "mode 'a': channel .* unknown name"),
        ([ModeSpec("a", hz(21e3, 30e3), [("y", "vcm")])], "mode 'a': band .* outside the data"),
        ([ModeSpec("a", hz(10, 90), [("y", "vcm")])], "mode 'a': band .* outside the data"),
        ([ModeSpec("a", hz(5e3, 5.02e3), [("y", "vcm")])], "mode 'a': band holds 4 measured"),
        (
            [ModeSpec("a", hz(5e3, 6e3), [(0, 0)]), ModeSpec("b", hz(5.9e3, 7e3), [("y", "vcm")])],
            "modes 'a' and 'b': bands overlap on y/vcm",
        ),
        (
            [
                ModeSpec("a", hz(5e3, 6e3), [("y", "pzt"), ("y", "vcm")]),
                ModeSpec("b", hz(5.5e3, 5.8e3), [("y", "pzt")]),
            ],
            "modes 'a' and 'b': bands overlap on y/pzt",
        ),
        (
            [ModeSpec("a", hz(5e3, 6e3), [(0, 0)]), ModeSpec("a", hz(7e3, 8e3), [(0, 1)])],
            "mode 'a': name used 2 times",
        ),
        (
            [
                ModeSpec("r1", (0.0, 1e4), [(0, 0)], "rigid"),
                ModeSpec("r2", (1e3, 5e3), [(0, 1), (0, 0)], "rigid"),
            ],
            "modes 'r1' and 'r2': two rigid modes on y/vcm",
        ),
        ([], "modes: the list is empty"),
        ([("a", (1.0, 2.0), [(0, 0)])], r"modes\[0\]: expected a ModeSpec"),
        (ModeSpec("a", hz(5e3, 6e3), [(0, 0)]), "modes: expected a list of ModeSpec"),
    ],
)
def test_check_modes_rejects(hdd, modes, match):
    with pytest.raises(ValueError, match=match):
        check_modes(modes, hdd[0])


def test_check_modes_min_points_and_all_problems(hdd):
    batch, _ = hdd
    step_hz = batch.freq_hz[1] - batch.freq_hz[0]  # linear grid, ~5 Hz
    lo = batch.freq_hz[1000]
    narrow = ModeSpec("n", hz(lo - 0.1, lo + 7.9 * step_hz), [(0, 0)])  # 8 points
    assert check_modes([narrow], batch)[0][0] is narrow
    with pytest.raises(ValueError, match="mode 'n': band holds 8 .* min_points=9"):
        check_modes([narrow], batch, min_points=9)
    with pytest.raises(ValueError, match="min_points: must be >= 1"):
        check_modes([narrow], batch, min_points=0)
    with pytest.raises(ValueError, match="batch: expected an FRFBatch"):
        check_modes([narrow], None)
    bad = [
        ModeSpec("a", hz(5e3, 6e3), [("y", "vcm")]),
        ModeSpec("b", hz(5.5e3, 6.5e3), [("y", "vcm")]),
        ModeSpec("c", hz(5e3, 6e3), [("z", "vcm")]),
    ]
    with pytest.raises(ValueError, match="2 problem.*mode 'c'.*modes 'a' and 'b'"):
        check_modes(bad, batch)


# ----------------------------------------------------------------------------- files
def test_example_file_holds_every_plant():
    modes = load_modes(EXAMPLE)
    assert [m.name for m in modes] == ["rigid", *RESONANCES]
    assert modes[0].kind == "rigid" and modes[0].channels == (("y", "vcm"),)
    np.testing.assert_allclose(modes[0].band_hz, (100.0, 1500.0))
    by_name = {m.name: m for m in modes}
    assert by_name["coil"].channels == (("y", "vcm"),)
    for name in ("torsion1", "torsion2", "sway"):
        assert by_name[name].channels == (("y", "vcm"), ("y", "pzt"))
    for seed in range(5):
        batch, truth = cu.datasets.dual_stage_hdd(n_plants=15, seed=seed)
        check_modes(modes, batch)  # no overlap, every band in range
        for name in RESONANCES:
            wn = truth.parameters(name)
            lo, hi = by_name[name].band
            assert lo < wn.min() and wn.max() < hi, (seed, name, wn.min(), wn.max())
            # margin: at least 1.5 % beyond the extreme plants on both sides
            assert wn.min() / lo > 1.015 and hi / wn.max() > 1.015, (seed, name)


def test_save_load_round_trip(tmp_path):
    modes = [
        ModeSpec("rigid", (0.0, 9000.0), [("y", "vcm")], "rigid"),
        ModeSpec('a "quoted" mode\\', (12345.678901234567, 23456.5), [(0, 1), ("y", "pzt")]),
        ModeSpec("ω-mode", (1e5, 1.2e5), [("out 1", "in#2")]),
    ]
    for unit in ("Hz", "rad/s", "hz"):
        path = tmp_path / f"modes_{unit.replace('/', '_')}.toml"
        assert save_modes(modes, path, unit=unit) == path
        back = load_modes(path)
        assert [(m.name, m.channels, m.kind) for m in back] == [
            (m.name, m.channels, m.kind) for m in modes
        ]
        np.testing.assert_allclose([m.band for m in back], [m.band for m in modes], rtol=1e-15)
    text = (tmp_path / "modes_Hz.toml").read_text()
    assert 'unit = "Hz"' in text and text.count("[[mode]]") == 3
    # overwrite in place, no temporary file left behind
    save_modes(modes[:1], tmp_path / "modes_Hz.toml")
    assert len(load_modes(tmp_path / "modes_Hz.toml")) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "modes_Hz.toml",
        "modes_hz.toml",
        "modes_rad_s.toml",
    ]


def test_save_suggested_then_edit(hdd, tmp_path):
    batch, _ = hdd
    modes = suggest_modes(batch)
    path = save_modes(modes, tmp_path / "draft.toml")
    edited = path.read_text().replace('name = "mode2"', 'name = "torsion1"')
    path.write_text(edited)
    back = load_modes(path)
    assert [m.name for m in back][:3] == ["rigid", "mode1", "torsion1"]
    np.testing.assert_allclose([m.band for m in back], [m.band for m in modes], rtol=1e-15)


def test_save_rejects(tmp_path):
    m = ModeSpec("a", (1.0, 2.0), [(0, 0)])
    with pytest.raises(ValueError, match="unit: must be 'Hz' or 'rad/s'"):
        save_modes([m], tmp_path / "x.toml", unit="kHz")
    with pytest.raises(ValueError, match="modes: the list is empty"):
        save_modes([], tmp_path / "x.toml")
    with pytest.raises(ValueError, match=r"modes\[1\]: expected a ModeSpec"):
        save_modes([m, "b"], tmp_path / "x.toml")
    with pytest.raises(ValueError, match=r"missing_dir.x\.toml: cannot write the mode file"):
        save_modes([m], tmp_path / "missing_dir" / "x.toml")
    (tmp_path / "adir").mkdir()
    with pytest.raises(ValueError, match=r"adir: cannot write the mode file"):
        save_modes([m], tmp_path / "adir")  # a directory: os.replace fails, temp file removed
    (tmp_path / "adir").rmdir()
    assert list(tmp_path.iterdir()) == []


GOOD_MODE = '[[mode]]\nname = "a"\nband = [1, 2]\nchannels = [["y", "u"]]\n'


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('unit = "Hz"\n[[mode]\nname = "a"', "invalid TOML"),
        ('unit = "kHz"\n' + GOOD_MODE, "key 'unit' must be 'Hz' or 'rad/s', got 'kHz'"),
        ("unit = 2\n" + GOOD_MODE, "key 'unit' must be"),
        ('units = "Hz"\n' + GOOD_MODE, r"unknown top-level key\(s\) \['units'\]"),
        ('unit = "Hz"\n', r"no \[\[mode\]\] tables"),
        ('mode = "a"\n', r"no \[\[mode\]\] tables"),
        ('mode = ["a"]\n', r"mode\[0\]: expected a table"),
        (
            GOOD_MODE + 'chanels = [["y", "u"]]\n',
            r"mode\[0\] \('a'\): unknown key\(s\) \['chanels'\]",
        ),
        (
            '[[mode]]\nname = "a"\nchannels = [["y", "u"]]\n',
            r"mode\[0\] \('a'\): missing key 'band'",
        ),
        ('[[mode]]\nband = [1, 2]\nchannels = [["y", "u"]]\n', r"mode\[0\]: missing key 'name'"),
        ('[[mode]]\nname = "a"\nband = [1, 2]\n', "missing key 'channels'"),
        (GOOD_MODE.replace("[1, 2]", '"1-2"'), "key 'band' must be \\[lo, hi\\] numbers"),
        (GOOD_MODE.replace("[1, 2]", "[1, 2, 3]"), "key 'band' must be"),
        (GOOD_MODE.replace("[1, 2]", "[true, 2]"), "key 'band' must be"),
        (GOOD_MODE.replace("[1, 2]", "[2, 1]"), r"mode\[0\] \('a'\): mode 'a': band must satisfy"),
        (GOOD_MODE.replace('"a"', "7"), r"mode\[0\]: key 'name' must be a string"),
        (GOOD_MODE + "kind = 1\n", r"key 'kind' must be a string"),
        (GOOD_MODE + 'kind = "flex"\n', r"\('a'\): mode 'a': kind must be one of"),
        (GOOD_MODE.replace('[["y", "u"]]', '"y/u"'), "key 'channels' must be a list"),
        (GOOD_MODE.replace('[["y", "u"]]', '[["y", 1.5]]'), r"channels\[0\] must be"),
        (GOOD_MODE.replace('[["y", "u"]]', "[]"), "channels must be a non-empty list"),
        (GOOD_MODE + GOOD_MODE.replace('"a"', '""'), r"mode\[1\]: mode name: expected"),
    ],
)
def test_load_rejects(tmp_path, text, match):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError, match=match) as info:
        load_modes(path)
    assert str(path) in str(info.value)


def test_load_missing_file_and_units(tmp_path):
    with pytest.raises(ValueError, match=r"nope\.toml: no such mode file"):
        load_modes(tmp_path / "nope.toml")
    (tmp_path / "r.toml").write_text(GOOD_MODE)  # default unit rad/s
    assert load_modes(tmp_path / "r.toml")[0].band == (1.0, 2.0)
    (tmp_path / "h.toml").write_text('unit = "Hz"\n' + GOOD_MODE)
    assert load_modes(str(tmp_path / "h.toml"))[0].band == (TWO_PI, 2 * TWO_PI)


def test_modes_table():
    modes = [
        ModeSpec("rigid", (0.0, TWO_PI * 1500), [("y", "vcm")], "rigid"),
        ModeSpec("torsion1", hz(5700, 6500), [("y", "vcm"), ("y", "pzt")]),
    ]
    lines = modes_table(modes).splitlines()
    assert len(lines) == 3
    assert lines[0].split() == ["name", "kind", "band", "[Hz]", "channels"]
    assert lines[1].split() == ["rigid", "rigid", "0.00", "-", "1500.00", "y/vcm"]
    assert lines[2].split() == [
        "torsion1",
        "resonant",
        "5700.00",
        "-",
        "6500.00",
        "y/vcm,",
        "y/pzt",
    ]
    # fixed width: every column starts at the same place on every line
    for col in ("kind", "band", "channels"):
        start = lines[0].index(col)
        assert all(line[start - 2 : start] == "  " and line[start] != " " for line in lines)
    assert modes_table([]).split() == ["name", "kind", "band", "[Hz]", "channels"]
    with pytest.raises(ValueError, match=r"modes\[0\]: expected a ModeSpec"):
        modes_table(["x"])


def test_alias_field_round_trip_and_checks(tmp_path):
    m = ModeSpec("stiff", hz(5e3, 8e3), [("y", "pzt")], alias=1)
    assert m.alias == 1 and "alias 1" in modes_table([m])
    back = load_modes(save_modes([m], tmp_path / "m.toml"))
    assert back == [m]
    with pytest.raises(ValueError, match="alias"):
        ModeSpec("x", hz(5e3, 8e3), [("y", "pzt")], alias=-1)
    with pytest.raises(ValueError, match="alias"):
        ModeSpec("x", hz(0, 8e3), [("y", "pzt")], kind="rigid", alias=1)
    batch, _ = cu.datasets.dual_stage_hdd(n_plants=1)
    with pytest.raises(ValueError, match="needs sampled data"):
        check_modes([m], batch)
    sampled, _ = cu.datasets.dual_stage_hdd(n_plants=1, sampled=True)
    assert check_modes([m], sampled)[0][0].alias == 1
