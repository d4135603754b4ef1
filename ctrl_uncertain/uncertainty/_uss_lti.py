"""The python-control side of :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace`.

A mixin of methods that make the uncertain model behave like a python-control system
wherever the meaning is clear: sizes and signal labels, the time base, indexing by index
or label, ``*`` / ``+`` / ``-`` / ``feedback`` with certain LTI systems (through the
affine interconnections of :mod:`.interconnect`, which refuse products that are not
affine in δ), ``c2d`` (also reached by :func:`control.c2d`), and frequency responses as
python-control objects (also reached by :func:`control.frequency_response`).

What python-control cannot do with it: :func:`control.bode_plot` takes
``StateSpace``/``TransferFunction`` objects or response data only, so pass
``uss.frd(omega)`` (nominal plus samples, python-control's own
``FrequencyResponseList``) or call :meth:`bode_plot`, which returns a
:class:`control.ControlPlot` with one legend entry for the set of samples.
"""

from __future__ import annotations

import numbers

import control
import numpy as np

from .discretize import _check_continuous, _check_sampling, c2d_uncertain
from .interconnect import feedback as _feedback
from .interconnect import parallel as _parallel
from .interconnect import select as _select
from .interconnect import series as _series

__all__ = ["ControlSystemMixin", "default_omega"]

#: c2d methods that keep the model affine in δ (others make A_d rational in δ)
C2D_METHODS = ("zoh", "euler", "forward_diff")


def default_omega(uss, num: int = 1000) -> np.ndarray:
    """Log grid from a tenth of the slowest to three times the fastest nominal pole.

    Parameters
    ----------
    uss : UncertainStateSpace
        The model.
    num : int, optional
        Number of points.

    Returns
    -------
    numpy.ndarray
        Frequencies in rad/s (below Nyquist in discrete time).
    """
    poles = uss.nominal.poles()
    if uss.isdtime(strict=True):
        dt = 1.0 if uss.dt is True else float(uss.dt)
        wn = np.abs(np.log(poles[np.abs(poles) > 0].astype(complex))) / dt
        hi_cap = np.pi / dt
    else:
        wn, hi_cap = np.abs(poles), np.inf
    wn = wn[wn > 0]
    lo, hi = (wn.min() / 10, wn.max() * 3) if wn.size else (1.0, 1e5)
    hi = min(hi, 0.999 * hi_cap)
    return np.logspace(np.log10(lo), np.log10(hi), num)


def _is_number(x) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)


