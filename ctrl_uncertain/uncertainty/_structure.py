"""Packed realisations ``[A B; C D]``: private helpers of :mod:`.uss`.

Packing and unpacking a ``control.StateSpace``, naming an entry, stacking a batch of
plants with a check that they share one structure (sizes, time base, structural zero
pattern: the precondition of ``UncertainStateSpace.from_models``), ``ureal``-like ranges
to an affine basis, the least-squares δ of a realisation, and the check that a
characterised box holds no open-loop unstable plant when no model is unstable.
"""

from __future__ import annotations

import itertools
import warnings
from collections.abc import Mapping

import control
import numpy as np

from .._validation import as_finite_array, check_statespace
from ..linalg import is_discrete


def _pack(sys) -> np.ndarray:
    """``[A B; C D]`` of a state-space system as one float array."""
    return np.block([[sys.A, sys.B], [sys.C, sys.D]]).astype(float)


def _unpack(S: np.ndarray, n: int, like, name: str | None = None) -> control.StateSpace:
    """``control.StateSpace`` from ``[A B; C D]`` with the time base and labels of ``like``."""
    kwargs = {} if name is None else {"name": name}
    return control.StateSpace(
        S[:n, :n],
        S[:n, n:],
        S[n:, :n],
        S[n:, n:],
        like.dt,
        inputs=list(like.input_labels),
        outputs=list(like.output_labels),
        **kwargs,
    )


def _entry_label(r: int, c: int, n: int) -> str:
    """Name the entry (r, c) of ``[A B; C D]`` as e.g. ``"B[4, 1]"``."""
    mat = ("A" if c < n else "B") if r < n else ("C" if c < n else "D")
    return f"{mat}[{r if r < n else r - n}, {c if c < n else c - n}]"


def _stack_realizations(models: list) -> tuple[np.ndarray, np.ndarray]:
    """Stack ``[A B; C D]`` of ``models``; check sizes, time base and zero pattern.

    Returns the stack (P, n + ny, n + nu) and the structural zero mask of models[0];
    raises ValueError naming the first model and entry that differ.
    """
    if len(models) < 2:
        raise ValueError(f"models: need at least two plants, got {len(models)}")
    ref = check_statespace(models[0], "models[0]")
    dims = (ref.nstates, ref.ninputs, ref.noutputs)
    n = ref.nstates
    for p, sys in enumerate(models[1:], start=1):
        check_statespace(sys, f"models[{p}]")
        d = (sys.nstates, sys.ninputs, sys.noutputs)
        if d != dims:
            raise ValueError(
                f"models[{p}]: (states, inputs, outputs) = {d} differs from models[0] {dims}"
            )
        if sys.dt != ref.dt:
            raise ValueError(f"models[{p}]: dt = {sys.dt} differs from models[0] dt = {ref.dt}")
    S = np.stack([_pack(m) for m in models])
    zero0 = S[0] == 0.0
    for p in range(1, len(models)):
        diff = (S[p] == 0.0) != zero0
        if diff.any():
            r, c = (int(i) for i in np.argwhere(diff)[0])
            label = _entry_label(r, c, n)
            if zero0[r, c]:
                msg = f"models[{p}]: {label} is {S[p, r, c]:.3g} where models[0] has 0"
            else:
                msg = f"models[{p}]: {label} is zero where models[0] has {S[0, r, c]:.3g}"
            raise ValueError(msg + " (structural zero patterns must agree)")
    return S, zero0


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


