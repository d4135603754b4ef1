"""A hard synthetic family of dual-stage HDD batches, one random draw per seed.

:func:`~ctrl_uncertain.datasets.dual_stage_hdd` is the paper's example and easy: few
modes, none close to a listed one. Real drives are not like that (issue 14). Here each
seed draws a new drive design and a batch of it:

* per channel 10–20 modes across and above the measured range: a rigid body and four
  dominant VCM modes, two dominant PZT modes (one shared with the VCM, one at 0.8–0.9 of
  the Nyquist frequency of the sampled variant), a mode shared by both actuators that is
  weak on the PZT;
* unlisted neighbours 5–20 % from every dominant mode with 0.05–0.3 of its peak gain,
  weak modes scattered over the band (at least 5 % from a dominant one), strong modes
  just above the band (a VCM mode 6–18 % above the top, the stiff PZT mode that sets
  the PZT's low-frequency gain) and more up to 46 kHz (aliased into the band when
  sampled);
* damping 0.5–5 %, more than 80 dB of dynamic range (the rigid body alone spans 100 dB);
* over the batch the modes move as with temperature: arm modes ±4 %, suspension modes
  ±6 % (a common temperature factor per plant, three quarters of each group's shift, and
  a group-specific quarter; damping rising with frequency, ±20 %),
  modal constants ±5 %, plus small independent scatter; aliased images then move by up
  to ±25 %;
* relative complex noise ``F = G (1 + noise e)``, ``E|e|² = 1``.

The mode table returned with the batch (plain records with the fields of
:class:`~ctrl_uncertain.modal.spec.ModeSpec`) lists only the dominant modes, as a user reading
the plot would; its bands hold every plant's peak (from the batch extremes ± 3 ζ), split
where two listed modes of a channel would overlap, so they also hold unlisted
neighbours. For sampled data it also lists the two strong modes above the Nyquist
frequency whose images stand out in the band, as aliases (``ModeSpec.alias = 1``).
"""

from __future__ import annotations

import numpy as np

from .._validation import check_positive_int
from ..modal_sum import apparent_pole
from .frf import FRFBatch
from .measurement import Measurement
from .truth import BatchTruth, TrueMode, TruePlant

__all__ = ["hard_dual_stage_hdd"]

_TWO_PI = 2.0 * np.pi
_SPREAD = {"arm": 0.04, "suspension": 0.06}  # ± relative frequency shift over the batch
_DAMPING_SPREAD = 0.2  # damping scales 0.8-1.2 with the group factor
_GAIN_SPREAD = 0.05
_SCATTER = 0.1  # independent scatter, fraction of each spread

#: Dominant modes: name, frequency range (Hz; None: 0.8-0.9 Nyquist), damping range,
#: peak gain per channel relative to the channel's background (vcm, pzt; 0 = absent),
#: group, listed channels (continuous data), alias image when sampled (0: listed as an
#: ordinary mode; None: not listed when sampled).
_DOMINANT = (
    ("coil", (3.5e3, 5.5e3), (0.01, 0.04), ((3, 8), 0), "arm", ("vcm",), 0),
    ("torsion", (6.5e3, 9.0e3), (0.006, 0.03), ((3, 8), (0.1, 0.4)), "arm", ("vcm",), 0),
    ("sway", (12.0e3, 14.0e3), (0.008, 0.03), ((2, 5), (5, 15)), "suspension", ("vcm", "pzt"), 0),
    ("vcm_hi", (15.5e3, 18.0e3), (0.006, 0.03), ((3, 8), 0), "arm", ("vcm",), 0),
    ("pzt_hi", None, (0.006, 0.03), (0, (2, 5)), "suspension", ("pzt",), 0),
    ("vcm_above", (27.0e3, 29.5e3), (0.01, 0.03), ((12, 20), 0), "arm", (), 1),
    ("pzt_stiff", (42.0e3, 44.5e3), (0.005, 0.015), (0, None), "suspension", (), 1),
)


def _log_uniform(rng, lo, hi):
    return float(np.exp(rng.uniform(np.log(lo), np.log(hi))))


def _background(channel: int, f_hz: float, rigid: float, static: float) -> float:
    """Magnitude a mode must stand out of: the rigid-body line (VCM), the static gain (PZT)."""
    return rigid / (_TWO_PI * f_hz) ** 2 if channel == 0 else static


