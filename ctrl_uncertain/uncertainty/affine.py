"""Affine matrices and systems in δ, with an exact test that products stay affine.

An :class:`~ctrl_uncertain.uncertainty.UncertainStateSpace` is affine in δ,
``[A B; C D](δ) = S₀ + Σ δ_i S_i``.  Connecting it with other systems multiplies
system matrices; a product ``X(δ) M Y(δ)`` of two affine factors is

    X₀MY₀ + Σ_i δ_i (X_i M Y₀ + X₀ M Y_i) + Σ_{i,j} δ_i δ_j X_i M Y_j,

so it is affine **iff** every symmetric quadratic coefficient vanishes,
``X_i M Y_j + X_j M Y_i = 0`` for all ``i ≤ j`` (in particular ``X_i M Y_i = 0``).
:meth:`AffineMatrix.mul` checks every product exactly that way (entry-wise,
relative to ``|X| |M| |Y|``) and raises :class:`ValueError` naming the product
when the result is not affine. :mod:`.interconnect` builds series, parallel,
feedback and LFT connections from these pieces.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import control
import numpy as np

from ._registry import is_uncertain, uncertain_class

if TYPE_CHECKING:  # annotations only: uss.py imports this module
    from .uss import UncertainStateSpace

__all__ = [
    "AFFINE_RTOL",
    "AffineMatrix",
    "AffineSystem",
    "affine_block",
    "affine_eye",
    "affine_zeros",
    "as_operand",
    "check_dt",
    "finish",
    "lift",
    "names_union",
    "ranges_union",
    "result_class",
    "unique_labels",
]

#: relative tolerance on the quadratic coefficients of a product
AFFINE_RTOL = 1e-10


class AffineMatrix:
    """Affine matrix ``M(δ) = M₀ + Σ δ_i M_i``.

    Parameters
    ----------
    c : ndarray, shape (k + 1, p, q)
        ``c[0] = M₀`` and ``c[i] = M_i`` for the k parameters.
    """

    __slots__ = ("c",)

    def __init__(self, c: np.ndarray):
        self.c = np.asarray(c, dtype=float)

    @property
    def shape(self) -> tuple[int, int]:
        return self.c.shape[1], self.c.shape[2]

    @classmethod
    def const(cls, m, k: int) -> AffineMatrix:
        """A certain matrix over k parameters (``M_i = 0``).

        Parameters
        ----------
        m : array_like, shape (p, q)
            The matrix ``M₀``.
        k : int
            Number of parameters.

        Returns
        -------
        AffineMatrix
            ``m`` with zero coefficients.
        """
        m = np.atleast_2d(np.asarray(m, dtype=float))
        c = np.zeros((k + 1, *m.shape))
        c[0] = m
        return cls(c)

    def is_const(self) -> bool:
        """True when no coefficient ``M_i`` is nonzero.

        Returns
        -------
        bool
            Whether the matrix is certain.
        """
        return not np.any(self.c[1:])

    def __add__(self, other: AffineMatrix) -> AffineMatrix:
        return AffineMatrix(self.c + other.c)

    def __neg__(self) -> AffineMatrix:
        return AffineMatrix(-self.c)

    def __getitem__(self, idx) -> AffineMatrix:
        rows, cols = idx
        return AffineMatrix(self.c[:, rows, :][:, :, cols])

    def scale(self, s: float) -> AffineMatrix:
        """The matrix times a scalar.

        Parameters
        ----------
        s : float
            Factor.

        Returns
        -------
        AffineMatrix
            ``s M(δ)``.
        """
        return AffineMatrix(self.c * s)

    def mul(self, other: AffineMatrix, what: str) -> AffineMatrix:
        """Product ``self · other``, refused when it is not affine in δ.

        Parameters
        ----------
        other : AffineMatrix
            Right factor over the same parameters.
        what : str
            What the product is, for the error message.

        Returns
        -------
        AffineMatrix
            The product (its quadratic coefficients vanish).

        Raises
        ------
        ValueError
            If a symmetric quadratic coefficient ``X_i Y_j + X_j Y_i`` is nonzero
            (relative to ``|X| |Y|``, :data:`AFFINE_RTOL`).
        """
        x, y = self.c, other.c
        out = np.einsum("ipr,rq->ipq", x, y[0])
        out[1:] += np.einsum("pr,irq->ipq", x[0], y[1:])
        xu, yu = x[1:], y[1:]
        ux = np.flatnonzero(np.any(xu, axis=(1, 2)))
        uy = np.flatnonzero(np.any(yu, axis=(1, 2)))
        if ux.size and uy.size:
            quad = np.einsum("ipr,jrq->ijpq", xu[ux], yu[uy])
            # symmetric coefficient of δ_i δ_j: X_i Y_j + X_j Y_i
            full = np.zeros((x.shape[0] - 1, y.shape[0] - 1, *out.shape[1:]))
            full[np.ix_(ux, uy)] = quad
            sym = full + full.transpose(1, 0, 2, 3)
            scale = np.abs(x).sum(axis=0) @ np.abs(y).sum(axis=0)
            bad = np.abs(sym) > AFFINE_RTOL * scale[None, None] + 1e-300
            if np.any(bad):
                i, j, p, q = (int(v) for v in np.argwhere(bad)[0])
                raise ValueError(
                    f"{what}: the product is not affine in the uncertain parameters "
                    f"(coefficient of delta[{i}]*delta[{j}] in entry [{p}, {q}] is "
                    f"{sym[i, j, p, q]:.3g}); only one factor of each product may depend "
                    "on delta (see ctrl_uncertain.uncertainty.affine)"
                )
        return AffineMatrix(out)


def affine_block(rows: Sequence[Sequence[AffineMatrix]]) -> AffineMatrix:
    """Block matrix of affine matrices (as :func:`numpy.block`).

    Parameters
    ----------
    rows : sequence of sequence of AffineMatrix
        Block rows, over the same parameters.

    Returns
    -------
    AffineMatrix
        The assembled matrix.
    """
    return AffineMatrix(
        np.concatenate([np.concatenate([b.c for b in r], axis=2) for r in rows], axis=1)
    )


def affine_zeros(p: int, q: int, k: int) -> AffineMatrix:
    """The zero p x q matrix over k parameters.

    Parameters
    ----------
    p, q : int
        Shape.
    k : int
        Number of parameters.

    Returns
    -------
    AffineMatrix
        Zeros.
    """
    return AffineMatrix(np.zeros((k + 1, p, q)))


def affine_eye(p: int, k: int) -> AffineMatrix:
    """The p x p identity over k parameters.

    Parameters
    ----------
    p : int
        Size.
    k : int
        Number of parameters.

    Returns
    -------
    AffineMatrix
        The identity.
    """
    return AffineMatrix.const(np.eye(p), k)


class AffineSystem:
    """A system as four affine matrices over a common list of parameter names.

    Parameters
    ----------
    A, B, C, D : AffineMatrix
        System matrices.
    inputs, outputs : sequence of str
        Signal labels.
    dt : float, True or None
        Time base (python-control convention).
    """

    def __init__(
        self,
        A: AffineMatrix,
        B: AffineMatrix,
        C: AffineMatrix,
        D: AffineMatrix,
        inputs,
        outputs,
        dt,
    ):
        self.A, self.B, self.C, self.D = A, B, C, D
        self.inputs, self.outputs, self.dt = list(inputs), list(outputs), dt

    @property
    def dims(self) -> tuple[int, int, int]:
        return self.A.shape[0], self.C.shape[0], self.B.shape[1]


def as_operand(sys, name: str):
    """Check an interconnection operand; certain systems become state space.

    Parameters
    ----------
    sys : UncertainStateSpace, control.StateSpace or control.TransferFunction
        Operand.
    name : str
        Argument name for messages.

    Returns
    -------
    UncertainStateSpace or control.StateSpace
        The operand.

    Raises
    ------
    ValueError
        For another type, or non-finite matrices.
    """
    if is_uncertain(sys):
        return sys
    if isinstance(sys, (control.StateSpace, control.TransferFunction)):
        ss = control.ss(sys)
        for label in ("A", "B", "C", "D"):
            if not np.all(np.isfinite(getattr(ss, label))):
                raise ValueError(f"{name}: matrix {label} has non-finite entries")
        return ss
    raise ValueError(
        f"{name}: expected an UncertainStateSpace, control.StateSpace or "
        f"control.TransferFunction, got {type(sys).__name__}"
    )


def names_union(*ops) -> tuple[str, ...]:
    """Parameter names of the uncertain operands, in order of first appearance.

    Parameters
    ----------
    *ops : UncertainStateSpace or control.StateSpace
        Operands (certain ones contribute nothing).

    Returns
    -------
    tuple of str
        The union of their names.
    """
    names: list[str] = []
    for op in ops:
        if is_uncertain(op):
            names.extend(nm for nm in op.names if nm not in names)
    return tuple(names)


def result_class(*ops) -> type:
    """Class of an interconnection's result: that of the first uncertain operand.

    Parameters
    ----------
    *ops : UncertainStateSpace or control.StateSpace
        Operands.

    Returns
    -------
    type
        ``type(op)`` of the first uncertain operand, else the registered
        ``UncertainStateSpace``.
    """
    for op in ops:
        if is_uncertain(op):
            return type(op)
    return uncertain_class()


def ranges_union(*ops) -> dict[str, tuple[float, float]]:
    """Physical ranges of the uncertain operands' parameters, by name.

    Parameters
    ----------
    *ops : UncertainStateSpace or control.StateSpace
        Operands (certain ones contribute nothing).

    Returns
    -------
    dict
        ``{name: (lo, hi)}`` (the first operand that has a range for a name wins).
    """
    out: dict[str, tuple[float, float]] = {}
    for op in ops:
        if is_uncertain(op):
            for name, rng in op.ranges.items():
                out.setdefault(name, rng)
    return out


def lift(op, names: tuple[str, ...]) -> AffineSystem:
    """An operand as an affine system over ``names`` (parameters matched by name).

    Parameters
    ----------
    op : UncertainStateSpace or control.StateSpace
        Operand.
    names : tuple of str
        Parameters of the result (a superset of ``op``'s).

    Returns
    -------
    AffineSystem
        ``op`` with zero coefficients for the parameters it does not depend on.
    """
    k = len(names)
    if is_uncertain(op):
        nom = op.nominal
        n = nom.nstates
        S = np.zeros((k + 1, *op.basis.shape[1:]))
        S[0] = np.block([[nom.A, nom.B], [nom.C, nom.D]])
        for i, nm in enumerate(op.names):
            S[names.index(nm) + 1] = op.basis[i]
        full = AffineMatrix(S)
        rows, cols = S.shape[1], S.shape[2]
        A, B = full[slice(0, n), slice(0, n)], full[slice(0, n), slice(n, cols)]
        C, D = full[slice(n, rows), slice(0, n)], full[slice(n, rows), slice(n, cols)]
    else:
        nom = op
        A, B, C, D = (AffineMatrix.const(np.asarray(getattr(op, m), float), k) for m in "ABCD")
        n = op.nstates
        A.c = A.c.reshape(k + 1, n, n)
        B.c = B.c.reshape(k + 1, n, op.ninputs)
        C.c = C.c.reshape(k + 1, op.noutputs, n)
        D.c = D.c.reshape(k + 1, op.noutputs, op.ninputs)
    return AffineSystem(A, B, C, D, nom.input_labels, nom.output_labels, nom.dt)


def check_dt(a: AffineSystem, b: AffineSystem, what: str) -> None:
    """Refuse to connect systems with different time bases.

    Parameters
    ----------
    a, b : AffineSystem
        Operands.
    what : str
        The interconnection, for the message.

    Raises
    ------
    ValueError
        If both time bases are set and differ.
    """
    if a.dt != b.dt and not (a.dt is None or b.dt is None):
        raise ValueError(f"{what}: time bases differ (dt = {a.dt} and {b.dt})")


def unique_labels(labels: Sequence[str], prefix: str) -> list[str]:
    """The labels, or ``prefix[i]`` for all when they repeat.

    Parameters
    ----------
    labels : sequence of str
        Signal labels.
    prefix : str
        Prefix of generated labels.

    Returns
    -------
    list of str
        Unique labels.
    """
    labels = list(labels)
    if len(set(labels)) == len(labels):
        return labels
    return [f"{prefix}[{i}]" for i in range(len(labels))]


def finish(
    s: AffineSystem, names: tuple[str, ...], cls: type | None = None, ranges=None
) -> UncertainStateSpace:
    """The affine system as an :class:`UncertainStateSpace`.

    Parameters
    ----------
    s : AffineSystem
        Result of an interconnection.
    names : tuple of str
        Its parameter names.
    cls : type, optional
        Class of the result (a subclass of ``UncertainStateSpace``); default the
        registered ``UncertainStateSpace`` (:mod:`._registry`).
    ranges : mapping, optional
        Physical ranges of the parameters by name (see :func:`ranges_union`).

    Returns
    -------
    UncertainStateSpace
        ``cls(nominal, basis, names)``.
    """
    n, ny, nu = s.dims
    S = affine_block([[s.A, s.B], [s.C, s.D]]).c
    nominal = control.StateSpace(
        S[0, :n, :n],
        S[0, :n, n:],
        S[0, n:, :n],
        S[0, n:, n:],
        s.dt if s.dt is not None else 0,
        inputs=unique_labels(s.inputs, "u"),
        outputs=unique_labels(s.outputs, "y"),
    )
    cls = uncertain_class() if cls is None else cls
    ranges = {nm: r for nm, r in (ranges or {}).items() if nm in names}
    return cls(nominal, list(S[1:]), names=names, ranges=ranges)
