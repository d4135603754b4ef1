"""Peer modal estimators for ``modal_accuracy.py``: sdypy-EMA LSCF + LSFD, scikit-rf VF.

Every ``run_*`` returns a :class:`MethodResult`: per listed mode, arrays over plants of ωn
(rad/s), ζ and the modal constants b0 (P, ny, nu) of ``b0 / (s² + 2ζωn s + ωn²)`` (rigid:
``b0 / s²``, ωn = ζ = 0). A mode with no pole in its band on a plant is NaN there.

Both peers return the partial-fraction form ``r/(s - λ) + conj(r)/(s - conj(λ))``, which is
``(2 Re(r) s - 2 Re(r conj(λ))) / (s² + 2ζωn s + ωn²)``: b0 = -2 Re(r conj(λ)) is the
constant numerator term; the s-term (zero for a proportional mode) is dropped.
:func:`check_mappings` verifies this on noise-free data.
"""

from __future__ import annotations

import contextlib
import io
import time
import warnings
from dataclasses import dataclass, field

import numpy as np

_TWO_PI = 2.0 * np.pi


@dataclass
class MethodResult:
    """Estimates of one method on one batch (``modes[name] = {"wn", "zeta", "b0"}``)."""

    method: str
    modes: dict = field(default_factory=dict)
    elapsed: float = float("nan")
    error: str | None = None
    notes: list = field(default_factory=list)


def empty_modes(modes, n_plants, ny, nu):
    """NaN-filled result arrays for every mode spec."""
    return {
        m.name: {
            "wn": np.full(n_plants, np.nan),
            "zeta": np.full(n_plants, np.nan),
            "b0": np.full((n_plants, ny, nu), np.nan),
        }
        for m in modes
    }


def pole_to_wn_zeta(lam):
    """ωn = |λ|, ζ = -Re(λ)/|λ|."""
    wn = np.abs(lam)
    return wn, -np.real(lam) / wn


def residue_to_b0(r, lam):
    """Modal constant b0 of the pair ``r/(s-λ) + conj(r)/(s-conj(λ))``: -2 Re(r conj(λ))."""
    return -2.0 * np.real(np.asarray(r) * np.conj(lam))


def _pick(poles, band, target=None):
    """Index of the pole (Im > 0, Re < 0) with |λ| in ``band`` nearest ``target`` (default
    the band centre), or None."""
    lo, hi = band
    target = 0.5 * (lo + hi) if target is None else target
    wn = np.abs(poles)
    ok = (poles.imag > 0) & (poles.real < 0) & (wn >= lo) & (wn <= hi)
    if not ok.any():
        return None
    return int(np.flatnonzero(ok)[np.argmin(np.abs(wn[ok] - target))])


def _peak_of(batch, p, mode):
    """Frequency of the highest measured magnitude of plant p in the mode's band."""
    inside = (batch.omega >= mode.band[0]) & (batch.omega <= mode.band[1])
    mags = [np.abs(batch.frf[p][batch.channel_index(*ch)][inside]) for ch in mode.channels]
    strongest = max(mags, key=np.max)
    return float(batch.omega[inside][np.argmax(strongest)])


def _channels(batch):
    return [(i, j) for i in range(batch.frf.shape[1]) for j in range(batch.frf.shape[2])]


def _store(out, m, p, chans, lam, b0_all, batch):
    """Store one mode's pole and its b0 on the spec's channels (0 elsewhere)."""
    out[m.name]["wn"][p], out[m.name]["zeta"][p] = (
        pole_to_wn_zeta(lam) if lam is not None else (0.0, 0.0)
    )
    b0 = np.zeros(batch.frf.shape[1:3])
    for i, j in (batch.channel_index(*ch) for ch in m.channels):
        b0[i, j] = b0_all[chans.index((i, j))]
    out[m.name]["b0"][p] = b0


