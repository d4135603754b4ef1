"""Affine uncertain state-space model (paper §V, Figs. 9–10).

The uncertain parameters are the entries of ``(A, B, C, D)`` of a common
canonical modal realisation that vary across the plants of a batch, so the
model is affine in δ::

    [A B; C D](δ) = S₀ + Σ_i δ_i S_i,     ‖δ‖∞ ≤ 1,

and its LFT is exact (see :mod:`ctrl_uncertain.uncertainty.lft`).  Sampling the model
(random δ, box vertices, batched frequency responses) is implemented in
:mod:`ctrl_uncertain.uncertainty.sampling`, the structure checks and packing helpers in
``_structure.py``, the python-control protocol (sizes, labels, indexing, operators,
``feedback``, ``c2d``, responses as python-control objects) in ``_uss_lti.py``; all are
bound here as methods or used by the constructors.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from types import MappingProxyType

import control
import numpy as np

from .._validation import as_finite_array, check_statespace
from ..linalg import is_discrete
from ._registry import register
from ._structure import (
    _check_ranges,
    _check_same_labels,
    _entry_label,
    _keep_blocks_stable,
    _pack,
    _ranges_to_affine,
    _stack_realizations,
    _substitution,
    _unpack,
    _warn_unstable_box,
)
from ._uss_lti import ControlSystemMixin
from ._uss_samples import SamplesMixin
from .characterize import Characterization, characterize
from .io import load_json as _load_json
from .io import save_json as _save_json
from .io import to_mat as _to_mat
from .lft import uss_to_lft as _uss_to_lft
from .sampling import _sample_delta

__all__ = ["UncertainStateSpace"]


class UncertainStateSpace(ControlSystemMixin, SamplesMixin):
    """Affine uncertain state-space model ``[A B; C D](δ) = S₀ + Σ δ_i S_i``, ‖δ‖∞ ≤ 1.

    Built from a batch of plants with :meth:`from_models` (the paper's
    methodology, eqs. 32–46), from independent ranges with :meth:`from_ranges`
    (like MATLAB ``ureal``), or directly from a nominal system and a basis.  It
    behaves like a python-control system where the meaning is clear (sizes, labels,
    ``dt``, indexing, ``*``/``+``/``-``/``feedback`` with certain systems, ``c2d``,
    frequency responses); every result keeps the parameters by name.

    ==============================  ================================  ==========================
    ctrl_uncertain                  MATLAB Robust Control Toolbox     RobustAndOptimalControl.jl
    ==============================  ================================  ==========================
    ``from_ranges(sys, {...})``     ``ureal(name, nom, 'Range', r)``  ``δr``, ``uss``
    ``from_models(models, k)``      (none: the paper's method)        (none)
    ``uss.nominal``                 ``usys.NominalValue``             ``system_mapping(P)``
    ``uss.substitute(p=0.3)``       ``usubs(usys, 'p', value)``       ``lft(P, Δ, :u)``
    ``substitute(physical=True)``   ``usubs`` with the value itself   (none)
    ``uss.sample(20, seed=0)``      ``usample(usys, 20)``             ``rand(P, 20)``
    ``uss.vertices()``              ``usample`` at the range limits   (none)
    ``M, blocks = uss.lft()``       ``[M, Delta] = lftdata(usys)``    ``P.M``, ``P.Δ``
    ``cu.lft(M, delta, blocks)``    ``lft(Delta, M)``                 ``lft(P, Δ, :u)``
    ``uss[0, 1]``, ``uss['y', 0]``  ``usys(1, 2)``, by name           indexing
    ``G * uss``, ``uss + G``        ``G*usys``, ``usys + G``          ``G*P``, ``P + G``
    ``control.feedback(uss, K)``    ``feedback(usys, K)``             ``feedback(P, K)``
    ``control.c2d(uss, Ts)``        ``c2d(usys, Ts)``                 ``c2d(P, Ts)``
    ``uss.bode_plot(n=20)``         ``bode(usys)`` (20 samples)       ``bodeplot(rand(P, 20))``
    ``uss.ranges``                  ``usys.Uncertainty.p.Range``      (none)
    ``uss.to_mat('u.mat')``         ``load``, ``ureal``, ``lft``      (none)
    ``nominal_h2syn(P, 1, 2)``      ``h2syn(P.NominalValue, 1, 2)``   ``h2synthesize(P)``
    ==============================  ================================  ==========================

    Parameters
    ----------
    nominal : control.StateSpace
        ``S₀`` (the model at δ = 0).
    basis : sequence of array_like, each shape (n + ny, n + nu)
        ``S_i`` for each uncertain parameter δ_i; may be empty (a certain model).
        They should be linearly independent for :meth:`contains` to be meaningful.
    names : sequence of str, optional
        Names of the δ_i (valid identifiers, unique); default ``delta1, delta2, …``.
    ranges : mapping, optional
        ``{name: (lo, hi)}``: the physical range of a parameter whose value is
        ``(lo + hi)/2 + (hi − lo)/2 · δ_i`` (set by :meth:`from_ranges`); used by
        :meth:`substitute` with ``physical=True`` and by :meth:`to_mat`.

    Attributes
    ----------
    nominal : control.StateSpace
        The model at δ = 0.
    basis : numpy.ndarray, shape (k, n + ny, n + nu)
        The ``S_i`` (read-only).
    names : tuple of str
        Parameter names.
    ranges : mapping
        Physical ranges by name (read-only; empty for directions of variation).
    characterization : Characterization or None
        The :func:`characterize` result when built by :meth:`from_models`.
    entries : tuple of str or None
        Labels (``"A[1, 0]"``…) of the entries characterised by :meth:`from_models`.

    Raises
    ------
    ValueError
        If a basis matrix has the wrong shape or non-finite entries, the names are
        invalid, or a range is not ``lo < hi`` for a known name.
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

    def __init__(
        self,
        nominal,
        basis,
        names: Sequence[str] | None = None,
        ranges: Mapping[str, tuple[float, float]] | None = None,
    ):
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
        self._ranges = MappingProxyType(_check_ranges(ranges, names))
        self._n, self._nu, self._ny = n, nu, ny
        self._dt = nominal.dt
        self._nominal_template = nominal
        self._nominal = self._make(self._S0)
        self.characterization: Characterization | None = None
        self.entries: tuple[str, ...] | None = None

    # ---------------------------------------------------------------- constructors
    @classmethod
    def from_models(
        cls,
        models,
        n_params: int | None = None,
        names: Sequence[str] | None = None,
        stable_box: bool = True,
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
        stable_box : bool, optional
            Continuous models only: where the box's range of the second-row entry of a
            decoupled modal block ``[[0, 1], [−ωn², −2ζωn]]`` (or of a 1×1 block)
            reaches past zero although every plant's is negative, contract that
            entry's range to end at the plants' extreme (eq. 36's bound on that side),
            so that the box holds no plant that loses its stiffness or damping there
            and a robust design over it can exist. The reduced box (eq. 46) spans
            the directions of variation jointly, and a lightly damped mode's small
            ``−2ζωn`` can cross zero at its corners. Warns naming each contracted
            entry; ``characterization`` keeps the uncontracted map. Default ``True``.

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

        Warns
        -----
        UserWarning
            When ``stable_box`` contracts an entry (named, with its ranges), and
            if every model is stable but the box holds open-loop unstable plants
            (vertices and 256 samples checked): its corners combine the directions of
            variation, and a lightly damped mode can lose its damping there.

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
        if not isinstance(stable_box, (bool, np.bool_)):
            raise ValueError(f"stable_box: expected True or False, got {stable_box!r}")
        if stable_box and not is_discrete(ref):
            S0, basis, contracted = _keep_blocks_stable(S0, basis, S, n)
            if contracted:
                warnings.warn(
                    "from_models: the box's range of "
                    + "; ".join(contracted)
                    + " crossed zero, where the mode loses its stiffness or damping, "
                    "although no plant's does: contracted to end at the plants' extreme "
                    "(stable_box=False keeps the paper's box)",
                    stacklevel=2,
                )
        out = cls(_unpack(S0, n, ref), basis, names=names)
        out.characterization = ch
        out.entries = tuple(_entry_label(int(r), int(c), n) for r, c in nz)
        _warn_unstable_box(out, models)
        return out

    @classmethod
    def from_ranges(
        cls,
        nominal,
        ranges: Mapping[tuple[str, int, int], tuple[float, float]],
        names: Sequence[str] | None = None,
        recentre: bool = False,
    ) -> UncertainStateSpace:
        """Independent real parameters with ranges, like MATLAB ``ureal`` (eq. 35).

        Each entry ``X[i, j]`` listed in ``ranges`` becomes ``centre + half · δ``
        with ``centre = (lo + hi) / 2``, ``half = (hi − lo) / 2`` (the scalar
        characterisation, eq. 36).  The nominal value (δ = 0) of an affine parameter
        with ``|δ| ≤ 1`` is the centre of its range, so the nominal model's entry
        must be that centre: an off-centre nominal (say −4 in [−5, −2]) is refused
        rather than silently moved, unless ``recentre=True`` asks for the centre.
        The physical ranges are kept in :attr:`ranges` (by parameter name).

        Parameters
        ----------
        nominal : control.StateSpace
            Model providing every other entry.
        ranges : mapping
            ``{(matrix, i, j): (lo, hi)}`` with ``matrix`` in ``"A", "B", "C", "D"``
            and ``lo < hi``; the nominal value must be the centre (or lie in
            ``[lo, hi]`` with ``recentre=True``).
        names : sequence of str, optional
            One name per range (in the mapping's order); default ``A_1_0`` style.
        recentre : bool, optional
            Replace an off-centre nominal value by the centre of its range.

        Returns
        -------
        UncertainStateSpace
            One rank-one ``S_i`` per range.

        Raises
        ------
        ValueError
            If a key or range is invalid, an entry is listed twice, or the nominal
            value is not the centre of its range (outside it, with ``recentre``).

        Examples
        --------
        >>> import control
        >>> nom = control.ss([[0, 1], [-4.0, -0.4]], [[0], [1.0]], [[1.0, 0]], [[0.0]])
        >>> u = UncertainStateSpace.from_ranges(nom, {("A", 1, 0): (-5.0, -3.0)})
        >>> u.names, float(u(np.array([1.0])).A[1, 0]), u.ranges["A_1_0"]
        (('A_1_0',), -3.0, (-5.0, -3.0))
        """
        nominal = check_statespace(nominal, "nominal")
        S0, basis, auto, bounds = _ranges_to_affine(
            _pack(nominal), nominal.nstates, ranges, recentre=bool(recentre)
        )
        nom = _unpack(S0, nominal.nstates, nominal)
        names = auto if names is None else list(names)
        if len(names) != len(bounds):
            raise ValueError(f"names: expected {len(bounds)} names, got {len(names)}")
        return cls(nom, basis, names=names, ranges=dict(zip(names, bounds, strict=True)))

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
    def ranges(self) -> Mapping[str, tuple[float, float]]:
        """Physical ranges ``{name: (lo, hi)}`` (value ``= centre + half · δ``)."""
        return self._ranges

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
            f"UncertainStateSpace(states={self._n}, outputs={self.output_labels}, "
            f"inputs={self.input_labels}, params={list(self._names)}, dt={self._dt})"
        )

    def __str__(self) -> str:
        time = "continuous time" if self.isctime(strict=True) else f"dt = {self._dt}"
        lines = [
            f"UncertainStateSpace: {self._n} states, {self._ny} output(s) "
            f"{self.output_labels}, {self._nu} input(s) {self.input_labels}, {time}",
            f"  {self.n_params} real parameter(s), |delta_i| <= 1:",
        ]
        for i, nm in enumerate(self._names):
            entries = int(np.count_nonzero(self._basis[i]))
            rng = self._ranges.get(nm)
            phys = f", value in [{rng[0]:.6g}, {rng[1]:.6g}]" if rng else ""
            lines.append(f"    {nm}: moves {entries} entr{'y' if entries == 1 else 'ies'}{phys}")
        return "\n".join(lines)

    # ---------------------------------------------------------------- evaluation
    def _make(self, S: np.ndarray, name: str | None = None) -> control.StateSpace:
        return _unpack(S, self._n, self._nominal_template, name=name)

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

    def substitute(
        self,
        values: Mapping[str, float] | None = None,
        /,
        *,
        physical: bool = False,
        allow_outside: bool = False,
        **by_name: float,
    ) -> control.StateSpace:
        """Substitute parameters by name, like MATLAB ``usubs``; the others at δ = 0.

        ``uss.substitute(delta1=0.3)`` is ``uss([0.3, 0, …])``.  With
        ``physical=True`` the values are the parameters' own values in their
        :attr:`ranges` (``from_ranges`` models: ``δ = (value − centre) / half``),
        and an unnamed parameter stays at its centre.

        Parameters
        ----------
        values : mapping, optional
            ``{name: value}`` (positional), merged with the keyword arguments.
        physical : bool, optional
            Values in physical units rather than normalised δ.
        allow_outside : bool, optional
            Allow values outside the box (``|δ| > 1``, or outside the range).
        **by_name : float
            ``name=value`` per parameter.

        Returns
        -------
        control.StateSpace
            The plant at that δ.

        Raises
        ------
        ValueError
            If a name is unknown, a value is not finite or lies outside the box or
            range, or ``physical`` is asked for a parameter without a range (a
            direction of variation of ``from_models`` has no single physical value).

        Examples
        --------
        >>> import control
        >>> nom = control.ss([[0, 1], [-4.0, -0.4]], [[0], [1.0]], [[1.0, 0]], [[0.0]])
        >>> u = UncertainStateSpace.from_ranges(nom, {("A", 1, 0): (-5.0, -3.0)}, ["a"])
        >>> float(u.substitute(a=0.5).A[1, 0]), float(u.substitute(a=-4.8, physical=True).A[1, 0])
        (-3.5, -4.8)
        """
        delta = _substitution(self, values, by_name, physical, allow_outside)
        return self(delta, allow_outside=True)

    # sampling (random δ), the exact LFT and file I/O live in sampling.py, lft.py and
    # io.py; bound here as methods
    sample_delta = _sample_delta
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


register(UncertainStateSpace)