class ControlSystemMixin:
    """python-control protocol of the uncertain model (see the module docstring)."""

    #: numpy scalars and arrays defer to the reflected operators (``2.0 * uss``)
    __array_ufunc__ = None

    # ------------------------------------------------------------ sizes and labels
    @property
    def ninputs(self) -> int:
        """Number of inputs (as ``control.StateSpace.ninputs``)."""
        return self.shape[2]

    @property
    def noutputs(self) -> int:
        """Number of outputs."""
        return self.shape[1]

    @property
    def nstates(self) -> int:
        """Number of states."""
        return self.shape[0]

    @property
    def input_labels(self) -> list[str]:
        """Input signal names (those of the nominal system)."""
        return list(self.nominal.input_labels)

    @property
    def output_labels(self) -> list[str]:
        """Output signal names."""
        return list(self.nominal.output_labels)

    @property
    def input_index(self) -> dict[str, int]:
        """``{label: index}`` of the inputs."""
        return {lab: i for i, lab in enumerate(self.input_labels)}

    @property
    def output_index(self) -> dict[str, int]:
        """``{label: index}`` of the outputs."""
        return {lab: i for i, lab in enumerate(self.output_labels)}

    def isctime(self, strict: bool = False) -> bool:
        """Continuous time? (python-control's convention, ``dt = None`` is both).

        Parameters
        ----------
        strict : bool, optional
            If True, ``dt = None`` counts as neither.

        Returns
        -------
        bool
            Whether the model is continuous time.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), []).isctime()
        True
        """
        return self.nominal.isctime(strict=strict)

    def isdtime(self, strict: bool = False) -> bool:
        """Discrete time? (python-control's convention).

        Parameters
        ----------
        strict : bool, optional
            If True, ``dt = None`` counts as neither.

        Returns
        -------
        bool
            Whether the model is discrete time.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> UncertainStateSpace(control.ss(0.5, 1.0, 1.0, 0.0, 0.1), []).isdtime()
        True
        """
        return self.nominal.isdtime(strict=strict)

    def poles(self) -> np.ndarray:
        """Poles of the nominal model (δ = 0), like MATLAB's ``pole(usys)``.

        Returns
        -------
        numpy.ndarray
            Eigenvalues of ``A(0)``.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> UncertainStateSpace(control.ss(-2.0, 1.0, 1.0, 0.0), []).poles()
        array([-2.+0.j])
        """
        return self.nominal.poles()

    def zeros(self) -> np.ndarray:
        """Transmission zeros of the nominal model.

        Returns
        -------
        numpy.ndarray
            The zeros of ``uss.nominal``.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> UncertainStateSpace(control.ss(-2.0, 1.0, 1.0, 0.0), []).zeros().size
        0
        """
        return self.nominal.zeros()

    # ------------------------------------------------------------------- indexing
    def _indices(self, sel, labels: list[str], what: str) -> list[int]:
        n = len(labels)
        if isinstance(sel, slice):
            return list(range(n))[sel]
        items = list(sel) if isinstance(sel, (list, tuple, np.ndarray)) else [sel]
        out = []
        for item in items:
            if isinstance(item, str):
                if item not in labels:
                    raise ValueError(f"key: no {what} named {item!r} (have {labels})")
                out.append(labels.index(item))
            elif isinstance(item, (int, np.integer)) and not isinstance(item, bool):
                if not -n <= int(item) < n:
                    raise ValueError(f"key: {what} index {int(item)} out of range for {n}")
                out.append(int(item) % n)
            else:
                raise ValueError(f"key: invalid {what} index {item!r}")
        return out

    def __getitem__(self, key):
        """Subsystem ``uss[outputs, inputs]`` by index, slice or label (states kept).

        ``uss[0, 1]``, ``uss["y", "vcm"]``, ``uss[:, ["vcm"]]`` as for
        ``control.StateSpace``; the parameters and their names are unchanged.
        """
        if not isinstance(key, tuple) or len(key) != 2:
            raise ValueError("key: index an uncertain model with [outputs, inputs]")
        outs = self._indices(key[0], self.output_labels, "output")
        ins = self._indices(key[1], self.input_labels, "input")
        return _select(self, inputs=ins, outputs=outs)

    # ------------------------------------------------------------------ operators
    def _gain(self, value, rows: int, cols: int, labels_in, labels_out, what: str):
        """A number or matrix as a static ``control.StateSpace`` gain (self's time base)."""
        if _is_number(value):
            if rows != cols:
                raise ValueError(
                    f"{what}: a scalar is a gain times the identity, but the connection "
                    f"needs a {rows} x {cols} matrix"
                )
            D = float(value) * np.eye(rows)
        else:
            D = np.atleast_2d(np.asarray(value, dtype=float))
            if D.shape != (rows, cols):
                raise ValueError(f"{what}: expected a {rows} x {cols} gain, got {D.shape}")
        return control.ss(
            np.zeros((0, 0)),
            np.zeros((0, cols)),
            np.zeros((rows, 0)),
            D,
            self.dt,
            inputs=list(labels_in),
            outputs=list(labels_out),
        )

    @staticmethod
    def _is_gain(value) -> bool:
        return _is_number(value) or isinstance(value, (np.ndarray, list))

    def __mul__(self, other):
        """``self * other``: ``other`` first, then ``self`` (python-control's order)."""
        if self._is_gain(other):
            other = self._gain(
                other, self.ninputs, self.ninputs, self.input_labels, self.input_labels, "other"
            )
        return _series(other, self)

    def __rmul__(self, other):
        """``other * self``: ``self`` first, then ``other``."""
        if self._is_gain(other):
            other = self._gain(
                other,
                self.noutputs,
                self.noutputs,
                self.output_labels,
                self.output_labels,
                "other",
            )
        return _series(self, other)

    def _summand(self, other):
        if _is_number(other):
            other = float(other) * np.ones((self.noutputs, self.ninputs))
        if isinstance(other, (np.ndarray, list)):
            D = np.atleast_2d(np.asarray(other, dtype=float))
            if D.shape != (self.noutputs, self.ninputs):
                raise ValueError(
                    f"other: expected a {self.noutputs} x {self.ninputs} gain, got {D.shape}"
                )
            return control.ss(
                np.zeros((0, 0)),
                np.zeros((0, self.ninputs)),
                np.zeros((self.noutputs, 0)),
                D,
                self.dt,
                inputs=self.input_labels,
                outputs=self.output_labels,
            )
        return other

    def __add__(self, other):
        """``self + other`` (common inputs, summed outputs)."""
        return _parallel(self, self._summand(other))

    def __radd__(self, other):
        """``other + self``."""
        return _parallel(self._summand(other), self)

    def __sub__(self, other):
        """``self - other``."""
        return _parallel(self, self._summand(other), sign=-1)

    def __rsub__(self, other):
        """``other - self``."""
        return _parallel(self._summand(other), self, sign=-1)

    def __neg__(self):
        """``-self`` (the outputs negated)."""
        return _series(
            self,
            self._gain(
                -1.0,
                self.noutputs,
                self.noutputs,
                self.output_labels,
                self.output_labels,
                "self",
            ),
        )

    def feedback(self, other=1, sign: float = -1.0):
        """Feedback loop ``y = self (r + sign · other · y)``, like ``StateSpace.feedback``.

        :func:`control.feedback` ``(uss, K)`` calls this method.  Affine in δ for a
        strictly proper certain ``other`` (see :func:`.interconnect.feedback`).

        Parameters
        ----------
        other : control.StateSpace, control.TransferFunction, number or array, optional
            Feedback system or static gain (``noutputs`` inputs, ``ninputs`` outputs).
        sign : float, optional
            −1 (negative feedback, default) or +1.

        Returns
        -------
        UncertainStateSpace
            Closed loop from ``r`` to ``y``, the same parameters.

        Raises
        ------
        ValueError
            If the sizes do not match or the loop is not affine in δ.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> g = UncertainStateSpace(control.ss(0.0, 1.0, 1.0, 0.0), [[[0.0, 0.5], [0.0, 0.0]]])
        >>> float(control.feedback(g, 2.0)([1.0]).A[0, 0])
        -3.0
        """
        if self._is_gain(other):
            other = self._gain(
                other,
                self.ninputs,
                self.noutputs,
                self.output_labels,
                self.input_labels,
                "other",
            )
        return _feedback(self, other, sign=sign)

    # ---------------------------------------------------------------- time base
    def c2d(self, Ts: float, method: str = "zoh", delay: float = 0.0):
        """Discretise, keeping the model affine in the same δ (also ``control.c2d(uss, Ts)``).

        ``"zoh"``: the exact ZOH image of the nominal model and the exact first
        derivatives in δ (:func:`~ctrl_uncertain.uncertainty.c2d_uncertain`, error
        ``O(‖δ‖²)``), with an optional input delay.  ``"euler"`` (forward
        difference): ``A_d = I + Ts A``, ``B_d = Ts B``, exact, since it is affine.
        Tustin and backward differences put ``(I − A Ts/2)⁻¹`` into ``A_d``, which is
        rational in δ: refused (discretise samples instead, ``uss.sample``).

        Parameters
        ----------
        Ts : float
            Sample time in s, > 0.
        method : {"zoh", "euler", "forward_diff"}, optional
            Discretisation method.
        delay : float, optional
            ``"zoh"`` only: input (computation) delay τ ≥ 0 in s (extra states).

        Returns
        -------
        UncertainStateSpace
            Discrete model with ``dt = Ts``, the same parameter names and labels.

        Raises
        ------
        ValueError
            If the model is not continuous time, ``Ts`` is not positive, the method is
            not one of the above, or a delay is asked for with ``"euler"``.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.diag([0.5, 0.0])])
        >>> control.c2d(u, 0.1).dt, round(u.c2d(0.1, "euler")([1.0]).A.item(), 12)
        (0.1, 0.95)
        """
        if method not in C2D_METHODS:
            raise ValueError(
                f"method: {method!r} does not keep the model affine in delta (the "
                f"discretised A is rational in delta); use one of {C2D_METHODS}, or "
                "discretise sampled plants one by one"
            )
        if method == "zoh":
            return c2d_uncertain(self, Ts, delay)
        if delay:
            raise ValueError(f"delay: supported with method='zoh' only, got {delay}")
        _check_continuous(self, "self")
        Ts = _check_sampling(Ts, 0.0)[0]
        n = self.nstates
        # forward difference x_{k+1} = (I + Ts A) x_k + Ts B u_k: affine in δ, exact
        S0 = self.matrices(np.zeros((1, self.n_params)))[0]
        S0[:n, :n] = np.eye(n) + Ts * S0[:n, :n]
        S0[:n, n:] *= Ts
        basis = np.array(self.basis, dtype=float)
        basis[:, :n, :] *= Ts
        nom = control.StateSpace(
            S0[:n, :n],
            S0[:n, n:],
            S0[n:, :n],
            S0[n:, n:],
            Ts,
            inputs=self.input_labels,
            outputs=self.output_labels,
        )
        return type(self)(nom, list(basis), names=self.names, ranges=self.ranges)
