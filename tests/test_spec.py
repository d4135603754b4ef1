import dataclasses
import math
import warnings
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
    suggest_modes,
)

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


# ----------------------------------------------------------------------------- suggest_modes
def _match_truth(modes, truth):
    """Map each true resonance to the suggested mode whose band holds every plant's ωn."""
    found = {}
    for name in RESONANCES:
        wn = truth.parameters(name)
        hits = [m for m in modes if m.band[0] < wn.min() and wn.max() < m.band[1]]
        assert len(hits) == 1, (name, wn.min(), wn.max(), modes_table(modes))
        found[name] = hits[0]
    return found


@pytest.mark.parametrize(("noise", "seed"), [(0.005, 0), (0.005, 1), (0.02, 0), (0.02, 2)])
def test_suggest_dual_stage(noise, seed):
    batch, truth = cu.datasets.dual_stage_hdd(n_plants=15, noise=noise, seed=seed)
    modes = suggest_modes(batch)
    assert [m.name for m in modes] == ["rigid", "mode1", "mode2", "mode3", "mode4"]
    check_modes(modes, batch)  # valid, no overlap
    rigid = modes[0]
    assert rigid.kind == "rigid" and rigid.channels == (("y", "vcm"),)
    coil = truth.parameters("coil")
    assert rigid.band[0] == batch.omega[0]
    assert 0.25 * coil.min() < rigid.band[1] < 0.35 * coil.min()
    found = _match_truth(modes, truth)
    assert found["coil"].channels == (("y", "vcm"),)
    for name in ("torsion1", "torsion2", "sway"):
        assert found[name].channels == (("y", "vcm"), ("y", "pzt")), name
    # bands are not needlessly wide: each within ±12 % of the batch's ωn range
    for name, m in found.items():
        wn = truth.parameters(name)
        assert m.band[0] > 0.88 * wn.min() and m.band[1] < 1.12 * wn.max(), name
    names = [m.name for m in modes[1:]]
    assert names == [found[n].name for n in RESONANCES]  # sorted by frequency


def test_suggest_options(hdd):
    batch, truth = hdd
    coil_min = truth.parameters("coil").min()
    # PZT alone: no rigid-body mode; torsion2 (a 2-3 dB wiggle on the PZT, under 1 dB in the
    # batch average) is found only as a second channel of a mode seen on the VCM
    pzt = suggest_modes(batch, channels=[("y", "pzt")])
    assert [m.kind for m in pzt] == ["resonant"] * 2
    found = {n: m for n, m in zip(("torsion1", "sway"), pzt, strict=True)}
    for name, m in found.items():
        wn = truth.parameters(name)
        assert m.band[0] < wn.min() and wn.max() < m.band[1] and m.channels == (("y", "pzt"),)
    top2 = suggest_modes(batch, max_modes=2)
    assert [m.name for m in top2] == ["rigid", "mode1", "mode2"]
    # most prominent: sway (33 dB on the PZT average) and torsion1 (20 dB), not coil (17 dB)
    assert top2[1].band[0] < truth.parameters("torsion1").min() < top2[1].band[1]
    assert top2[2].band[0] < truth.parameters("sway").min() < top2[2].band[1]
    # a high threshold keeps only the strongest peak (sway, 20-33 dB); channels by index work
    # the same; the rigid band then stops where the -40 dB/decade line bends by 1 dB (below
    # the coil's antiresonance), not at 0.3x the first resonance found
    strong = suggest_modes(batch, prominence=15.0, channels=[(0, 0), (0, 1)])
    assert strong == suggest_modes(batch, prominence=15.0)
    assert [m.name for m in strong] == ["rigid", "mode1"]
    assert strong[1].band[0] < truth.parameters("sway").min() < strong[1].band[1]
    assert 0.4 * coil_min < strong[0].band[1] < 0.75 * coil_min
    only_rigid = suggest_modes(batch, prominence=60.0)
    assert [m.name for m in only_rigid] == ["rigid"] and only_rigid[0].band == strong[0].band


