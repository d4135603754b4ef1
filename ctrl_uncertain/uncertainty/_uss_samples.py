"""Samples of :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace`, membership, responses.

A mixin: which δ a given plant has (:meth:`fit_delta`, :meth:`contains`); random
plants (``"sample i"``) and box vertices (``"vertex i"``) as ``control.StateSpace``
objects that carry their δ; batched frequency responses (the fast kernel of
:mod:`.sampling`, an array) or python-control's ``FrequencyResponseList``
(:meth:`frd`, and :func:`control.frequency_response`); the Bode plot of the set as a
:class:`control.ControlPlot`.  :func:`control.c2d` calls ``sample(Ts, method=...)``
(python-control names discretisation ``sample``), which is passed on to ``c2d``.
"""

from __future__ import annotations

import itertools

import control
import numpy as np

from .._resources import check_memory
from .._validation import check_statespace
from ._structure import _fit_affine, _pack
from ._uss_lti import default_omega
from .sampling import _MAX_VERTEX_PARAMS, _frequency_response

__all__ = ["SamplesMixin"]

_UNSET = object()


def _count(value) -> int | None:
    """A valid positive sample count, or None (the method itself then reports it)."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value > 0:
        return int(value)
    return None


def _sample_bytes(uss, n) -> tuple[float, str]:
    # per sample: the stacked [A B; C D] and its StateSpace copy, plus about 3 kB of
    # python-control object overhead (measured with tracemalloc: 4.1 kB at 10 states)
    n = _count(n)
    return (0.0 if n is None else n * (2 * uss._S0.nbytes + 3000.0)), f"sample: n = {n} samples"


def _response_bytes(uss, n, delta, omega) -> tuple[float, str]:
    n = _count(n)
    if n is None:
        n = int(np.shape(delta)[0]) if delta is not None and np.ndim(delta) == 2 else 1
    size = np.size(omega) if omega is not None else 0
    _, ny, nu = uss.shape
    # the (N, ny, nu, L) complex result and the (N, n + ny, n + nu) stacked matrices
    what = f"frequency_response: {n} samples x {size} frequencies"
    return n * (16.0 * ny * nu * size + uss._S0.nbytes), what


class SamplesMixin:
    """Named samples, vertices, membership and frequency responses (module docstring)."""

    def fit_delta(self, sys) -> tuple[np.ndarray, float]:
        """Least-squares δ such that ``S₀ + Σ δ_i S_i ≈ [A B; C D]`` of ``sys``.

        Entries are weighted by their scale ``max(|S₀|, Σ_i |S_i|)`` (structural
        zeros by the largest scale of their matrix), so parameters of very
        different magnitudes count alike.

        Parameters
        ----------
        sys : control.StateSpace
            Plant in the same realisation (same state coordinates).

        Returns
        -------
        delta : numpy.ndarray, shape (k,)
            Least-squares perturbation.
        residual : float
            Largest scaled residual of an entry.

        Raises
        ------
        ValueError
            If ``sys`` has other dimensions or another time base.
        TypeError
            If ``sys`` is not a ``control.StateSpace``.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
        >>> d, res = u.fit_delta(u([0.25]))
        >>> round(float(d[0]), 12), res < 1e-12
        (0.25, True)
        """
        sys = check_statespace(sys, "sys")
        dims = (sys.nstates, sys.noutputs, sys.ninputs)
        if dims != self.shape:
            raise ValueError(f"sys: (states, outputs, inputs) = {dims} differ from {self.shape}")
        if sys.dt != self._dt:
            raise ValueError(f"sys: dt = {sys.dt} differs from the model's dt = {self._dt}")
        return _fit_affine(self._S0, self._basis, _pack(sys), self._n)

    def contains(self, sys, tol: float = 1e-6) -> bool:
        """Is ``sys = uss(δ)`` for some ``‖δ‖∞ ≤ 1 + tol``?

        Solves the affine least-squares problem of :meth:`fit_delta` and checks
        that the scaled residual is at most ``tol`` and that δ lies in the box
        enlarged by ``tol``.  ``sys`` must be in the same realisation.

        Parameters
        ----------
        sys : control.StateSpace
            Candidate plant.
        tol : float, optional
            Tolerance on the residual and on the box.

        Returns
        -------
        bool
            Whether ``sys`` is contained.

        Raises
        ------
        ValueError
            If ``tol`` is negative or ``sys`` does not match the model's structure.
        TypeError
            If ``sys`` is not a ``control.StateSpace``.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
        >>> u.contains(u([0.9])), u.contains(u([1.5], allow_outside=True))
        (True, False)
        """
        if (
            isinstance(tol, bool)
            or not isinstance(tol, (int, float, np.integer, np.floating))
            or not np.isfinite(tol)
            or tol < 0
        ):
            raise ValueError(f"tol: must be a non-negative finite number, got {tol!r}")
        delta, resid = self.fit_delta(sys)
        inside = not delta.size or float(np.max(np.abs(delta))) <= 1.0 + tol
        return bool(resid <= tol and inside)

    def _named(self, deltas: np.ndarray, prefix: str) -> list[control.StateSpace]:
        out = []
        for i, (S, d) in enumerate(zip(self.matrices(deltas), deltas, strict=True)):
            sys = self._make(S, name=f"{prefix} {i}")
            sys.delta = d.copy()  # the δ of this plant, for reference
            out.append(sys)
        return out

    def sample(self, n, seed=0, *, method: str | None = None, **c2d_options):
        """Random plants, δ uniform in the box (like MATLAB ``usample``).

        The plants are named ``"sample 0"``, ``"sample 1"``, … and carry their δ in a
        ``delta`` attribute; the draws are those of :meth:`sample_delta` with the
        same ``seed``.  :func:`control.c2d` reaches this method with ``method=``
        (python-control names discretisation ``sample``): then ``n`` is the sample
        time and the call is :meth:`c2d`.

        Parameters
        ----------
        n : int
            Number of samples (the sample time when ``method`` is given).
        seed : int, numpy.random.Generator or None, optional
            Seed for :func:`numpy.random.default_rng`.
        method : str, optional
            Discretisation method, set by :func:`control.c2d` (see :meth:`c2d`).
        **c2d_options
            What :func:`control.c2d` passes besides (``alpha``, ``prewarp_frequency``
            must be None; ``name``, ``copy_names`` are ignored).

        Returns
        -------
        list of control.StateSpace
            ``n`` plants (or, with ``method``, the discretised ``UncertainStateSpace``).

        Raises
        ------
        ValueError
            If ``n`` is not a positive integer, or a discretisation option is
            unsupported.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
        >>> s = u.sample(4, seed=0)
        >>> len(s), s[3].name, bool(np.allclose(u(s[3].delta).A, s[3].A))
        (4, 'sample 3', True)
        """
        if method is not None:
            for opt in ("alpha", "prewarp_frequency"):
                if c2d_options.get(opt) is not None:
                    raise ValueError(f"{opt}: not supported for an uncertain model")
            return self.c2d(n, method=method)
        if c2d_options:
            raise ValueError(f"sample: unexpected arguments {sorted(c2d_options)}")
        check_memory(*_sample_bytes(self, n))  # refused before it allocates
        return self._named(self.sample_delta(n, seed), "sample")

    def vertices(self) -> list[control.StateSpace]:
        """The ``2^k`` plants at the corners of the box, named ``"vertex i"``.

        Returns
        -------
        list of control.StateSpace
            In :func:`itertools.product` order of ``(-1, +1)`` per parameter (the
            last parameter varies fastest); each carries its δ in ``delta``.

        Raises
        ------
        ValueError
            If ``k > 16`` (more than 65,536 vertices).

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2), np.ones((2, 2))])
        >>> [v.delta.tolist() for v in u.vertices()][-1]
        [1.0, 1.0]
        """
        k = self.n_params
        if k > _MAX_VERTEX_PARAMS:
            raise ValueError(
                f"vertices: {k} parameters give 2**{k} vertices; refused above "
                f"{_MAX_VERTEX_PARAMS} parameters (use sample() or fewer n_params)"
            )
        corners = np.array(list(itertools.product((-1.0, 1.0), repeat=k))).reshape(-1, k)
        return self._named(corners, "vertex")

    def frequency_response(self, omega, n=None, delta=None, seed=0, *, squeeze=_UNSET):
        """Batched frequency responses (ndarray), or python-control objects for control.

        ``uss.frequency_response(omega, n=…)`` is the fast kernel of
        :func:`~ctrl_uncertain.uncertainty.sampling._frequency_response`: an array of
        shape (N, ny, nu, L).  :func:`control.frequency_response` ``(uss, omega)``
        passes ``squeeze=`` and gets python-control's types instead: :meth:`frd`, the
        nominal and 20 samples (or ``n``) as a ``FrequencyResponseList``.

        Parameters
        ----------
        omega : array_like, shape (L,)
            Frequencies in rad/s, positive and increasing.
        n : int, optional
            Number of random samples.
        delta : array_like, shape (N, k), optional
            Explicit perturbations (any magnitude); excludes ``n``.  Neither: the
            nominal response, N = 1.
        seed : int, numpy.random.Generator or None, optional
            Seed for the random samples.
        squeeze : bool or None, optional
            Set by :func:`control.frequency_response`; selects the python-control result.

        Returns
        -------
        numpy.ndarray or control.FrequencyResponseList
            ``frf[s, i, j, l]``; with ``squeeze`` given, :meth:`frd`'s list.

        Raises
        ------
        ValueError
            If ``omega`` is invalid, both ``n`` and ``delta`` are given, ``delta``
            has the wrong shape, or a frequency hits a pole.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
        >>> u.frequency_response([1.0, 10.0], n=5).shape, len(control.frequency_response(u, [1.0]))
        ((5, 1, 1, 2), 21)
        """
        if squeeze is not _UNSET:
            if delta is not None:
                raise ValueError("delta: not accepted with squeeze (python-control's call)")
            return self.frd(omega, n=20 if n is None else n, seed=seed)
        check_memory(*_response_bytes(self, n, delta, omega))  # refused before it allocates
        return _frequency_response(self, omega, n=n, delta=delta, seed=seed)

    def bode_plot(self, n: int = 100, omega=None, seed=0, data=None, ax=None, **kwargs):
        """Bode plot (magnitude and phase) of the nominal over ``n`` random samples.

        Drawn by :func:`control.bode_plot` from :meth:`frd`; the samples are one
        grey set with one legend entry (``"n samples"``), the nominal a black line,
        measured data (optional) dotted.  See
        :func:`ctrl_uncertain.plotting.plot_uncertain_bode` for the paper's
        magnitude-only Figs. 9–10.

        Parameters
        ----------
        n : int, optional
            Number of random samples.
        omega : array_like, optional
            Frequencies in rad/s; default the data's grid, else a log grid around
            the nominal poles.
        seed : int, numpy.random.Generator or None, optional
            Seed for the samples.
        data : tuple (omega, frf), optional
            Measured data to overlay: ``omega`` (L,) rad/s and ``frf`` of shape
            (P, ny, nu, L) or (ny, nu, L).
        ax : array of matplotlib Axes, optional
            Axes for :func:`control.bode_plot`.
        **kwargs
            Passed to :func:`control.bode_plot` (e.g. ``Hz=True``).

        Returns
        -------
        control.ControlPlot
            python-control's plot object (``.figure``, ``.axes``, ``.lines``,
            ``.legend``), with a ``savefig`` shortcut to its figure.

        Raises
        ------
        ValueError
            If ``n``, ``omega`` or ``data`` are invalid.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2) * 0.1])
        >>> cp = u.bode_plot(n=5)
        >>> isinstance(cp, control.ControlPlot), cp.axes.shape
        (True, (2, 1))
        """
        from ..plotting.bode import uncertain_bode_plot

        return uncertain_bode_plot(self, n=n, omega=omega, seed=seed, data=data, ax=ax, **kwargs)

    def frd(self, omega=None, n: int = 20, seed=0):
        """Nominal and sampled frequency responses as python-control objects.

        Like MATLAB's ``frd(usys, w)`` sampled: one ``control.FrequencyResponseData``
        per system, named ``"nominal"`` and ``"sample i"`` (``i`` from 0; the δ of a
        sample is its ``delta`` attribute), in python-control's
        ``FrequencyResponseList``, which :func:`control.bode_plot` draws (one legend
        entry per sample; :meth:`bode_plot` draws the set as one).  Computed by the
        batched kernel of :func:`~ctrl_uncertain.uncertainty.batch_frequency_response`.

        Parameters
        ----------
        omega : array_like, optional
            Frequencies in rad/s; default a log grid around the nominal poles.
        n : int, optional
            Number of random samples (0 for the nominal only).
        seed : int, numpy.random.Generator or None, optional
            Seed of the samples (the draws of ``sample_delta(n, seed)``).

        Returns
        -------
        control.FrequencyResponseList
            ``[nominal, sample 0, …, sample n−1]``.

        Raises
        ------
        ValueError
            If ``omega`` or ``n`` is invalid.

        Examples
        --------
        >>> import control
        >>> from ctrl_uncertain.uncertainty import UncertainStateSpace
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2) * 0.1])
        >>> r = u.frd([1.0, 10.0], n=3)
        >>> [x.sysname for x in r], r[2].delta.shape
        (['nominal', 'sample 0', 'sample 1', 'sample 2'], (1,))
        """
        from control.freqplot import FrequencyResponseList

        omega = default_omega(self) if omega is None else omega
        k = self.n_params
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f"n: expected a non-negative integer, got {n!r}")
        check_memory(*_sample_bytes(self, n + 1))
        deltas = self.sample_delta(int(n), seed) if n and k else np.zeros((int(n), k))
        omega = np.asarray(omega, dtype=float)
        resp = self.frequency_response(omega, delta=np.vstack([np.zeros((1, k)), deltas]))
        names = ["nominal"] + [f"sample {i}" for i in range(int(n))]
        out = []
        for i, name in enumerate(names):
            frd = control.FrequencyResponseData(
                resp[i],
                omega,
                self.dt,
                inputs=self.input_labels,
                outputs=self.output_labels,
                name=name,
            )
            frd.delta = np.zeros(k) if i == 0 else deltas[i - 1]
            out.append(frd)
        return FrequencyResponseList(out)
