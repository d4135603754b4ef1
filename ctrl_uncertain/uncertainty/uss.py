"""Affine uncertain state-space model (paper §V, Figs. 9–10).

The uncertain parameters are the entries of ``(A, B, C, D)`` of a common
canonical modal realisation that vary across the plants of a batch, so the
model is affine in δ::

    [A B; C D](δ) = S₀ + Σ_i δ_i S_i,     ‖δ‖∞ ≤ 1,

and its LFT is exact (see :mod:`ctrl_uncertain.uncertainty.lft`).  Sampling the model
(random δ, box vertices, batched frequency responses) is implemented in
:mod:`ctrl_uncertain.uncertainty.sampling`, the structure checks and packing helpers in
``_structure.py``; both are bound here as methods or used by the constructors.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Mapping, Sequence

import control
import numpy as np

from .._resources import check_memory
from .._validation import as_finite_array, check_statespace
from ._structure import (
    _entry_label,
    _fit_affine,
    _pack,
    _ranges_to_affine,
    _stack_realizations,
    _unpack,
)
from .characterize import Characterization, characterize
from .io import load_json as _load_json
from .io import save_json as _save_json
from .io import to_mat as _to_mat
from .lft import uss_to_lft as _uss_to_lft
from .sampling import _frequency_response, _sample, _sample_delta, _vertices

__all__ = ["UncertainStateSpace"]


def _check_same_labels(models) -> None:
    """Every model of ``from_models`` carries the channel names of ``models[0]``."""
    ref = (list(models[0].input_labels), list(models[0].output_labels))
    for p, sys in enumerate(models[1:], start=1):
        labels = (list(sys.input_labels), list(sys.output_labels))
        if labels != ref:
            raise ValueError(
                f"models[{p}]: inputs {labels[0]} / outputs {labels[1]} differ from "
                f"models[0]'s {ref[0]} / {ref[1]}; the models must describe the same channels"
            )


def _count(value) -> int | None:
    """A valid positive sample count, or None (the method itself then reports it)."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value > 0:
        return int(value)
    return None


def _sample_bytes(uss, args: dict) -> tuple[float, str]:
    # per sample: the stacked [A B; C D] and its StateSpace copy, plus about 3 kB of
    # python-control object overhead (measured with tracemalloc: 4.1 kB at 10 states)
    n = _count(args.get("n"))
    return (0.0 if n is None else n * (2 * uss._S0.nbytes + 3000.0)), f"sample: n = {n} samples"


def _response_bytes(uss, args: dict) -> tuple[float, str]:
    n = _count(args.get("n"))
    delta = args.get("delta")
    if n is None:
        n = int(np.shape(delta)[0]) if delta is not None and np.ndim(delta) == 2 else 1
    size = np.size(args.get("omega")) if args.get("omega") is not None else 0
    _, ny, nu = uss.shape
    # the (N, ny, nu, L) complex result and the (N, n + ny, n + nu) stacked matrices
    what = f"frequency_response: {n} samples x {size} frequencies"
    return n * (16.0 * ny * nu * size + uss._S0.nbytes), what


def _guard_memory(method, estimate):
    """``method`` refusing, before it allocates, what the machine cannot hold."""
    signature = inspect.signature(method)

    @functools.wraps(method)
    def guarded(self, *args, **kwargs):
        try:
            bound = signature.bind(self, *args, **kwargs)
        except TypeError:
            return method(self, *args, **kwargs)  # the call's own error
        bound.apply_defaults()
        check_memory(*estimate(self, bound.arguments))
        return method(self, *args, **kwargs)

    return guarded


