"""Controllers that state their sign convention.

Every design of :mod:`ctrl_uncertain.robust` returns a :class:`Controller`, a
``control.StateSpace`` whose inputs are the measurements of the generalised plant (for
the dual-stage problem ``["pes"]``) and outputs its controls (``["u_vcm", "u_pzt"]``),
and which says how it closes the loop:

* ``sign = +1`` — **u = +K·y**, the LFT / ``h2syn`` convention (Zhou, Doyle & Glover
  1996, ch. 14): ``P.lft(K)``, ``control.h2syn``, :func:`robust_h2_analysis` ``(P, K)``.
  This is what the designs return as ``K``.
* ``sign = −1`` — **u = −K·y**, python-control's :func:`control.feedback` convention
  (negative feedback by default): ``K.negative`` is the same controller for
  ``control.feedback(G, K.negative)``, the closed loop from a disturbance at the plant
  input to the position.

The measurement is the **position error signal**, ``y = pes = +position``: the head's
position relative to the track plus sensor noise, the output of the plant with its own
sign (``pes = G [u_vcm; u_pzt] + d + n``, :mod:`ctrl_uncertain.robust.problem`), not
the error ``r − y`` of a textbook loop.  So ``u = +K·pes`` closes the loop by the
positive-feedback LFT ``F_l(P, K)``; a stabilising ``K`` has, e.g., a *negative* VCM
gain at crossover for a plant with positive rigid-body gain.

The two describe the same control law (``K.negative == −K``); the analysis functions
accept either and read the sign (an explicit ``sign=`` that contradicts a
:class:`Controller`'s own is refused).  ``K.negative`` / ``K.positive`` convert; the sign is
also in the name (``"K_h2 (u = +K y)"``) so that it shows in printouts and plots.
Arithmetic on a controller gives a plain ``control.StateSpace`` (the convention of a
product is the user's); :func:`control.c2d` keeps the class and the sign.
"""

from __future__ import annotations

import control
import numpy as np

__all__ = ["Controller", "as_lft_controller", "label_controller"]

_SIGNS = (1, -1)


def _suffix(sign: int) -> str:
    return "(u = +K y)" if sign == 1 else "(u = -K y)"


class Controller(control.StateSpace):
    """A ``control.StateSpace`` controller with its sign convention (module docstring).

    Parameters
    ----------
    A, B, C, D : array_like
        State-space matrices (inputs: measurements, outputs: controls).
    dt : float or True, optional
        Time base, as for ``control.StateSpace`` (0: continuous).
    sign : {1, -1}, optional
        ``+1``: u = +K·y (LFT / h2syn); ``−1``: u = −K·y (``control.feedback``).
    **kwargs
        ``inputs``, ``outputs``, ``name`` as for ``control.StateSpace``.

    Attributes
    ----------
    sign : int
        The convention, +1 or −1.

    Raises
    ------
    ValueError
        If ``sign`` is not ±1.

    Examples
    --------
    >>> K = Controller(-1.0, 1.0, 2.0, 0.0, inputs=["pes"], outputs=["u"], sign=1)
    >>> K.negative.sign, float(K.negative.C[0, 0]), K.negative.name
    (-1, -2.0, 'K (u = -K y)')
    """

    def __init__(self, A, B, C, D, dt=0, sign: int = 1, **kwargs):  # noqa: N803
        if sign not in _SIGNS:
            raise ValueError(f"sign: must be +1 or -1, got {sign!r}")
        kwargs.setdefault("name", f"K {_suffix(sign)}")
        super().__init__(A, B, C, D, dt, **kwargs)
        self.sign = int(sign)

    @classmethod
    def from_statespace(cls, sys, sign: int = 1, name: str | None = None) -> Controller:
        """Wrap a ``control.StateSpace`` (labels and time base kept).

        Parameters
        ----------
        sys : control.StateSpace
            The controller.
        sign : {1, -1}, optional
            Its convention.
        name : str, optional
            Name; default ``"K (u = ±K y)"``.

        Returns
        -------
        Controller
            The same matrices.

        Examples
        --------
        >>> Controller.from_statespace(control.ss(-1.0, 1.0, 1.0, 0.0)).sign
        1
        """
        kwargs = {} if name is None else {"name": name}
        return cls(
            sys.A,
            sys.B,
            sys.C,
            sys.D,
            sys.dt,
            sign=sign,
            inputs=list(sys.input_labels),
            outputs=list(sys.output_labels),
            **kwargs,
        )

    def _flipped(self, sign: int) -> Controller:
        if sign == self.sign:
            return self
        base = self.name.rsplit(" (u = ", 1)[0] if self.name else "K"
        return type(self)(
            self.A,
            self.B,
            -self.C,
            -self.D,
            self.dt,
            sign=sign,
            inputs=list(self.input_labels),
            outputs=list(self.output_labels),
            name=f"{base} {_suffix(sign)}",
        )

    @property
    def negative(self) -> Controller:
        """The same control law for negative feedback, ``control.feedback(G, K.negative)``."""
        return self._flipped(-1)

    @property
    def positive(self) -> Controller:
        """The same control law in the LFT convention u = +K·y (``P.lft(K.positive)``)."""
        return self._flipped(1)

    def sample(self, *args, **kwargs) -> Controller:
        """``control.StateSpace.sample`` (:func:`control.c2d`), keeping the sign.

        Parameters
        ----------
        *args, **kwargs
            As for :meth:`control.StateSpace.sample`.

        Returns
        -------
        Controller
            The discretised controller, same sign.
        """
        out = super().sample(*args, **kwargs)
        return type(self).from_statespace(out, self.sign, name=self.name)


