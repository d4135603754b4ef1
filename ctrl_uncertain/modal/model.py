"""Identified modal models and their state-space form (paper eqs. 1, 6).

A :class:`ModalModel` is one plant's list of :class:`Mode` objects plus a
feedthrough; :meth:`ModalModel.to_statespace` gives the canonical modal
realization of DESIGN.md as a :class:`ModalStateSpace`, a
:class:`control.StateSpace` that also carries the modes.

With data fusion a mode seen on several channels is one 2x2 block whose B row
holds each channel's modal constant; without fusion the same physical mode is
one block per channel (the paper's 16 states become 10 with fusion, §III.A).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg

from ..modal_sum import find_mode, modal_frequency_response, modal_statespace

# The identification behind ModalStateSpace.from_frd is fit_modal, which builds the
# models defined here: modal.fit registers it (dependency injection, so that this module
# does not import fit.py back; the modal package's __init__ imports fit.py, so it is
# registered before any model exists).
_IDENTIFICATION: list = []


def register_identification(fit_modal) -> None:
    """Install the batch identification :meth:`ModalStateSpace.from_frd` runs (by ``fit.py``).

    Parameters
    ----------
    fit_modal : callable
        :func:`ctrl_uncertain.modal.fit.fit_modal`.
    """
    _IDENTIFICATION[:] = [fit_modal]


def identification():
    """The registered :func:`~ctrl_uncertain.modal.fit.fit_modal`.

    Returns
    -------
    callable
        ``fit_modal``.

    Raises
    ------
    RuntimeError
        If ``ctrl_uncertain.modal.fit`` was never imported (not through the package).
    """
    if not _IDENTIFICATION:  # pragma: no cover - the package __init__ imports fit.py
        raise RuntimeError("ctrl_uncertain.modal.fit has not been imported")
    return _IDENTIFICATION[0]


__all__ = ["Mode", "NuisanceTerm", "ModalModel", "ModalStateSpace"]


@dataclass(frozen=True)
class Mode:
    """One identified mode, ``residues / (s² + 2ζωn s + ωn²)`` (eq. 1 with η = 2ζ).

    Parameters
    ----------
    name : str
        Mode name (from its :class:`~ctrl_uncertain.modal.spec.ModeSpec`; without
        fusion a per-channel suffix ``[output/input]`` is added).
    wn : float
        Natural frequency, rad/s (0 for a rigid-body mode).
    zeta : float
        Damping ratio ζ = η/2 (0 for a rigid-body mode).
    residues : ndarray, shape (ny, nu)
        Modal constants b0 per channel, 0 where the mode is absent.
    kind : {"resonant", "rigid"}
        Mode type.
    diagnostics : dict
        Per-channel circle-fit diagnostics (arc span, residual, points used, ...).
    """

    name: str
    wn: float
    zeta: float
    residues: np.ndarray
    kind: str = "resonant"
    diagnostics: dict = field(default_factory=dict, compare=False)

    @property
    def eta(self) -> float:
        """Loss factor η = 2ζ of eq. 1."""
        return 2.0 * self.zeta


@dataclass(frozen=True)
class NuisanceTerm:
    """A second-order term that stands in for modes outside the mode table.

    ``(a s + b) / (s² + 2ζωn s + ωn²)`` on one channel. It stands for modes outside
    the mode table (unlisted, out-of-band, aliased) so that they do not bias the
    listed ones (notes/findings.md); exported as two extra states by
    ``ModalModel.to_statespace(nuisance=True)``.

    Parameters
    ----------
    channel : tuple of int
        (output, input) index.
    wn : float
        Natural frequency, rad/s.
    zeta : float
        Damping ratio.
    numerator : tuple of float
        ``(a, b)``.
    """

    channel: tuple[int, int]
    wn: float
    zeta: float
    numerator: tuple[float, float]


@dataclass(frozen=True)
class ModalModel:
    """The identified modal model of one plant (eqs. 1, 6).

    Parameters
    ----------
    modes : tuple of Mode
        Modes in state order.
    feedthrough : ndarray, shape (ny, nu)
        Constant term D (the in-band residual of the modes not listed).
    inputs, outputs : tuple of str
        Channel names.
    name : str, optional
        Plant name.
    nuisance : tuple of NuisanceTerm, optional
        Terms used only while fitting.
    delay : float, optional
        Pure delay τ (s) found in the data by the joint polish. The measured FRF is
        modelled as ``G(s) e^{-sτ}``; the state-space model is ``G`` alone.
    nuisance_feedthrough : ndarray, shape (ny, nu), optional
        The constant fitted together with the nuisance terms (the exported
        ``feedthrough`` instead absorbs their in-band level).
    noise : ndarray, shape (ny, nu), optional
        Data-only relative noise level per channel
        (:func:`~ctrl_uncertain.data.noise.estimate_noise`; 0 on channels without a
        mode), for judging misfits against the noise.
    """

    modes: tuple[Mode, ...]
    feedthrough: np.ndarray
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    name: str = ""
    nuisance: tuple[NuisanceTerm, ...] = ()
    delay: float = 0.0
    nuisance_feedthrough: np.ndarray | None = None
    noise: np.ndarray | None = None

    def mode(self, name: str) -> Mode:
        """The mode called ``name``.

        Parameters
        ----------
        name : str
            Mode name.

        Returns
        -------
        Mode
            The mode.
        """
        return find_mode(self.modes, name)

    @property
    def n_states(self) -> int:
        """Number of states of :meth:`to_statespace`."""
        return self.to_statespace().nstates

    def frequency_response(
        self, omega, *, nuisance: bool = False, delay: bool = False
    ) -> np.ndarray:
        """Response of the model at ``omega`` (rad/s).

        Parameters
        ----------
        omega : array_like, shape (L,)
            Frequencies in rad/s.
        nuisance : bool, optional
            Include the fitting-only nuisance terms.
        delay : bool, optional
            Include the estimated pure delay ``e^{-jωτ}`` (as the data were measured).

        Returns
        -------
        ndarray, shape (ny, nu, L)
            Complex response.
        """
        omega = np.asarray(omega, dtype=float)
        s = 1j * omega
        wn = np.array([m.wn for m in self.modes])
        zeta = np.array([m.zeta for m in self.modes])
        res = np.array([m.residues for m in self.modes]).reshape(
            len(self.modes), len(self.outputs), len(self.inputs)
        )
        feed = self.feedthrough
        if nuisance and self.nuisance_feedthrough is not None:
            feed = self.nuisance_feedthrough
        response = modal_frequency_response(s, wn, zeta, res, feed)
        if nuisance:
            for term in self.nuisance:
                a, b = term.numerator
                den = s**2 + 2 * term.zeta * term.wn * s + term.wn**2
                response[term.channel] += (a * s + b) / den
        if delay and self.delay:
            response = response * np.exp(-s * self.delay)
        return response

    def to_statespace(self, *, nuisance: bool = False) -> ModalStateSpace:
        """Canonical modal realization (DESIGN.md; eq. 6), one block per mode.

        Parameters
        ----------
        nuisance : bool, optional
            Also realize the nuisance terms, one 2×2 block each after the modes (with
            ``nuisance_feedthrough`` as D): the model that reproduces the data over
            the whole band. Default: the listed modes only.

        Returns
        -------
        ModalStateSpace
            ``G(s) = C (sI − A)⁻¹ B + D`` with the modes attached.
        """
        return ModalStateSpace.from_model(self, nuisance=nuisance)

    def parameters(self) -> tuple[list[str], np.ndarray]:
        """Names and values of the modal parameters of this plant.

        Returns
        -------
        names : list of str
            ``"<mode>.wn"``, ``"<mode>.zeta"``, ``"<mode>.b0[<out>/<in>]"`` and
            ``"D[<out>/<in>]"`` for every present parameter.
        values : ndarray
            The values in the same order.
        """
        names, values = [], []
        for m in self.modes:
            if m.kind == "resonant":
                names += [f"{m.name}.wn", f"{m.name}.zeta"]
                values += [m.wn, m.zeta]
            for i, j in zip(*np.nonzero(m.residues), strict=True):
                names.append(f"{m.name}.b0[{self.outputs[i]}/{self.inputs[j]}]")
                values.append(m.residues[i, j])
        for i, out in enumerate(self.outputs):
            for j, inp in enumerate(self.inputs):
                names.append(f"D[{out}/{inp}]")
                values.append(self.feedthrough[i, j])
        return names, np.array(values, dtype=float)


class ModalStateSpace(control.StateSpace):
    """A :class:`control.StateSpace` in canonical modal form that carries its modes.

    Built by :meth:`from_model` or :meth:`from_frd`; arithmetic on it returns plain
    :class:`control.StateSpace` objects, as python-control's operators do.

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices in canonical modal form.
    modes : sequence of Mode
        The modes, in block order.
    **kwargs
        Passed to :class:`control.StateSpace` (``inputs``, ``outputs``, ``name``).
    """

    def __init__(self, A, B, C, D, modes=(), **kwargs):  # noqa: N803 - control naming
        super().__init__(A, B, C, D, **kwargs)
        self.modes = tuple(modes)

    @classmethod
    def from_model(cls, model: ModalModel, *, nuisance: bool = False) -> ModalStateSpace:
        """Realize a :class:`ModalModel` (eq. 6).

        Parameters
        ----------
        model : ModalModel
            Identified model of one plant.
        nuisance : bool, optional
            Append the nuisance terms as states (see :meth:`ModalModel.to_statespace`).

        Returns
        -------
        ModalStateSpace
            The canonical realization.
        """
        ny, nu = len(model.outputs), len(model.inputs)
        wn = np.array([m.wn for m in model.modes])
        zeta = np.array([m.zeta for m in model.modes])
        res = np.array([m.residues for m in model.modes]).reshape(len(model.modes), ny, nu)
        sys = modal_statespace(wn, zeta, res, model.feedthrough)
        a, b, c, d = sys.A, sys.B, sys.C, sys.D
        if nuisance and model.nuisance:
            blocks_a, blocks_b, blocks_c = [a], [b], [c]
            for term in model.nuisance:
                w, z = term.wn, term.zeta
                na, nb = term.numerator
                bk, ck = np.zeros((2, nu)), np.zeros((ny, 2))
                # (a s + b)/den with C = [1, 0]: B = [a, b − 2ζωn a] (first row of (sI−A)⁻¹)
                bk[:, term.channel[1]] = [na, nb - 2.0 * z * w * na]
                ck[term.channel[0], 0] = 1.0
                blocks_a.append(np.array([[0.0, 1.0], [-(w**2), -2.0 * z * w]]))
                blocks_b.append(bk)
                blocks_c.append(ck)
            a = scipy.linalg.block_diag(*blocks_a)
            b, c = np.vstack(blocks_b), np.hstack(blocks_c)
            if model.nuisance_feedthrough is not None:
                d = np.asarray(model.nuisance_feedthrough, float)
        kwargs = {"inputs": list(model.inputs), "outputs": list(model.outputs)}
        if model.name:
            kwargs["name"] = model.name
        return cls(a, b, c, d, modes=model.modes, **kwargs)

    @classmethod
    def from_frd(cls, data, modes, fuse: bool = True, polish: bool = True) -> ModalStateSpace:
        """Identify one plant's modal model from its FRF and realize it.

        Parameters
        ----------
        data : control.FrequencyResponseData or FRFBatch
            One plant's response (a batch must hold exactly one plant).
        modes : sequence of ModeSpec
            The modes to identify.
        fuse : bool, optional
            Fuse modes listed on several channels (eqs. 7–10).
        polish : bool, optional
            Joint least-squares polish after the circle fit.

        Returns
        -------
        ModalStateSpace
            The identified model.

        Raises
        ------
        ValueError
            If ``data`` holds more than one plant or the modes are invalid.
        """
        from ..data.frf import FRFBatch

        if isinstance(data, control.FrequencyResponseData):
            data = FRFBatch.from_frd([data])
        if not isinstance(data, FRFBatch) or data.n_plants != 1:
            raise ValueError("data: expected a FrequencyResponseData or a one-plant FRFBatch")
        fit = identification()(data, modes, fuse=fuse, polish=polish, progress=False)
        return fit.models[0].to_statespace()