def _b0(rng, peak, f_hz, zeta, sign=None):
    """Modal constant of a mode with the given peak |b0| / (2 ζ ωn²) and a random sign."""
    sign = rng.choice((-1.0, 1.0)) if sign is None else sign
    return sign * peak * 2.0 * zeta * (_TWO_PI * f_hz) ** 2


def _draw_design(rng, nyquist_hz: float, f_top: float) -> list[dict]:
    """One drive design: every mode's nominal frequency, damping, residues and group."""
    rigid = 2.0e9 * rng.uniform(0.7, 1.4)
    static = rng.uniform(0.5, 2.0)  # PZT low-frequency gain, set by the stiff mode
    modes = [
        dict(name="rigid", f=0.0, zeta=0.0, res=(rigid, 0.0), group="arm", kind="rigid",
             listed=("vcm",), alias=0)
    ]  # fmt: skip
    for name, f_rng, z_rng, gains, group, listed, alias in _DOMINANT:
        f = rng.uniform(0.8, 0.9) * nyquist_hz if f_rng is None else rng.uniform(*f_rng)
        zeta = _log_uniform(rng, *z_rng)
        res = []
        for c, g in enumerate(gains):
            if g is None:  # the stiff PZT mode: its static gain b0/ωn² is the PZT background
                res.append(static * (_TWO_PI * f) ** 2)
            elif g == 0:
                res.append(0.0)
            else:
                peak = rng.uniform(*g) * _background(c, f, rigid, static)
                res.append(_b0(rng, peak, f, zeta))
        modes.append(dict(name=name, f=f, zeta=zeta, res=tuple(res), group=group,
                          kind="resonant", listed=listed, alias=alias))  # fmt: skip
    dominant = [m for m in modes[1:] if m["f"] < f_top]
    for m in dominant:  # unlisted neighbours 5-20 % away, 0.05-0.3 of the peak gain
        for k in range(int(rng.integers(1, 3))):
            f = m["f"] * (1.0 + rng.choice((-1.0, 1.0)) * rng.uniform(0.05, 0.2))
            zeta = _log_uniform(rng, 0.005, 0.05)
            rel = rng.uniform(0.05, 0.3)
            peaks = [abs(r) / (2 * m["zeta"] * (_TWO_PI * m["f"]) ** 2) for r in m["res"]]
            res = tuple(0.0 if pk == 0 else _b0(rng, rel * pk, f, zeta) for pk in peaks)
            modes.append(dict(name=f"{m['name']}_nb{k + 1}", f=f, zeta=zeta, res=res,
                              group=m["group"], kind="resonant", listed=(), alias=0))  # fmt: skip
    extra = (  # (name, channel, frequency range Hz, peak gain range vs background)
        [("scatter_v", 0, (1.0e3, 0.96 * f_top), (0.05, 0.5))] * 3
        + [("scatter_p", 1, (1.0e3, 0.96 * f_top), (0.05, 0.5))] * 2
        + [("above_v", 0, (31.0e3, 45.0e3), (0.5, 3.0))] * 2
        + [("above_p", 1, (26.0e3, 40.0e3), (0.3, 2.0))]
    )
    listed_f = [m["f"] for m in dominant]
    for k, (name, c, f_rng, g) in enumerate(extra):
        f = _log_uniform(rng, *f_rng)
        for _ in range(100):  # at least 5 % from every dominant mode, as the neighbours
            if all(abs(f / fl - 1) >= 0.05 for fl in listed_f):
                break
            f = _log_uniform(rng, *f_rng)
        zeta = _log_uniform(rng, 0.005, 0.05)
        res = [0.0, 0.0]
        res[c] = _b0(rng, rng.uniform(*g) * _background(c, f, rigid, static), f, zeta)
        group = "arm" if rng.uniform() < 0.5 else "suspension"
        modes.append(dict(name=f"{name}{k + 1}", f=f, zeta=zeta, res=tuple(res), group=group,
                          kind="resonant", listed=(), alias=0))  # fmt: skip
    return modes


def _image(m: dict, hold_time: float | None) -> int:
    """Alias image index of a design mode listed when sampled (0: not listed as an alias)."""
    if hold_time is None or not m["alias"]:
        return 0
    wd = _TWO_PI * m["f"] * np.sqrt(1.0 - m["zeta"] ** 2)
    return int(np.floor(wd * hold_time / np.pi))


