"""Tests of ctrl_uncertain.modal.suggest: a first mode list proposed from the data."""

import math
import warnings

import numpy as np
import pytest

import ctrl_uncertain as cu
from ctrl_uncertain.modal.spec import check_modes, modes_table
from ctrl_uncertain.modal.suggest import suggest_modes

TWO_PI = 2.0 * np.pi
RESONANCES = ("coil", "torsion1", "torsion2", "sway")


@pytest.fixture(scope="module")
def hdd():
    return cu.datasets.dual_stage_hdd(n_plants=15, noise=0.005, seed=0)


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


def test_sampled_suggestion_names_aliases_and_does_not_fuse_them():
    """Issue 14: on sampled data a resonance that is the image of a mode above the
    Nyquist frequency is suggested as that alias (it moves the other way with the batch's
    temperature shift), is not fused with an unrelated mode of the other actuator, and
    the suggested table fits."""
    import warnings

    batch, truth, table = cu.datasets.hard_dual_stage_hdd(n_plants=15, seed=1, sampled=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        modes = cu.suggest_modes(batch)
    aliases = [m for m in modes if m.alias]
    assert aliases and all(m.alias == 1 and len(m.channels) == 1 for m in aliases)
    true = truth.plants[0].mode("vcm_above")
    apparent = 2 * np.pi / batch.measurement.sample_time - true.wn
    assert any(m.band[0] < apparent < m.band[1] and m.channels == (("y", "vcm"),)
               for m in aliases)  # fmt: skip
    # a fused mode is one the two actuators share (not a VCM resonance and a PZT one
    # that move differently over the batch)
    shared = [m.name for m in truth.plants[0].modes if np.all(m.residues != 0)]
    for m in modes:
        if len(m.channels) == 2:
            inside = [
                n for n in shared
                if m.band[0] < truth.parameters(n, "wn").min()
                and truth.parameters(n, "wn").max() < m.band[1]
            ]  # fmt: skip
            assert inside, (m, shared)
    sub = cu.FRFBatch(batch.omega, batch.frf[:1], batch.inputs, batch.outputs,
                      batch.plants[:1], measurement=batch.measurement)  # fmt: skip
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = cu.fit_modal(sub, modes, progress=False)
    fitted = [fit.models[0].mode(m.name).wn for m in aliases]
    assert any(abs(w / true.wn - 1) < 1e-3 for w in fitted)