def _ranges_to_affine(
    S0: np.ndarray, n: int, ranges, recentre: bool = False
) -> tuple[np.ndarray, list, list, list]:
    """``{(matrix, i, j): (lo, hi)}`` → (S0 with midpoints, rank-one basis, names, ranges).

    The nominal value of each entry must be the centre of its range unless ``recentre``
    (then the centre replaces it): ``q = centre + half · δ`` with ``|δ| ≤ 1`` has its
    nominal (δ = 0) at the centre, so an off-centre nominal cannot be kept affinely.
    """
    S0 = S0.copy()
    offsets = {"A": (0, 0), "B": (0, n), "C": (n, 0), "D": (n, n)}
    p, q = S0.shape
    shapes = {"A": (n, n), "B": (n, q - n), "C": (p - n, n), "D": (p - n, q - n)}
    basis, names, bounds, seen = [], [], [], set()
    if not isinstance(ranges, Mapping) or not ranges:
        raise ValueError("ranges: expected a non-empty mapping {(matrix, i, j): (lo, hi)}")
    for key, rng in ranges.items():
        if (
            not isinstance(key, tuple)
            or len(key) != 3
            or key[0] not in offsets
            or not all(isinstance(v, (int, np.integer)) for v in key[1:])
        ):
            raise ValueError(f"ranges: key {key!r} is not (matrix in 'ABCD', int, int)")
        mat, i, j = key[0], int(key[1]), int(key[2])
        if not (0 <= i < shapes[mat][0] and 0 <= j < shapes[mat][1]):
            raise ValueError(f"ranges: {mat}[{i}, {j}] is outside {mat} of shape {shapes[mat]}")
        if (mat, i, j) in seen:
            raise ValueError(f"ranges: {mat}[{i}, {j}] listed twice")
        seen.add((mat, i, j))
        lohi = as_finite_array(rng, f"ranges[{key!r}]", ndim=1)
        if lohi.size != 2 or not lohi[0] < lohi[1]:
            raise ValueError(f"ranges[{key!r}]: expected (lo, hi) with lo < hi, got {rng!r}")
        lo, hi = float(lohi[0]), float(lohi[1])
        r, c = offsets[mat][0] + i, offsets[mat][1] + j
        if not lo <= S0[r, c] <= hi:
            raise ValueError(
                f"ranges[{key!r}]: nominal value {S0[r, c]:.6g} lies outside [{lo}, {hi}]"
            )
        centre = 0.5 * (hi + lo)
        if not recentre and abs(S0[r, c] - centre) > 1e-9 * max(abs(lo), abs(hi)):
            raise ValueError(
                f"ranges[{key!r}]: nominal value {S0[r, c]:.6g} is not the centre "
                f"{centre:.6g} of [{lo:.6g}, {hi:.6g}]; an affine parameter "
                "centre + half * delta, |delta| <= 1, has its nominal (delta = 0) at the "
                "centre. Give a range centred on the nominal, or pass recentre=True to "
                "use the centre as the nominal"
            )
        # eq. 36 for one parameter: q = (hi + lo)/2 + (hi - lo)/2 δ
        S0[r, c] = centre
        Si = np.zeros_like(S0)
        Si[r, c] = 0.5 * (hi - lo)
        basis.append(Si)
        names.append(f"{mat}_{i}_{j}")
        bounds.append((lo, hi))
    return S0, basis, names, bounds


def _fit_affine(S0: np.ndarray, basis: np.ndarray, S: np.ndarray, n: int):
    """Least-squares δ of ``S0 + Σ δ_i basis[i] ≈ S`` with per-entry scaling.

    Entries are divided by ``max(|S0|, Σ_i |S_i|)`` (structural zeros by the largest
    scale of their matrix A, B, C or D); returns (δ, largest scaled residual).
    """
    scale = np.maximum(np.abs(S0), np.abs(basis).sum(axis=0))
    for rows in (slice(0, n), slice(n, None)):
        for cols in (slice(0, n), slice(n, None)):
            block = scale[rows, cols]
            block[block == 0] = block.max() if block.size and block.max() > 0 else 1.0
    target = ((S - S0) / scale).ravel()
    k = basis.shape[0]
    design = (basis / scale).reshape(k, -1).T
    delta = np.linalg.lstsq(design, target, rcond=None)[0] if k else np.zeros(0)
    resid = target - design @ delta
    return delta, float(np.max(np.abs(resid))) if resid.size else 0.0


