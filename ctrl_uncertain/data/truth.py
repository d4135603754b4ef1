"""Known truth of synthetic batches: every mode of every plant (DESIGN.md conventions).

Shared by the synthetic generators of :mod:`ctrl_uncertain.data.datasets` and
:mod:`ctrl_uncertain.data.hard_family`.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ..modal_sum import find_mode, modal_frequency_response, modal_statespace, modal_zoh_response
from ..zoh_delay import split_delay
from .measurement import Measurement, zoh_response

__all__ = ["BatchTruth", "TrueMode", "TruePlant"]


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
        Computation delay in seconds of the held input (0 if continuous): the data are
        the exactly sampled response of eq. M1 of :mod:`ctrl_uncertain.data.measurement`
        (the fraction of a sample inside the hold, not a factor outside it).
    hold_divisions : int, optional
        DAC updates per sample N of the multirate hold (eq. M2 of
        :mod:`ctrl_uncertain.data.measurement`: ZOH at ``sample_time / N``); default 1.
    closed_form : bool, optional
        Sampled responses mode by mode in closed form instead of by the matrix
        exponential of the whole plant (equal to rounding; see ``_sampled_response``).
        Both are the exactly sampled response with the delay (eq. M1).
    """

    plants: tuple[TruePlant, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    noise: float
    seed: int
    sample_time: float | None = None
    delay: float = 0.0
    hold_divisions: int = 1
    closed_form: bool = False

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
                _sampled_response(
                    p,
                    omega,
                    self.sample_time / self.hold_divisions,
                    self.delay,
                    self.closed_form,
                )  # fmt: skip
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


def _sampled_response(
    plant: TruePlant, omega, ts: float, delay: float, closed_form: bool = False
) -> np.ndarray:
    """Exactly sampled response at hold time ``ts`` of the full plant with its delay (eq. M1).

    By :func:`~ctrl_uncertain.data.zoh_response` on the modal realization (matrix
    exponentials), or with ``closed_form`` mode by mode (the realization is block diagonal,
    so the sampled response is the sum of the modes' images, eqs. Z1–Z4 and, for a
    fractional delay, ZD of :mod:`ctrl_uncertain.modal_sum`): equal to rounding, and two
    orders of magnitude faster for plants of many modes.
    """
    omega = np.asarray(omega, float)
    if closed_form:
        _, wn, zeta, res = plant._arrays(listed_only=False)
        z = np.exp(1j * omega * ts)
        _, eps = split_delay(ts, delay)
        # eq. ZD is the sampled response times e^{jωτ}: put the whole delay back
        resp = modal_zoh_response(z, ts, wn, zeta, res, plant.feedthrough, fraction=eps)
        return resp * np.exp(-1j * omega * delay)
    return zoh_response(plant.statespace(listed_only=False), omega, Measurement(ts, delay=delay))