def _draw_plants(rng, design, n_plants, hold_time, static_feed) -> list[TruePlant]:
    width = len(str(n_plants - 1))
    plants = []
    for p in range(n_plants):
        # temperature moves every mode the same way; arm and suspension by their own
        # sensitivity, with a group-specific part of a quarter of it
        temperature = rng.uniform(-1.0, 1.0)
        factor = {g: 0.75 * temperature + 0.25 * rng.uniform(-1.0, 1.0) for g in _SPREAD}
        gain_factor = rng.uniform(-1.0, 1.0)
        modes = []
        for m in design:
            eps = rng.standard_normal(4)
            u = factor[m["group"]]
            wn = _TWO_PI * m["f"] * (1.0 + _SPREAD[m["group"]] * (u + _SCATTER * eps[0]))
            zeta = m["zeta"] * (1.0 + _DAMPING_SPREAD * (u + _SCATTER * eps[1]))
            gains = 1.0 + _GAIN_SPREAD * (gain_factor + _SCATTER * eps[2:4])
            residues = (np.array(m["res"]) * gains)[None, :]
            listed = bool(m["listed"]) or _image(m, hold_time) > 0
            modes.append(TrueMode(m["name"], float(wn), float(zeta), residues, m["kind"], listed))
        feed = np.array([[0.0, static_feed * (1.0 + _GAIN_SPREAD * gain_factor)]])
        plants.append(TruePlant(f"drive{p:0{width}d}", tuple(modes), feed))
    return plants


def _apparent(wn, zeta, hold_time):
    if hold_time is None:
        return wn, zeta
    wa, za = apparent_pole(wn, zeta, hold_time)
    return float(wa), float(za)


def _mode_table(design, plants, omega, hold_time):
    """Bands of the listed modes from the batch extremes (± 3 ζ), split where they overlap."""
    inputs = ("vcm", "pzt")
    rows = []
    for k, m in enumerate(design):
        alias = _image(m, hold_time)
        chans = m["listed"] or (tuple(inputs[c] for c in range(2) if m["res"][c]) if alias else ())
        if not chans:
            continue
        if m["kind"] == "rigid":
            rows.append([m["name"], [omega[0], 0.0], chans, "rigid", 0, None, None])
            continue
        poles = [_apparent(p.modes[k].wn, p.modes[k].zeta, hold_time) for p in plants]
        lo = min(w * (1 - 3 * z) for w, z in poles)
        hi = max(w * (1 + 3 * z) for w, z in poles)
        wmin, wmax = min(w for w, _ in poles), max(w for w, _ in poles)
        rows.append([m["name"], [max(lo, omega[0]), min(hi, omega[-1])], chans, "resonant",
                     alias, wmin, wmax])  # fmt: skip
    resonant = sorted((r for r in rows if r[3] == "resonant"), key=lambda r: r[5])
    for a, ra in enumerate(resonant):  # split overlapping bands of modes sharing a channel
        for rb in resonant[a + 1 :]:
            if set(ra[2]) & set(rb[2]) and rb[1][0] < ra[1][1]:
                cut = np.sqrt(ra[6] * rb[5])
                ra[1][1], rb[1][0] = min(ra[1][1], cut), max(rb[1][0], cut)
    first = min(r[5] for r in resonant)
    for r in rows:
        if r[3] == "rigid":  # the -40 dB/decade line, up to a third of the first resonance
            r[1][1] = first / 3.0
    return [
        {
            "name": r[0],
            "band": tuple(float(b) for b in r[1]),
            "channels": [("y", c) for c in r[2]],
            "kind": r[3],
            "alias": int(r[4]),
        }
        for r in rows
    ]