def test_suggest_rigid_without_room():
    # rigid body plus a resonance at 3.2x the lowest frequency: no room for a rigid band
    omega = TWO_PI * np.linspace(100.0, 20e3, 4000)
    s = 1j * omega
    wr = TWO_PI * 320.0 * (1.0 + np.linspace(-0.01, 0.01, 5))[:, None]
    g = 1e9 / s**2 + 1e8 / (s**2 + 0.04 * wr * s + wr**2)
    batch = cu.FRFBatch(omega, g[:, None, None, :])
    with pytest.warns(UserWarning, match="no room below the first resonance"):
        modes = suggest_modes(batch)
    assert [m.kind for m in modes] == ["resonant"]
    assert modes[0].band[0] < wr.min() and wr.max() < modes[0].band[1]


def test_suggest_no_mode_in_noise():
    rng = np.random.default_rng(3)
    omega = TWO_PI * np.linspace(100.0, 20e3, 4000)
    shape = (15, 1, 2, omega.size)
    e = (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2)
    for level in (0.02, 0.1):
        flat = cu.FRFBatch(omega, 3.0 * (1.0 + level * e))
        assert suggest_modes(flat) == []
        rigid_only = cu.FRFBatch(omega, 1e9 / (1j * omega) ** 2 * (1.0 + level * e))
        modes = suggest_modes(rigid_only)
        assert [(m.name, m.kind) for m in modes] == [("rigid", "rigid")]
        assert modes[0].channels == (("y0", "u0"), ("y0", "u1"))
        assert modes[0].band == (omega[0], omega[-1])  # no resonance: the whole range


def _chain(n_plants=5, seed=0, free=False, noise=0.005):
    """x3 per force on masses 1 and 3 of a 3-mass chain, non-proportional damping."""
    rng = np.random.default_rng(seed)
    omega = np.geomspace(0.5 if free else 1.0, 1000.0, 3000)
    m = np.array([1.0, 0.5, 0.2])
    c = np.array([0.0 if free else 4.0, 0.6, 0.3])

    def chain_matrix(v):
        return np.array([[v[0] + v[1], -v[1], 0], [-v[1], v[1] + v[2], -v[2]], [0, -v[2], v[2]]])

    frf, wn = [], []
    for _ in range(n_plants):
        k = np.array([0.0 if free else 1e4, 2e4, 1.5e4]) * (1 + 0.02 * rng.standard_normal(3))
        M, K, C = np.diag(m), chain_matrix(k), chain_matrix(c)
        # damping is not proportional: M^-1 C and M^-1 K do not commute
        MC, MK = np.linalg.solve(M, C), np.linalg.solve(M, K)
        assert np.abs(MC @ MK - MK @ MC).max() > 1e-2 * np.abs(MC @ MK).max()
        G = np.linalg.inv(K - omega[:, None, None] ** 2 * M + 1j * omega[:, None, None] * C)
        h = G[:, 2, [0, 2]].T[None]  # (1 output, 2 inputs, L)
        e = (rng.standard_normal(h.shape) + 1j * rng.standard_normal(h.shape)) / np.sqrt(2)
        frf.append(h * (1.0 + noise * e))
        A = np.block([[np.zeros((3, 3)), np.eye(3)], [-MK, -MC]])
        lam = np.linalg.eigvals(A)
        wn.append(np.sort(np.abs(lam[(lam.imag > 0) & (np.abs(lam) > 1.0)])))
    batch = cu.FRFBatch(omega, np.stack(frf), inputs=("f1", "f3"), outputs=("x3",))
    return batch, np.array(wn)


@pytest.mark.parametrize("free", [False, True])
def test_suggest_mass_spring_chain(free):
    batch, wn = _chain(free=free)
    modes = suggest_modes(batch)
    check_modes(modes, batch)
    both = (("x3", "f1"), ("x3", "f3"))
    if free:  # rigid-body mode on both channels, then the 2 flexible modes
        assert (modes[0].name, modes[0].kind, modes[0].channels) == ("rigid", "rigid", both)
        # the -40 dB/decade line bends by 1 dB at ~0.15x the first flexible mode: band ends there
        assert modes[0].band[0] == batch.omega[0]
        assert 0.1 * wn[:, 0].min() < modes[0].band[1] < 0.3 * wn[:, 0].min()
        modes = modes[1:]
    assert [m.kind for m in modes] == ["resonant"] * wn.shape[1] == ["resonant"] * (2 + (not free))
    for k, m in enumerate(modes):
        assert m.band[0] < wn[:, k].min() and wn[:, k].max() < m.band[1], (k, m.band, wn[:, k])
        assert m.channels == both