def run_lscf(batch, modes, *, select="order", order=40):
    """sdypy-EMA: LSCF poles (all channels, common denominator) + LSFD constants per plant.

    ``select="stab"``: the tool's ``select_closest_poles`` (stabilisation chart) at the band
    centres; ``select="order"``: at the highest order, the pole in the band nearest its
    centre. LSCF maps the grid index to frequency from 0 Hz; the batch grid starts off a
    multiple of its step (100 Hz, step 4.976 Hz), which biases ωn by up to 1e-3 even without
    noise, so the tool is given the grid shifted down onto multiples of the step and the
    poles are shifted back. LSFD (the module function, with lower and upper residuals) then
    runs on the true grid. Rigid mode: b0 = Re(lower residual), the LR/(jω)² term.
    """
    from sdypy import EMA
    from sdypy.EMA.EMA import LSFD

    f = batch.omega / _TWO_PI
    df = (f[-1] - f[0]) / (f.size - 1)
    if not np.allclose(np.diff(f), df, rtol=1e-6, atol=0):
        raise ValueError("batch.omega: LSCF needs a uniform frequency grid")
    shift = f[0] - np.floor(f[0] / df) * df + 1e-9 * df  # f[0] - shift: a multiple of df
    fs = f - shift
    chans = _channels(batch)
    out = empty_modes(modes, batch.frf.shape[0], *batch.frf.shape[1:3])
    resonant = [m for m in modes if m.kind != "rigid"]
    centres_hz = [0.5 * sum(m.band) / _TWO_PI for m in resonant]
    t0 = time.perf_counter()
    for p in range(batch.frf.shape[0]):
        frf = np.stack([batch.frf[p, i, j] for i, j in chans])
        with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()):
            warnings.simplefilter("ignore")  # "upper outside range" clamping, tqdm
            model = EMA.Model(frf, fs, lower=fs[0], upper=fs[-1] + df, pol_order_high=order,
                              frf_form="receptance")  # fmt: skip
            model.get_poles(method="lscf", show_progress=False)
            jshift = 1j * _TWO_PI * shift  # back to the true axis, conjugates mirrored
            model.all_poles = [q + jshift * np.sign(q.imag) for q in model.all_poles]
            if select == "stab":
                model.select_closest_poles(centres_hz)
                picks = [model.all_poles[a][b] for a, b in model.pole_ind]
            else:
                last = np.asarray(model.all_poles[-1])
                picks = [None if (k := _pick(last, m.band)) is None else last[k] for m in resonant]
            inband = [lam is not None and m.band[0] <= abs(lam) <= m.band[1]
                      for m, lam in zip(resonant, picks, strict=True)]  # fmt: skip
            found = [lam for lam, ok in zip(picks, inband, strict=True) if ok]
            a, _, lr, _ = LSFD(np.array(found), frf, f, True, True, 0, f.size, "receptance")
        k = 0
        for m, lam, ok in zip(resonant, picks, inband, strict=True):
            if ok:  # else NaN stays: no pole in the band is a miss, not a zero
                _store(out, m, p, chans, lam, residue_to_b0(a[:, k], lam), batch)
                k += 1
        for m in (m for m in modes if m.kind == "rigid"):
            _store(out, m, p, chans, None, np.real(lr), batch)
    res = MethodResult(f"sdypy-EMA LSCF({order})+LSFD, {select}", out, time.perf_counter() - t0)
    _note_misses(res, resonant)
    return res


def _note_misses(res, modes):
    for m in modes:
        bad = np.isnan(res.modes[m.name]["wn"])
        if bad.any():
            res.modes[m.name]["b0"][bad] = np.nan
            res.notes.append(f"{m.name}: no pole in band on {bad.sum()}/{bad.size} plants")


def run_vectorfit(batch, modes, *, n_real=1, n_cmplx=14):
    """scikit-rf VectorFitting of every channel at once (common poles), per plant.

    The channels fill a square S-matrix cyclically (1x2 -> [[vcm, pzt], [pzt, vcm]]: each
    response twice, so equal weight); frequency in Hz, default weights and iteration limit.
    Each resonant mode takes the complex pole in its band nearest the band centre. VF has
    no b0/s² term: the rigid b0 is the least-squares fit of b0/(jω)² over the rigid band to
    the sum of the terms whose |pole| lies below the band's top.
    """
    import skrf
    from skrf.vectorFitting import VectorFitting

    f = batch.omega / _TWO_PI
    chans = _channels(batch)
    n_ports = int(np.ceil(np.sqrt(len(chans))))
    out = empty_modes(modes, batch.frf.shape[0], *batch.frf.shape[1:3])
    resonant = [m for m in modes if m.kind != "rigid"]
    not_converged = 0
    t0 = time.perf_counter()
    for p in range(batch.frf.shape[0]):
        resp = [batch.frf[p, i, j] for i, j in chans]
        s = np.stack([resp[k % len(resp)] for k in range(n_ports**2)], axis=-1)
        net = skrf.Network(frequency=skrf.Frequency.from_f(f, unit="hz"),
                           s=s.reshape(f.size, n_ports, n_ports))  # fmt: skip
        vf = VectorFitting(net)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            vf.vector_fit(n_poles_real=n_real, n_poles_cmplx=n_cmplx)
        not_converged += any("did not converge" in str(w.message) for w in caught)
        poles, r = np.asarray(vf.poles), np.asarray(vf.residues)[: len(chans)]
        for m in resonant:
            k = _pick(poles, m.band)
            if k is not None:
                _store(out, m, p, chans, poles[k], residue_to_b0(r[:, k], poles[k]), batch)
        for m in (m for m in modes if m.kind == "rigid"):
            w = batch.omega[(batch.omega >= m.band[0]) & (batch.omega <= m.band[1])]
            sj = 1j * w[:, None]
            low = np.abs(poles) < m.band[1]
            pl, rl = poles[low], r[:, low]
            cplx = (pl.imag != 0).astype(float)
            g = (
                rl[None] / (sj - pl)[:, None, :]
                + cplx * np.conj(rl)[None] / (sj - np.conj(pl))[:, None, :]
            )
            g = g.sum(axis=-1)  # (L_band, channels)
            b0 = -np.sum(g.real / w[:, None] ** 2, axis=0) / np.sum(w**-4)
            _store(out, m, p, chans, None, b0, batch)
    res = MethodResult(f"scikit-rf VF {n_real}r+{n_cmplx}c", out, time.perf_counter() - t0)
    if not_converged:
        res.notes.append(f"VF pole relocation hit the iteration limit on {not_converged} plants")
    _note_misses(res, resonant)
    return res


