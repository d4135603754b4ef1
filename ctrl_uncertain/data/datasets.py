"""Synthetic batches with known truth, for tests, benchmarks and the demo.

:func:`dual_stage_hdd` mimics the paper's example (§II.A, Fig. 1): a batch of
dual-stage hard disk drives, inputs VCM and PZT, one off-track position output.

The VCM → position response has a rigid-body mode and four resonances between
about 4 and 15 kHz; the PZT → position response has three resonances, all also
present in the VCM response (same ωn and ζ, own modal constants, larger PZT
circles). As in real drives, neither channel is a clean sum of its listed modes:
the VCM side has two modes above the measured band (one only 3 kHz above its
top, bending the in-band residual), and the PZT side has a stiff mode far above
the band that dominates its low-frequency gain, with a weak in-band mode
(``torsion2``) riding on that large constant.

Plant-to-plant variation is correlated as the paper observes (§V.B): one common
factor per plant moves every natural frequency and damping together (ωn rising
with damping), a second one scales the modal constants, plus small independent
scatter. Measurement noise is relative complex Gaussian: ``F = G (1 + noise e)``
with ``E|e|^2 = 1``.

With ``sampled=True`` the FRF is that of the sampled-data loop: the
exactly sampled response of the plant behind a zero-order hold at sample time
``Ts`` (Nyquist frequency 1.26e5 rad/s, as in the paper's Fig. 5 discussion) with a
computation delay τ of the held input (default half a sample), eq. M1 of
:mod:`ctrl_uncertain.data.measurement`: the fraction of a sample enters the hold's
input matrices, it is not a factor ``exp(-j ω τ)`` outside the hold.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._validation import check_frequencies, check_positive_int
from .frf import FRFBatch
from .hard_family import hard_dual_stage_hdd
from .measurement import Measurement
from .truth import BatchTruth, TrueMode, TruePlant

__all__ = [
    "TrueMode",
    "TruePlant",
    "BatchTruth",
    "dual_stage_hdd",
    "hard_dual_stage_hdd",
    "DUAL_STAGE_MODES",
    "DUAL_STAGE_MODES_FILE",
    "DEMO_CONFIG_FILE",
]

_TWO_PI = 2.0 * np.pi

#: Mode table (TOML, Hz) of the bundled batch, for :func:`ctrl_uncertain.load_modes`.
DUAL_STAGE_MODES_FILE = Path(__file__).resolve().parent / "dual_stage_hdd_modes.toml"
#: Run configuration of ``ctrl-uncertain demo`` (see :mod:`ctrl_uncertain.app.config`).
DEMO_CONFIG_FILE = Path(__file__).resolve().parent / "dual_stage_hdd.toml"

#: Nominal modes of the synthetic drive: name, frequency (Hz), damping ratio,
#: modal constants (VCM, PZT), kind, and whether the mode is meant to be identified
#: (listed) or is an out-of-band mode that only shapes the in-band residual.
DUAL_STAGE_MODES: tuple[tuple, ...] = (
    ("rigid", 0.0, 0.0, (2.0e9, 0.0), "rigid", True),
    ("coil", 4.4e3, 0.030, (4.0e8, 0.0), "resonant", True),
    ("torsion1", 6.1e3, 0.015, (-1.2e8, 1.5e9), "resonant", True),
    ("torsion2", 10.3e3, 0.008, (-3.0e8, 3.0e7), "resonant", True),
    ("sway", 14.8e3, 0.020, (5.0e8, 4.0e9), "resonant", True),
    ("vcm_high1", 23.0e3, 0.020, (1.5e9, 0.0), "resonant", False),
    ("vcm_high2", 34.0e3, 0.030, (2.0e9, 0.0), "resonant", False),
    ("pzt_stiff", 55.0e3, 0.030, (0.0, 1.2e11), "resonant", False),
)


def dual_stage_hdd(
    n_plants: int = 15,
    noise: float = 0.005,
    seed: int = 0,
    sampled: bool = False,
    *,
    omega=None,
    n_freq: int = 4000,
    f_range: tuple[float, float] = (100.0, 20.0e3),
    freq_spread: float = 0.03,
    damping_spread: float = 0.15,
    gain_spread: float = 0.05,
    scatter: float = 0.1,
    sample_time: float = np.pi / 1.26e5,
    delay: float | None = None,
    hold_divisions: int = 1,
) -> tuple[FRFBatch, BatchTruth]:
    """A synthetic batch of dual-stage HDD frequency responses with known truth.

    Parameters
    ----------
    n_plants : int, optional
        Number of drives.
    noise : float, optional
        Relative complex noise level (0.005 = 0.5 %); 0 gives exact data.
    seed : int, optional
        Seed of every random draw (variation and noise).
    sampled : bool, optional
        Measure through a sampled-data loop (ZOH at ``sample_time / hold_divisions``
        with the computation ``delay`` of the held input, exactly sampled: eqs. M1, M2
        of :mod:`ctrl_uncertain.data.measurement`).
    omega : array_like, optional
        Frequency grid in rad/s; overrides ``n_freq`` and ``f_range``.
    n_freq : int, optional
        Number of linearly spaced frequencies.
    f_range : tuple of float, optional
        Lowest and highest frequency in Hz.
    freq_spread : float, optional
        Relative spread of natural frequencies driven by the common factor.
    damping_spread : float, optional
        Relative spread of damping ratios driven by the same factor.
    gain_spread : float, optional
        Relative spread of modal constants (a second common factor).
    scatter : float, optional
        Independent scatter, as a fraction of each spread.
    sample_time : float, optional
        Sample time in s for ``sampled=True`` (default: Nyquist 1.26e5 rad/s).
    delay : float, optional
        Computation delay in s for ``sampled=True`` (default half a sample).
    hold_divisions : int, optional
        DAC updates per sample N ≥ 1 for ``sampled=True``: a multirate hold, the
        data are the exact ZOH discretisation at ``sample_time / N`` of the full
        plant with the delay (eq. M2 of :mod:`ctrl_uncertain.data.measurement`),
        still only below the Nyquist frequency ``π / sample_time``. Default 1.

    Returns
    -------
    batch : FRFBatch
        Outputs ``("y",)``, inputs ``("vcm", "pzt")``; with ``sampled=True`` its
        ``measurement`` holds the sample time, the hold divisions and the delay.
    truth : BatchTruth
        Every mode of every plant, the feedthrough, and the measurement settings;
        ``truth.frequency_response(batch.omega)`` is the noise-free data.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> batch, truth = cu.datasets.dual_stage_hdd(n_plants=3, seed=1)
    >>> batch.frf.shape
    (3, 1, 2, 4000)
    """
    n_plants = check_positive_int(n_plants, "n_plants")
    if not np.isfinite(noise) or noise < 0:
        raise ValueError(f"noise: must be a finite non-negative level, got {noise}")
    if omega is None:
        n_freq = check_positive_int(n_freq, "n_freq", minimum=2)
        lo, hi = f_range
        if not 0 < lo < hi:
            raise ValueError(f"f_range: need 0 < low < high, got {f_range}")
        omega = _TWO_PI * np.linspace(lo, hi, n_freq)
    omega = check_frequencies(omega, "omega")
    if sampled:
        if not sample_time > 0:
            raise ValueError(f"sample_time: must be positive, got {sample_time}")
        if omega[-1] >= np.pi / sample_time:
            raise ValueError(
                f"omega: highest frequency {omega[-1]:g} rad/s is not below the Nyquist "
                f"frequency {np.pi / sample_time:g} rad/s"
            )
        delay = 0.5 * sample_time if delay is None else float(delay)
    hold_divisions = check_positive_int(hold_divisions, "hold_divisions")

    rng = np.random.default_rng(seed)
    inputs, outputs = ("vcm", "pzt"), ("y",)
    width = len(str(n_plants - 1))
    plants = []
    for p in range(n_plants):
        common = rng.uniform(-1.0, 1.0)  # moves every ωn and ζ together
        gain_common = rng.uniform(-1.0, 1.0)
        modes = []
        for name, f_hz, zeta, res, kind, listed in DUAL_STAGE_MODES:
            eps = rng.standard_normal(4)
            wn = _TWO_PI * f_hz * (1.0 + freq_spread * (common + scatter * eps[0]))
            z = zeta * (1.0 + damping_spread * (common + scatter * eps[1]))
            gains = 1.0 + gain_spread * (gain_common + scatter * eps[2:4])
            residues = (np.array(res) * gains)[None, :]
            modes.append(TrueMode(name, float(wn), float(z), residues, kind, listed))
        # a small direct PZT coupling on top of the stiff mode's static gain
        feedthrough = np.array([[0.0, 0.02 * (1.0 + gain_spread * gain_common)]])
        plants.append(TruePlant(f"drive{p:0{width}d}", tuple(modes), feedthrough))

    truth = BatchTruth(
        tuple(plants),
        inputs,
        outputs,
        float(noise),
        seed,
        sample_time if sampled else None,
        float(delay) if sampled else 0.0,
        hold_divisions if sampled else 1,
    )
    clean = truth.frequency_response(omega)
    if noise > 0:
        e = (rng.standard_normal(clean.shape) + 1j * rng.standard_normal(clean.shape)) / np.sqrt(2)
        data = clean * (1.0 + noise * e)
    else:
        data = clean
    measurement = (
        Measurement(sample_time=sample_time, hold_divisions=hold_divisions, delay=delay)
        if sampled
        else None
    )
    batch = FRFBatch(
        omega,
        data,
        inputs=inputs,
        outputs=outputs,
        plants=[p.name for p in plants],
        measurement=measurement,
    )
    return batch, truth