def label_controller(K, P_inputs, P_outputs, nmeas: int, ncon: int, name: str) -> Controller:
    """A designed controller as a :class:`Controller` (+1) labelled from the plant.

    Parameters
    ----------
    K : control.StateSpace
        Controller in the LFT convention u = +K·y.
    P_inputs, P_outputs : sequence of str
        Signal labels of the generalised plant (controls last, measurements last).
    nmeas, ncon : int
        Numbers of measurements and controls.
    name : str
        Base name (the sign is appended).

    Returns
    -------
    Controller
        Inputs the plant's last ``nmeas`` outputs, outputs its last ``ncon`` inputs.
    """
    return Controller(
        np.asarray(K.A),
        np.asarray(K.B),
        np.asarray(K.C),
        np.asarray(K.D),
        K.dt,
        sign=1,
        inputs=list(P_outputs)[-nmeas:],
        outputs=list(P_inputs)[-ncon:],
        name=f"{name} {_suffix(1)}",
    )


def as_lft_controller(K):
    """``K`` in the LFT convention u = +K·y (a ``Controller`` with sign −1 is negated).

    Parameters
    ----------
    K : control.StateSpace or Controller
        Any controller; a plain ``StateSpace`` is taken as u = +K·y.

    Returns
    -------
    control.StateSpace
        The controller to close ``F_l(P, K)`` with.
    """
    if isinstance(K, Controller) and K.sign == -1:
        return K.positive
    return K


def _resolve_sign(K, sign) -> int:
    """The sign convention of ``K`` for a ``sign=`` argument (None: read it from ``K``).

    A :class:`Controller` carries its sign; a plain ``StateSpace`` is u = +K·y unless
    ``sign`` says otherwise.  An explicit ``sign`` that contradicts a Controller's own
    is refused: it would silently flip the loop.
    """
    own = K.sign if isinstance(K, Controller) else None
    if sign is None:
        return 1 if own is None else own
    if sign not in _SIGNS:
        raise ValueError(f"sign: expected +1 (u = +K y) or -1 (u = -K y), got {sign!r}")
    if own is not None and own != sign:
        raise ValueError(
            f"sign: {sign:+d} contradicts the controller's own convention ({K.name}); "
            "leave sign=None or pass K.positive / K.negative"
        )
    return int(sign)