def check_mappings(batch_fn, modes_fn):
    """Noise-free residue→b0 checks; returns lines of max relative errors.

    1. analytic: r = b0 / (λ - conj(λ)) maps back to b0;
    2. noise-free data holding only the listed modes and the feedthrough (for VF without
       the rigid mode, which its form cannot hold), where each peer's model holds the data
       exactly (VF: one complex pole per mode), so any error left is the mapping's.
    """
    lines = []
    lam = complex(-0.02 * 4e4, 4e4 * np.sqrt(1 - 0.02**2))
    err = abs(residue_to_b0(3e8 / (lam - np.conj(lam)), lam) / 3e8 - 1)
    lines.append(f"analytic residue->b0: {err:.1e}")
    for name, fn, drop_rigid in (("sdypy LSCF+LSFD", run_lscf, False),
                                 ("scikit-rf VF", run_vectorfit, True)):  # fmt: skip
        batch, truth = batch_fn(drop_rigid)
        modes = modes_fn(batch, truth)
        kw = {} if fn is run_lscf else {"n_real": 0, "n_cmplx": len(modes)}  # exact order
        res = fn(batch, modes, **kw)
        lines.append(f"{name} ({res.method}): " + summarize_check(res, truth))
    return lines


def summarize_check(res, truth):
    """'wn a, zeta b, b0 c' max relative errors of ``res`` against ``truth``."""
    e = {"wn": 0.0, "zeta": 0.0, "b0": 0.0}
    for name, est in res.modes.items():
        for p, plant in enumerate(truth.plants):
            tm = plant.mode(name)
            if tm.wn > 0:
                e["wn"] = max(e["wn"], abs(est["wn"][p] / tm.wn - 1))
                e["zeta"] = max(e["zeta"], abs(est["zeta"][p] / tm.zeta - 1))
            nz = tm.residues != 0
            e["b0"] = max(e["b0"], np.max(np.abs(est["b0"][p][nz] / tm.residues[nz] - 1)))
    return ", ".join(f"{k} {v:.1e}" for k, v in e.items())


def run_lscf_orders(batch, modes, orders):
    """sdypy-EMA LSCF poles at every order in ``orders`` + LSFD, the grid as measured.

    The tool is given the data as a user would: the measured grid unchanged (no shift
    onto multiples of the step), lower and upper at its ends, receptance form. Per
    plant LSCF runs once to the highest order (it returns the poles of every order on
    the way); per order, each resonant mode takes the stable pole in its band nearest
    the band centre, and LSFD (lower and upper residuals) gives the modal constants.
    Rigid-body b0: Re(lower residual).

    Returns
    -------
    results : dict
        order → :class:`MethodResult`.
    seconds : float
        Per plant: LSCF to the highest order plus one LSFD.
    """
    from sdypy import EMA
    from sdypy.EMA.EMA import LSFD

    f = batch.omega / _TWO_PI
    chans = _channels(batch)
    n_pl = batch.frf.shape[0]
    resonant = [m for m in modes if m.kind != "rigid"]
    out = {o: empty_modes(modes, n_pl, *batch.frf.shape[1:3]) for o in orders}
    elapsed = 0.0
    for p in range(n_pl):
        frf = np.stack([batch.frf[p, i, j] for i, j in chans])
        with warnings.catch_warnings(), contextlib.redirect_stderr(io.StringIO()):
            warnings.simplefilter("ignore")
            t0 = time.perf_counter()
            model = EMA.Model(frf, f, lower=f[0], upper=f[-1], pol_order_high=max(orders),
                              frf_form="receptance")  # fmt: skip
            model.get_poles(method="lscf", show_progress=False)
            elapsed += time.perf_counter() - t0
            peaks = [_peak_of(batch, p, m) for m in resonant]
            for n, order in enumerate(orders):
                poles = np.asarray(model.all_poles[order - 1])
                picks = [None if (k := _pick(poles, m.band, w)) is None else poles[k]
                         for m, w in zip(resonant, peaks, strict=True)]  # fmt: skip
                found = [lam for lam in picks if lam is not None]
                t0 = time.perf_counter()
                a, _, lr, _ = LSFD(np.array(found), frf, f, True, True, 0, f.size, "receptance")
                if n == 0:
                    elapsed += time.perf_counter() - t0
                k = 0
                for m, lam in zip(resonant, picks, strict=True):
                    if lam is not None:
                        _store(out[order], m, p, chans, lam, residue_to_b0(a[:, k], lam), batch)
                        k += 1
                for m in (m for m in modes if m.kind == "rigid"):
                    _store(out[order], m, p, chans, None, np.real(lr), batch)
    results = {o: MethodResult(f"sdypy-EMA LSCF({o})+LSFD", out[o]) for o in orders}
    for r in results.values():
        _note_misses(r, resonant)
    return results, elapsed / n_pl