class UncertainStateSpace:
    """Affine uncertain state-space model ``[A B; C D](δ) = S₀ + Σ δ_i S_i``, ‖δ‖∞ ≤ 1.

    Built from a batch of plants with :meth:`from_models` (the paper's
    methodology, eqs. 32–46), from independent ranges with :meth:`from_ranges`
    (like MATLAB ``ureal``), or directly from a nominal system and a basis.

    Parameters
    ----------
    nominal : control.StateSpace
        ``S₀`` (the model at δ = 0).
    basis : sequence of array_like, each shape (n + ny, n + nu)
        ``S_i`` for each uncertain parameter δ_i; may be empty (a certain model).
        They should be linearly independent for :meth:`contains` to be meaningful.
    names : sequence of str, optional
        Names of the δ_i (valid identifiers, unique); default ``delta1, delta2, …``.

    Attributes
    ----------
    nominal : control.StateSpace
        The model at δ = 0.
    basis : numpy.ndarray, shape (k, n + ny, n + nu)
        The ``S_i`` (read-only).
    names : tuple of str
        Parameter names.
    characterization : Characterization or None
        The :func:`characterize` result when built by :meth:`from_models`.
    entries : tuple of str or None
        Labels (``"A[1, 0]"``…) of the entries characterised by :meth:`from_models`.

    Raises
    ------
    ValueError
        If a basis matrix has the wrong shape or non-finite entries, or the names
        are invalid.
    TypeError
        If ``nominal`` is not a ``control.StateSpace``.

    Examples
    --------
    >>> import control
    >>> nom = control.ss([[0, 1], [-4.0, -0.4]], [[0], [1.0]], [[1.0, 0]], [[0.0]])
    >>> S1 = np.zeros((3, 3)); S1[1, 0] = -1.0          # ±1 on -ωn²
    >>> u = UncertainStateSpace(nom, [S1], names=["wn2"])
    >>> u(np.array([0.5])).A[1, 0]
    np.float64(-4.5)
    """

    def __init__(self, nominal, basis, names: Sequence[str] | None = None):
        nominal = check_statespace(nominal, "nominal")
        n, nu, ny = nominal.nstates, nominal.ninputs, nominal.noutputs
        shape = (n + ny, n + nu)
        basis = list(basis)
        if basis:
            arr = as_finite_array(basis, "basis")
            if arr.ndim != 3 or arr.shape[1:] != shape:
                raise ValueError(
                    f"basis: each matrix must have shape {shape} (n + ny, n + nu), "
                    f"got {arr.shape[1:] if arr.ndim == 3 else arr.shape}"
                )
        else:
            arr = np.zeros((0, *shape))
        k = arr.shape[0]
        if names is None:
            names = [f"delta{i + 1}" for i in range(k)]
        names = tuple(names)
        if len(names) != k:
            raise ValueError(f"names: expected {k} names (one per basis matrix), got {len(names)}")
        for nm in names:
            if not isinstance(nm, str) or not nm.isidentifier():
                raise ValueError(f"names: {nm!r} is not a valid identifier")
        if len(set(names)) != k:
            raise ValueError(f"names: duplicate names in {names}")
        arr = arr.copy()
        arr.setflags(write=False)
        self._S0 = _pack(nominal)
        self._S0.setflags(write=False)
        self._basis = arr
        self._names = names
        self._n, self._nu, self._ny = n, nu, ny
        self._dt = nominal.dt
        self._nominal_template = nominal
        self._nominal = self._make(self._S0)
        self.characterization: Characterization | None = None
        self.entries: tuple[str, ...] | None = None

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_models(
        cls, models, n_params: int | None = None, names: Sequence[str] | None = None
    ) -> UncertainStateSpace:
        """Characterise a batch of plants in a common realisation (paper §V.C).

        The parameter vector of plant ``j`` is the vector of entries of its
        ``[A B; C D]`` that are structurally non-zero (eq. 33); entries that do not
        vary are fixed, the rest are characterised by :func:`characterize`
        (eqs. 36, 44–46) giving ``q̂ = q₀ + G δ``, scattered back into
        ``S₀ = [A B; C D](q₀)`` and ``S_i = [A B; C D]`` pattern of ``G[:, i]``.

        Parameters
        ----------
        models : sequence of control.StateSpace
            At least two plants with one structure: same sizes, same structural
            zero pattern, same time base.
        n_params : int, optional
            Number of uncertain parameters; ``None`` keeps every direction of
            variation, so every given plant is contained.
        names : sequence of str, optional
            Names of the δ_i.

        Returns
        -------
        UncertainStateSpace
            With ``characterization`` and ``entries`` set.

        Raises
        ------
        ValueError
            If fewer than two models are given, the structures differ (the message
            names the model and entry), nothing varies, or ``n_params`` is too large.
        TypeError
            If a model is not a ``control.StateSpace``.

        Examples
        --------
        >>> import control
        >>> ms = [control.ss([[0, 1], [-w, -0.1]], [[0], [1.0]], [[1.0, 0]], [[0.0]])
        ...       for w in (3.0, 4.0, 5.0)]
        >>> UncertainStateSpace.from_models(ms).n_params
        1
        """
        models = list(models)
        S, zero0 = _stack_realizations(models)
        _check_same_labels(models)
        ref, n = models[0], models[0].nstates
        nz = np.argwhere(~zero0)
        V = S[:, ~zero0]  # (plants, structurally non-zero entries), eq. 33
        ch = characterize(V, n_params)
        S0 = np.zeros_like(S[0])
        S0[~zero0] = ch.q0
        basis = np.zeros((ch.n_params, *S0.shape))
        for i in range(ch.n_params):
            basis[i][~zero0] = ch.G[:, i]
        out = cls(_unpack(S0, n, ref), basis, names=names)
        out.characterization = ch
        out.entries = tuple(_entry_label(int(r), int(c), n) for r, c in nz)
        return out

    @classmethod
    def from_ranges(
        cls,
        nominal,
        ranges: Mapping[tuple[str, int, int], tuple[float, float]],
        names: Sequence[str] | None = None,
    ) -> UncertainStateSpace:
        """Independent real parameters with ranges, like MATLAB ``ureal`` (eq. 35).

        Each entry ``X[i, j]`` listed in ``ranges`` becomes
        ``mid + half · δ`` with ``mid = (lo + hi) / 2`` and ``half = (hi − lo) / 2``
        (the scalar characterisation, eq. 36): the nominal model's value of that
        entry is replaced by the midpoint.

        Parameters
        ----------
        nominal : control.StateSpace
            Model providing every other entry.
        ranges : mapping
            ``{(matrix, i, j): (lo, hi)}`` with ``matrix`` in ``"A", "B", "C", "D"``
            and ``lo < hi``; the nominal value must lie in ``[lo, hi]``.
        names : sequence of str, optional
            One name per range (in the mapping's order); default ``A_1_0`` style.

        Returns
        -------
        UncertainStateSpace
            One rank-one ``S_i`` per range.

        Raises
        ------
        ValueError
            If a key or range is invalid, an entry is listed twice, or the nominal
            value lies outside its range.

        Examples
        --------
        >>> import control
        >>> nom = control.ss([[0, 1], [-4.0, -0.4]], [[0], [1.0]], [[1.0, 0]], [[0.0]])
        >>> u = UncertainStateSpace.from_ranges(nom, {("A", 1, 0): (-5.0, -3.0)})
        >>> u.names, float(u(np.array([1.0])).A[1, 0])
        (('A_1_0',), -3.0)
        """
        nominal = check_statespace(nominal, "nominal")
        S0, basis, auto = _ranges_to_affine(_pack(nominal), nominal.nstates, ranges)
        nom = _unpack(S0, nominal.nstates, nominal)
        return cls(nom, basis, names=auto if names is None else names)

    # ---------------------------------------------------------------- properties
    @property
    def nominal(self) -> control.StateSpace:
        """The model at δ = 0 (``S₀``)."""
        return self._nominal

    @property
    def basis(self) -> np.ndarray:
        """``S_i`` stacked, shape (k, n + ny, n + nu), read-only."""
        return self._basis

    @property
    def n_params(self) -> int:
        """Number k of uncertain parameters δ_i."""
        return self._basis.shape[0]

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the δ_i."""
        return self._names

    @property
    def dt(self):
        """Time base of the model (0 for continuous time)."""
        return self._dt

    @property
    def shape(self) -> tuple[int, int, int]:
        """``(nstates, noutputs, ninputs)``."""
        return self._n, self._ny, self._nu

    def __repr__(self) -> str:
        return (
            f"UncertainStateSpace(states={self._n}, outputs={self._ny}, inputs={self._nu}, "
            f"params={list(self._names)})"
        )

    # ---------------------------------------------------------------- evaluation
    def _make(self, S: np.ndarray) -> control.StateSpace:
        return _unpack(S, self._n, self._nominal_template)

    def _check_delta(self, delta, name: str, allow_outside: bool, batch: bool) -> np.ndarray:
        k = self.n_params
        if delta is None:
            raise ValueError(f"{name}: expected {k} values (one per parameter), got None")
        delta = as_finite_array(delta, name)
        if batch:
            if delta.ndim == 1 and k > 0 and delta.size == k:
                delta = delta[None, :]
            if delta.ndim != 2 or delta.shape[1] != k:
                raise ValueError(f"{name}: expected shape (N, {k}), got {delta.shape}")
            if delta.shape[0] == 0:
                raise ValueError(
                    f"{name}: no rows; give at least one perturbation, shape (N, {k})"
                )
        elif delta.shape != (k,):
            raise ValueError(f"{name}: expected {k} values (one per parameter), got {delta.shape}")
        if not allow_outside and delta.size and np.max(np.abs(delta)) > 1.0 + 1e-12:
            raise ValueError(
                f"{name}: |delta| = {np.max(np.abs(delta)):.6g} > 1 lies outside the "
                "uncertainty box; pass allow_outside=True to evaluate anyway"
            )
        return delta

    def matrices(self, delta) -> np.ndarray:
        """``[A B; C D](δ) = S₀ + Σ δ_i S_i`` for a batch of δ (no box check).

        Parameters
        ----------
        delta : array_like, shape (N, k)
            Perturbations, one row per sample.

        Returns
        -------
        numpy.ndarray, shape (N, n + ny, n + nu)
            Stacked system matrices.

        Raises
        ------
        ValueError
            If ``delta`` has the wrong shape or non-finite entries.

        Examples
        --------
        >>> import control
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
        >>> u.matrices([[0.5]])[0].tolist()
        [[-0.5, 1.0], [1.0, 0.5]]
        """
        delta = self._check_delta(delta, "delta", allow_outside=True, batch=True)
        return self._S0 + np.tensordot(delta, self._basis, axes=(1, 0))

    def __call__(self, delta, allow_outside: bool = False) -> control.StateSpace:
        """Substitute δ (like MATLAB ``usubs``): ``S₀ + Σ δ_i S_i``.

        Parameters
        ----------
        delta : array_like, shape (k,)
            One value per parameter, in the order of :attr:`names`.
        allow_outside : bool, optional
            Allow ``‖δ‖∞ > 1`` (outside the characterised set).

        Returns
        -------
        control.StateSpace
            The plant at δ.

        Raises
        ------
        ValueError
            If ``delta`` has the wrong length, is not finite, or lies outside the
            unit box while ``allow_outside`` is False.

        Examples
        --------
        >>> import control
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
        >>> float(u([0.5]).A[0, 0])
        -0.5
        """
        delta = self._check_delta(delta, "delta", allow_outside, batch=False)
        return self._make(self._S0 + np.tensordot(delta, self._basis, axes=(0, 0)))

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

    # ---------------------------------------------------------------- delegates
    def bode_plot(self, n: int = 100, omega=None, seed=0, data=None, ax=None):
        """Bode magnitude of ``n`` random samples over the nominal (Figs. 9–10).

        Delegates to :func:`ctrl_uncertain.plotting.uncertainty.plot_uncertain_bode`.

        Parameters
        ----------
        n : int, optional
            Number of random samples.
        omega : array_like, optional
            Frequencies in rad/s; default from the model's modes (or the data).
        seed : int, numpy.random.Generator or None, optional
            Seed for the samples.
        data : tuple (omega, frf), optional
            Measured data to overlay: ``omega`` (L,) rad/s and ``frf`` of shape
            (P, ny, nu, L) or (ny, nu, L).
        ax : matplotlib Axes or array of Axes, optional
            ``ny × nu`` axes to draw on.

        Returns
        -------
        matplotlib.figure.Figure
            The figure (x axis in Hz).

        Raises
        ------
        ValueError
            If ``n``, ``omega`` or ``data`` are invalid.

        Examples
        --------
        >>> import control
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2) * 0.1])
        >>> fig = u.bode_plot(n=5)
        """
        from ..plotting.uncertainty import plot_uncertain_bode

        return plot_uncertain_bode(self, n=n, omega=omega, seed=seed, data=data, ax=ax)

    # sampling (random δ, vertices, batched frequency responses), the exact LFT and
    # file I/O live in sampling.py, lft.py and io.py; bound here as methods
    sample_delta = _sample_delta
    sample = _guard_memory(_sample, _sample_bytes)
    vertices = _vertices
    frequency_response = _guard_memory(_frequency_response, _response_bytes)
    lft = _uss_to_lft
    save = _save_json
    to_mat = _to_mat

    @classmethod
    def load(cls, path) -> UncertainStateSpace:
        """Read a model written by :meth:`save` (see :func:`.io.load_json`).

        Parameters
        ----------
        path : str or os.PathLike
            JSON file.

        Returns
        -------
        UncertainStateSpace
            The model, bit-identical to the saved one.

        Raises
        ------
        ValueError
            If the file is missing, corrupt, of another format or version.

        Examples
        --------
        >>> import control, tempfile, os
        >>> u = UncertainStateSpace(control.ss(-1.0, 1.0, 1.0, 0.0), [np.eye(2)])
        >>> with tempfile.TemporaryDirectory() as d:
        ...     u.save(os.path.join(d, "u.json"))
        ...     v = UncertainStateSpace.load(os.path.join(d, "u.json"))
        >>> v.names
        ('delta1',)
        """
        return _load_json(path, cls)
