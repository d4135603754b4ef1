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
zero-order-hold discretisation of the plant at sample time ``Ts`` (Nyquist
frequency 1.26e5 rad/s, as in the paper's Fig. 5 discussion), times a
computation delay ``exp(-j ω τ)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np

from .._validation import check_frequencies, check_positive_int
from ..modal_sum import find_mode, modal_frequency_response, modal_statespace, modal_zoh_response
from .frf import FRFBatch
from .measurement import Measurement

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


@dataclass(frozen=True)
class TrueMode:
    """One mode of a synthetic plant (DESIGN.md convention).

    Parameters
    ----------
    name : str
        Mode name.
    wn : float
        Natural frequency in rad/s (0 for the rigid-body mode).
    zeta : float
        Damping ratio ζ = η/2.
    residues : ndarray, shape (ny, nu)
        Modal constants b0 per channel (0 where the mode is absent).
    kind : {"resonant", "rigid"}
        Mode type.
    listed : bool
        True for modes meant to be identified, False for out-of-band modes.
    """

    name: str
    wn: float
    zeta: float
    residues: np.ndarray
    kind: str = "resonant"
    listed: bool = True

    @property
    def eta(self) -> float:
        """Loss factor η = 2ζ of the paper's eq. 1."""
        return 2.0 * self.zeta

    @property
    def channels(self) -> tuple[tuple[int, int], ...]:
        """(output, input) index pairs where the mode is present."""
        return tuple((int(i), int(j)) for i, j in np.argwhere(self.residues != 0))


@dataclass(frozen=True)
class TruePlant:
    """The exact modal description of one synthetic plant.

    Parameters
    ----------
    name : str
        Plant name.
    modes : tuple of TrueMode
        Every mode, listed or not.
    feedthrough : ndarray, shape (ny, nu)
        Constant term D.
    """

    name: str
    modes: tuple[TrueMode, ...]
    feedthrough: np.ndarray

    def _arrays(self, listed_only: bool):
        modes = [m for m in self.modes if m.listed or not listed_only]
        wn = np.array([m.wn for m in modes])
        zeta = np.array([m.zeta for m in modes])
        res = np.array([m.residues for m in modes])
        return modes, wn, zeta, res

    def mode(self, name: str) -> TrueMode:
        """The mode called ``name``.

        Parameters
        ----------
        name : str
            Mode name.

        Returns
        -------
        TrueMode
            The mode.
        """
        return find_mode(self.modes, name)

    def frequency_response(self, omega, *, listed_only: bool = False) -> np.ndarray:
        """Noise-free continuous-time response on ``omega`` (rad/s).

        Parameters
        ----------
        omega : array_like, shape (L,)
            Frequencies in rad/s.
        listed_only : bool, optional
            Leave out the out-of-band (unlisted) modes.

        Returns
        -------
        ndarray, shape (ny, nu, L)
            ``sum_k R_k / (s^2 + 2 ζ ωn s + ωn^2) + D`` at ``s = jω``.
        """
        _, wn, zeta, res = self._arrays(listed_only)
        return modal_frequency_response(
            1j * np.asarray(omega, float), wn, zeta, res, self.feedthrough
        )

    def statespace(self, *, listed_only: bool = False) -> control.StateSpace:
        """Canonical modal realization (one 2x2 block per mode, DESIGN.md).

        Parameters
        ----------
        listed_only : bool, optional
            Only the listed modes (the model an identification aims at).

        Returns
        -------
        control.StateSpace
            The realization, continuous time.
        """
        _, wn, zeta, res = self._arrays(listed_only)
        return modal_statespace(wn, zeta, res, self.feedthrough)


@dataclass(frozen=True)
class BatchTruth:
    """Everything known about a synthetic batch.

    Parameters
    ----------
    plants : tuple of TruePlant
        Per-plant truth, in batch order.
    inputs, outputs : tuple of str
        Channel names.
    noise : float
        Relative noise level used.
    seed : int
        Seed used.
    sample_time : float or None
        Sample time of the sampled-data measurement, None if continuous.
    delay : float
        Pure delay in seconds applied on top of the hold (0 if continuous).
    hold_divisions : int, optional
        DAC updates per sample N of the multirate hold (eq. M2 of
        :mod:`ctrl_uncertain.data.measurement`: ZOH at ``sample_time / N``); default 1.
    """

    plants: tuple[TruePlant, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    noise: float
    seed: int
    sample_time: float | None = None
    delay: float = 0.0
    hold_divisions: int = 1

    def frequency_response(self, omega) -> np.ndarray:
        """Noise-free data as measured (with hold and delay when sampled).

        Parameters
        ----------
        omega : array_like, shape (L,)
            Frequencies in rad/s.

        Returns
        -------
        ndarray, shape (P, ny, nu, L)
            Exactly the batch's data without noise.
        """
        omega = np.asarray(omega, dtype=float)
        if self.sample_time is None:
            return np.stack([p.frequency_response(omega) for p in self.plants])
        return np.stack(
            [
                _sampled_response(p, omega, self.sample_time / self.hold_divisions, self.delay)
                for p in self.plants
            ]
        )

    def parameters(self, name: str, attr: str = "wn", channel: tuple[int, int] = (0, 0)):
        """One parameter of one mode across the batch.

        Parameters
        ----------
        name : str
            Mode name.
        attr : {"wn", "zeta", "eta", "residue"}
            Which parameter.
        channel : tuple of int, optional
            (output, input) for ``attr="residue"``.

        Returns
        -------
        ndarray, shape (P,)
            The values, plant by plant.
        """
        if attr == "residue":
            return np.array([p.mode(name).residues[channel] for p in self.plants])
        if attr not in ("wn", "zeta", "eta"):
            raise ValueError(f"attr: expected wn, zeta, eta or residue, got {attr!r}")
        return np.array([getattr(p.mode(name), attr) for p in self.plants])


def _sampled_response(plant: TruePlant, omega, ts: float, delay: float) -> np.ndarray:
    """ZOH-equivalent response at hold time ``ts`` of the full plant, times a delay (eq. M2).

    Mode by mode: the exact ZOH image of a modal sum is the sum of its modes' images
    (the modal realization is block diagonal), eqs. Z1-Z4 of
    :mod:`ctrl_uncertain.modal.polish`.
    """
    _, wn, zeta, res = plant._arrays(listed_only=False)
    z = np.exp(1j * np.asarray(omega, float) * ts)
    resp = modal_zoh_response(z, ts, wn, zeta, res, plant.feedthrough)
    return resp * np.exp(-1j * omega * delay)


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
        plus ``delay``, eqs. M1, M2 of :mod:`ctrl_uncertain.data.measurement`).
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
        plant, times the delay (eq. M2 of :mod:`ctrl_uncertain.data.measurement`),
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


# the hard family lives in the data stage and builds on the truth classes above
from .hard_family import hard_dual_stage_hdd  # noqa: E402