def _check_ranges(ranges, names: tuple[str, ...]) -> dict[str, tuple[float, float]]:
    """Validate ``{name: (lo, hi)}`` against the parameter names; ``None`` is empty."""
    if ranges is None:
        return {}
    if not isinstance(ranges, Mapping):
        raise ValueError(f"ranges: expected a mapping {{name: (lo, hi)}}, got {ranges!r}")
    out = {}
    for name, rng in ranges.items():
        if name not in names:
            raise ValueError(f"ranges: {name!r} is not a parameter name {names}")
        lohi = as_finite_array(rng, f"ranges[{name!r}]", ndim=1)
        if lohi.size != 2 or not lohi[0] < lohi[1]:
            raise ValueError(f"ranges[{name!r}]: expected (lo, hi) with lo < hi, got {rng!r}")
        out[name] = (float(lohi[0]), float(lohi[1]))
    return out


def _substitution(uss, values, by_name, physical: bool, allow_outside: bool) -> np.ndarray:
    """δ of ``uss.substitute``: named values (normalised or physical), the others 0."""
    given = dict(values or {})
    overlap = set(given) & set(by_name)
    if overlap:
        raise ValueError(f"values: {sorted(overlap)} given both in the mapping and by keyword")
    given.update(by_name)
    unknown = sorted(set(given) - set(uss.names))
    if unknown:
        raise ValueError(f"{unknown[0]}: not a parameter of the model (names {uss.names})")
    delta = np.zeros(uss.n_params)
    for name, value in given.items():
        v = float(as_finite_array(value, name, ndim=0))
        i = uss.names.index(name)
        if not physical:
            delta[i] = v
            continue
        if name not in uss.ranges:
            raise ValueError(
                f"{name}: has no physical range (a direction of variation of several "
                "entries, e.g. from from_models, has no single physical value); give its "
                "normalised value without physical=True"
            )
        lo, hi = uss.ranges[name]
        if not allow_outside and not lo <= v <= hi:
            raise ValueError(f"{name}: {v:.6g} lies outside its range [{lo:.6g}, {hi:.6g}]")
        delta[i] = (v - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
    if not allow_outside and delta.size and np.max(np.abs(delta)) > 1.0 + 1e-12:
        i = int(np.argmax(np.abs(delta)))
        raise ValueError(
            f"{uss.names[i]}: |delta| = {abs(delta[i]):.6g} > 1 lies outside the "
            "uncertainty box; pass allow_outside=True to evaluate anyway"
        )
    return delta


def _corner_deltas(k: int) -> np.ndarray:
    """The ``2^k`` corners of the box, :func:`itertools.product` order of ``(−1, +1)``."""
    return np.array(list(itertools.product((-1.0, 1.0), repeat=k))).reshape(-1, k)


def _unstable_share(A: np.ndarray, discrete: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per stacked ``A``: unstable?, and the frequency (rad/s·T for discrete) of the
    worst pole; marginal poles (the rigid body at s = 0) count as stable."""
    ev = np.linalg.eigvals(A)
    if discrete:
        growth = np.abs(ev) - 1.0
        tol = 1e-9
    else:
        growth = ev.real
        tol = 1e-6 * np.maximum(np.abs(ev), 1.0)
    worst = np.argmax(growth - tol, axis=-1)
    rows = np.arange(ev.shape[0])
    return np.any(growth > tol, axis=-1), np.abs(np.angle(ev) if discrete else ev)[rows, worst]


def _warn_unstable_box(uss, models, stacklevel: int = 3) -> None:
    """Warn when the box holds open-loop unstable plants although every model is stable.

    A characterisation spans the plants' variation by a box (eq. 36, 44–46); its corners
    combine the directions of variation, and a lightly damped mode's ``−2ζωn`` entry can
    cross zero there: a robust design over that box must then stabilise plants no drive
    is.  Checked on the vertices (``2^k ≤ 64``) and 256 uniform samples (seed 0).
    """
    n, k = uss.nominal.nstates, uss.n_params
    discrete = is_discrete(uss.nominal)
    A_models = np.stack([np.asarray(m.A, float) for m in models])
    if n == 0 or k == 0 or np.any(_unstable_share(A_models, discrete)[0]):
        return
    rng = np.random.default_rng(0)
    deltas = rng.uniform(-1.0, 1.0, size=(256, k))
    if k <= 6:
        deltas = np.vstack([_corner_deltas(k), deltas])
    bad, freq = _unstable_share(uss.matrices(deltas)[:, :n, :n], discrete)
    if np.any(bad):
        unit = "rad/sample" if discrete else "Hz"
        f = freq[bad] if discrete else freq[bad] / (2.0 * np.pi)
        warnings.warn(
            f"from_models: {int(bad.sum())} of {deltas.shape[0]} points of the box (vertices "
            f"and samples) are open-loop unstable although every model is stable (poles near "
            f"{np.median(f):.4g} {unit}): a robust design over this box cannot succeed; "
            "export nuisance terms as 'certain', or choose n_params by the cost curve",
            stacklevel=stacklevel,
        )


def _isolated_blocks(mask: np.ndarray) -> list[tuple[int, int]]:
    """``(start, size)`` of the 1×1 and 2×2 diagonal blocks of ``A``'s structural pattern
    that couple to no other state (their eigenvalues are eigenvalues of ``A``)."""
    n, out, i = mask.shape[0], [], 0
    while i < n:
        for size in (1, 2):
            j = i + size
            if j <= n and not (mask[i:j, :i].any() or mask[i:j, j:].any()
                               or mask[:i, i:j].any() or mask[j:, i:j].any()):  # fmt: skip
                out.append((i, size))
                i = j
                break
        else:
            i += 1
    return out


def _keep_blocks_stable(S0, basis, S, n: int) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Contract the box's entries that cross the stability boundary of their mode.

    A continuous modal block ``[[0, 1], [−ωn², −2ζωn]]`` that couples to no other state
    is stable iff both entries of its second row are negative, and a 1×1 block iff its
    entry is: linear conditions, so over the box ``|δ|∞ ≤ 1`` each entry's largest value
    is ``S₀ₑ + Σᵢ |Sᵢₑ|``. The reduced box (eq. 46) can reach past zero there although
    every plant is stable (it spans the directions of variation jointly, not each
    entry), and a robust design over it cannot exist. Such an entry's affine map is
    contracted so that its range ends at the plants' own extreme (eq. 36's bound on that
    side) and keeps its other end: ``q ← c + s (q − S₀ₑ)`` over the same δ. Every other
    entry, and the entry's correlation with them, is unchanged.
    """
    A0, Ab, A = S0[:n, :n], basis[:, :n, :n], S[:, :n, :n]
    mask = np.any(A != 0.0, axis=0)
    entries = []
    for i, size in _isolated_blocks(mask):
        if size == 1:
            entries.append((i, i))
        elif np.all(A[:, i, i] == 0.0) and np.all(A[:, i, i + 1] == 1.0):  # companion
            entries += [(i + 1, i), (i + 1, i + 1)]
    S0, basis, labels = S0.copy(), basis.copy(), []
    for r, c in entries:
        radius = np.abs(Ab[:, r, c]).sum()
        lo, hi, top = A0[r, c] - radius, A0[r, c] + radius, A[:, r, c].max()
        if radius == 0.0 or hi < 0.0 or top >= 0.0 or top <= lo:
            continue  # stable over the box, fixed, or no plant-side bound to keep
        scale = (top - lo) / (hi - lo)
        S0[r, c] = 0.5 * (top + lo)
        basis[:, r, c] *= scale
        labels.append(f"{_entry_label(r, c, n)} ({lo:.4g} … {hi:.4g} → {top:.4g})")
    return S0, basis, labels