def _two_modes(f2, zeta2, spread, second_channel=None):
    omega = TWO_PI * np.linspace(500.0, 2000.0, 3000)
    s = 1j * omega
    shift = 1.0 + np.linspace(-spread, spread, 7)[:, None]

    def mode(f, zeta):
        w = TWO_PI * f * shift
        return 1e6 / (s**2 + 2 * zeta * w * s + w**2)

    g = mode(1000.0, zeta2) + mode(f2, zeta2)
    if second_channel is not None:
        g = np.stack([mode(1000.0, 0.01) + mode(f2, 0.01), mode(f2, second_channel)], axis=1)
    return cu.FRFBatch(omega, g.reshape(7, 1, -1, omega.size))


def test_suggest_warns_when_spread_blurs_two_modes():
    # two modes 6 % apart, ζ 0.5 %, ±3 % batch spread: one average peak, two per plant
    with pytest.warns(UserWarning, match="most plants show two or more peaks near"):
        modes = suggest_modes(_two_modes(1060.0, 0.005, 0.03), min_separation=0.01)
    assert len(modes) == 1
    # 12 % apart with ±4 %: resolved, no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        modes = suggest_modes(_two_modes(1120.0, 0.01, 0.04), min_separation=0.01)
    assert len(modes) == 2 and modes[0].band[1] <= modes[1].band[0]
    assert modes[0].band[0] < TWO_PI * 960 and TWO_PI * 1040 < modes[0].band[1]
    assert modes[1].band[0] < TWO_PI * 1120 * 0.96 and TWO_PI * 1120 * 1.04 < modes[1].band[1]


def test_suggest_splits_overlapping_bands_between_plant_peaks():
    # a broad mode on the second channel widens the fused mode's band over the first mode's
    # band on the shared channel: the bands are split between the two groups of plant peaks
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        modes = suggest_modes(_two_modes(1100.0, 0.01, 0.02, second_channel=0.08))
    check_modes(modes, _two_modes(1100.0, 0.01, 0.02, second_channel=0.08))
    assert [len(m.channels) for m in modes] == [1, 2]
    assert modes[0].band[1] == modes[1].band[0]
    assert modes[0].band[0] < TWO_PI * 980 and TWO_PI * 1020 < modes[0].band[1]
    assert modes[1].band[0] < TWO_PI * 1100 * 0.98 and TWO_PI * 1100 * 1.02 < modes[1].band[1]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(max_modes=0), "max_modes: must be >= 1"),
        (dict(max_modes=2.5), "max_modes: expected an integer"),
        (dict(prominence=0.0), "prominence: out of range"),
        (dict(prominence=math.nan), "prominence: out of range"),
        (dict(prominence="3"), "prominence: expected a number"),
        (dict(min_separation=1.0), "min_separation: out of range"),
        (dict(min_separation=-0.1), "min_separation: out of range"),
        (dict(rigid_fraction=0.0), "rigid_fraction: out of range"),
        (dict(rigid_fraction=True), "rigid_fraction: expected a number"),
        (dict(channels="y"), "channels: expected a list of"),
        (dict(channels=[("y", "vcm", 1)]), r"channels\[0\]: expected \(output, input\)"),
        (dict(channels=[("y", "piezo")]), r"channels\[0\]: input: unknown name 'piezo'"),
        (dict(channels=[("y", "vcm"), (0, 0)]), "channels: need distinct channels"),
        (dict(channels=[]), "channels: need distinct channels"),
    ],
)
def test_suggest_rejects(hdd, kwargs, match):
    with pytest.raises(ValueError, match=match):
        suggest_modes(hdd[0], **kwargs)


def test_suggest_rejects_batch():
    with pytest.raises(ValueError, match="batch: expected an FRFBatch"):
        suggest_modes(np.ones((1, 1, 1, 100)))
    short = cu.FRFBatch(np.arange(1.0, 11.0), np.ones((1, 1, 10)))
    with pytest.raises(ValueError, match="batch: need at least 16 frequencies, got 10"):
        suggest_modes(short)