def hard_dual_stage_hdd(
    n_plants: int = 15,
    noise: float = 0.005,
    seed: int = 0,
    sampled: bool = False,
    *,
    n_freq: int = 4000,
    f_range: tuple[float, float] = (50.0, 25.0e3),
    sample_rate: float = 50.4e3,
    delay: float | None = None,
    hold_divisions: int = 1,
) -> tuple[FRFBatch, BatchTruth, list]:
    """A hard dual-stage HDD batch, a new drive design per seed, and its mode table.

    See the module docstring for what is drawn. Everything random (design, batch
    variation, noise) comes from ``seed``.

    Parameters
    ----------
    n_plants : int, optional
        Number of drives.
    noise : float, optional
        Relative complex noise level (0.005 = 0.5 %); 0 gives exact data.
    seed : int, optional
        Seed of every random draw.
    sampled : bool, optional
        Measure through the servo's sampled-data loop: the exact ZOH discretisation at
        ``1 / (sample_rate · hold_divisions)`` of the full plant (modes above the Nyquist
        frequency alias into the band) with the computation ``delay`` of the held input
        (exactly sampled, eqs. M1, M2 of :mod:`ctrl_uncertain.data.measurement`).
    n_freq : int, optional
        Number of linearly spaced frequencies.
    f_range : tuple of float, optional
        Lowest and highest frequency in Hz (below ``sample_rate / 2`` when sampled).
    sample_rate : float, optional
        Sample rate 1/T in Hz of the sampled variant; its Nyquist frequency also places
        the high dominant PZT mode (0.8–0.9 of it) in both variants.
    delay : float, optional
        Computation delay in s of the sampled variant (default half a sample).
    hold_divisions : int, optional
        DAC updates per sample N (multirate hold, eq. M2); default 1.

    Returns
    -------
    batch : FRFBatch
        Output ``("y",)``, inputs ``("vcm", "pzt")``; sampled: with its ``measurement``.
    truth : BatchTruth
        Every mode of every plant; ``TrueMode.listed`` marks the modes of the table.
    modes : list of dict
        The suggested mode table: the dominant modes only (and, sampled, the two strong
        aliases with ``alias=1``), one dict per mode with the fields of
        :class:`~ctrl_uncertain.modal.spec.ModeSpec` (``name``, ``band`` in rad/s,
        ``channels``, ``kind``, ``alias``), as in a mode file: ``[cu.ModeSpec(**m) for m
        in modes]`` (the data stage does not depend on the modal stage).

    Raises
    ------
    ValueError
        If an argument is out of range (the message names it).

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> batch, truth, modes = cu.datasets.hard_dual_stage_hdd(n_plants=3, seed=1)
    >>> batch.frf.shape, [m["name"] for m in modes]
    ((3, 1, 2, 4000), ['rigid', 'coil', 'torsion', 'sway', 'vcm_hi', 'pzt_hi'])
    >>> sum(m.listed for m in truth.plants[0].modes) < len(truth.plants[0].modes) // 2
    True
    """
    n_plants = check_positive_int(n_plants, "n_plants")
    n_freq = check_positive_int(n_freq, "n_freq", minimum=16)
    hold_divisions = check_positive_int(hold_divisions, "hold_divisions")
    if not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise: must be a finite non-negative level, got {noise}")
    lo, hi = f_range
    if not 0 < lo < hi:
        raise ValueError(f"f_range: need 0 < low < high, got {f_range}")
    if not (np.isfinite(sample_rate) and sample_rate > 0):
        raise ValueError(f"sample_rate: must be positive, got {sample_rate}")
    if sampled and hi >= 0.5 * sample_rate:
        raise ValueError(
            f"f_range: top {hi:g} Hz is not below the Nyquist frequency {0.5 * sample_rate:g} Hz"
        )
    sample_time = 1.0 / sample_rate
    if sampled:
        delay = 0.5 * sample_time if delay is None else float(delay)
        if not (np.isfinite(delay) and delay >= 0):
            raise ValueError(f"delay: must be finite and non-negative, got {delay}")
    omega = _TWO_PI * np.linspace(lo, hi, n_freq)
    rng = np.random.default_rng(seed)
    design = _draw_design(rng, 0.5 * sample_rate, hi)
    hold_time = sample_time / hold_divisions if sampled else None
    plants = _draw_plants(rng, design, n_plants, hold_time, 0.02)
    truth = BatchTruth(
        tuple(plants),
        ("vcm", "pzt"),
        ("y",),
        float(noise),
        seed,
        sample_time if sampled else None,
        float(delay) if sampled else 0.0,
        hold_divisions if sampled else 1,
        closed_form=True,
    )
    clean = truth.frequency_response(omega)
    e = (rng.standard_normal(clean.shape) + 1j * rng.standard_normal(clean.shape)) / np.sqrt(2)
    data = clean * (1.0 + noise * e) if noise > 0 else clean
    measurement = (
        Measurement(sample_time=sample_time, hold_divisions=hold_divisions, delay=delay)
        if sampled
        else None
    )
    batch = FRFBatch(omega, data, inputs=truth.inputs, outputs=truth.outputs,
                     plants=[p.name for p in plants], measurement=measurement)  # fmt: skip
    return batch, truth, _mode_table(design, plants, omega, hold_time)
