"""Mode-list suggestion: a first draft of the mode table from the data (paper §II.B, §III.A).

:func:`suggest_modes` finds the resonances of a batch (peaks of the plant-averaged
magnitude, each plant's own peak near it), proposes a band per mode that holds every
plant's peak (``notes/findings.md``, "Across a batch"), groups channels that show the same
mode for data fusion, and adds a rigid-body mode where the low-frequency slope is
-40 dB/decade. The result is a list of :class:`~ctrl_uncertain.modal.spec.ModeSpec` for the
designer to edit, save with :func:`~ctrl_uncertain.modal.spec.save_modes` and check with
:func:`~ctrl_uncertain.modal.spec.check_modes`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.signal import find_peaks

from .._validation import check_positive_int
from ..data.frf import FRFBatch
from .spec import ModeSpec, _check_batch, _is_number, _seq

__all__ = ["suggest_modes"]

_SMOOTH = 0.003  # relative width of the light moving-average smoothing (log frequency)
_WINDOW = 0.15  # prominence is measured against the trend within ±15 % of the peak
_HALF_WIDTHS = 2.0  # a plant's band: its peak ± this many half-power half-widths
_SECONDARY = 1.0 / 3.0  # fraction of `prominence` confirming a mode in another channel
_BASES = ("left_bases", "right_bases", "prominences")


def _log_curves(batch: FRFBatch, chans) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dB magnitudes ``(P, C, L)``, and the same lightly smoothed on an even log-ω grid ``u``
    about as fine as the data's finest step (at most 4x as many points)."""
    logw = np.log(batch.omega)
    n = np.clip(np.ceil((logw[-1] - logw[0]) / np.diff(logw).min()) + 1, logw.size, 4 * logw.size)
    u = np.linspace(logw[0], logw[-1], int(n))
    mag = np.abs(np.stack([batch.frf[:, i, j] for i, j in chans], axis=1))
    mag_db = 20.0 * np.log10(np.maximum(mag, 1e-300))
    idx = np.clip(np.searchsorted(logw, u, side="right") - 1, 0, logw.size - 2)
    t = (u - logw[idx]) / (logw[idx + 1] - logw[idx])
    curves = mag_db[..., idx] * (1.0 - t) + mag_db[..., idx + 1] * t
    width = max(1, int(round(_SMOOTH / (u[1] - u[0]))) | 1)
    return mag_db, u, uniform_filter1d(curves, width, axis=-1, mode="nearest")


def _plant_peaks(curves: np.ndarray, a: int, b: int) -> tuple[np.ndarray, np.ndarray]:
    """Each plant's peak index in ``[a, b]`` and its half-power half-width (grid steps)."""
    seg = curves[:, a : b + 1]
    pos = np.arange(a, b + 1)
    ip = a + np.argmax(seg, axis=1)
    below = seg < (seg.max(axis=1) - 10.0 * np.log10(2.0))[:, None]
    left = np.where(below & (pos < ip[:, None]), pos, -1).max(axis=1)
    right = np.where(below & (pos > ip[:, None]), pos, b + 1).min(axis=1)
    has_l, has_r = left >= 0, right <= b
    dl, dr = (ip - left).astype(float), (right - ip).astype(float)
    h = np.where(has_l & has_r, 0.5 * (dl + dr), np.where(has_l, dl, dr))
    h = np.where(has_l | has_r, h, 0.25 * (b - a))
    return ip, np.maximum(h, 2.0)


def _same_mode(ip_a, h_a, ip_b, h_b) -> bool:
    """Do two channels' per-plant peaks move together (one physical mode)?

    True when, in most plants, the two peaks lie within a half-power half-width of each
    other. A mode seen by both actuators peaks at the same frequency in every plant; two
    different modes that happen to share the batch-average frequency (e.g. an ordinary
    mode and the image of a mode above the Nyquist frequency, which moves the other way
    with temperature) do not.
    """
    close = np.abs(ip_a - ip_b) <= np.maximum(h_a, h_b)
    if 2 * int(np.count_nonzero(close)) <= close.size:
        return False
    # and their shifts over the batch go the same way (an image goes the other way)
    da, db = ip_a - np.median(ip_a), ip_b - np.median(ip_b)
    return not (da @ da > 0 and db @ db > 0 and da @ db <= 0)


def _nearest_peaks(peaks, ip) -> np.ndarray:
    """Per plant, the peak of ``peaks[p]`` (find_peaks output) nearest ``ip[p]``."""
    out = np.array(ip, copy=True)
    for p, (idx, _) in enumerate(peaks):
        if idx.size:
            out[p] = idx[np.argmin(np.abs(idx - ip[p]))]
    return out


def _images(batch: FRFBatch, u: np.ndarray, clusters) -> list[int]:
    """Image index (eq. A1) of each cluster's resonance, from how it moves over the batch.

    All images share their z-domain pole and, lightly damped, their numerator's shape, so
    one response cannot tell them apart; the batch can. Temperature moves every mode of
    a plant by about the same relative amount δ_p; an ordinary resonance follows,
    ``d log ωa = δ``, while the image of a mode ωd above the Nyquist frequency moves by
    ``d log ωa = ± (ωd / ωa) δ`` (minus for odd images: ωa = (n + 1)π/h − ωd). The
    plants' common shift is the median of the clusters' relative shifts; each cluster's
    slope against it picks the image whose predicted slope is nearest.
    """
    h = batch.measurement.hold_time
    half = np.pi / h
    shifts = np.array([u[cl["ip"]] - np.median(u[cl["ip"]]) for cl in clusters])
    common = np.median(shifts, axis=0)
    spread = float(common @ common)
    out = []
    for cl, shift in zip(clusters, shifts, strict=True):
        if spread == 0 or batch.n_plants < 3:
            out.append(0)
            continue
        slope = float(shift @ common) / spread
        wa = float(np.exp(np.median(u[cl["ip"]])))
        predicted = [1.0]
        for n in (1, 2):
            wd = (n + 1) * half - wa if n % 2 else n * half + wa
            predicted.append((-1.0 if n % 2 else 1.0) * wd / wa)
        out.append(int(np.argmin(np.abs(np.array(predicted) - slope))))
    return out


def _names(batch: FRFBatch, chans, which) -> list[tuple[str, str]]:
    return [(batch.outputs[chans[c][0]], batch.inputs[chans[c][1]]) for c in sorted(which)]


def _low_slope(omega: np.ndarray, mag_db: np.ndarray, w_hi: float) -> tuple[float, float]:
    """Slope (dB/decade) of ``mag_db`` below ``w_hi`` and the top of the range where it
    stays within 1 dB of that line; slope NaN if too few points or not a straight line."""
    sel = omega <= w_hi
    if np.count_nonzero(sel) < 5 or omega[sel][-1] < 1.5 * omega[0]:
        return math.nan, math.nan
    x = np.log10(omega)
    coef = np.polyfit(x[sel], mag_db[sel], 1)
    dev = np.abs(np.polyval(coef, x) - mag_db)
    if np.sqrt(np.mean(dev[sel] ** 2)) > 1.5:
        return math.nan, math.nan
    off = np.flatnonzero((dev > 1.0) & ~sel)
    return float(coef[0]), float(omega[off[0] - 1] if off.size else omega[-1])


def _lag1(x: np.ndarray) -> np.ndarray:
    """Lag-1 autocorrelation along the last axis, averaged over plants (axis 0), real part
    for real data and modulus for complex data (of the plant mean, so noise averages out)."""
    num = np.sum(np.conj(x[..., :-1]) * x[..., 1:], axis=-1)
    den = np.sum(np.abs(x) ** 2, axis=-1)
    mean = np.divide(num, den, out=np.zeros_like(num), where=den > 0).mean(axis=0)
    return np.abs(mean) if np.iscomplexobj(mean) else mean


def _check_not_noise(batch: FRFBatch, chans) -> None:
    """Refuse data in which no channel is distinguishable from white noise.

    A frequency response is smooth on its grid: its log-magnitude (trend and
    resonances) or, for a flat response, its complex value is strongly correlated
    from one frequency to the next. For white noise both lag-1 autocorrelations
    are about 0 with standard deviation 1/sqrt(L) per plant, 1/sqrt(L·P) for the
    plant mean; a channel is noise when both plant means stay below 3/sqrt(L·P)
    (a 3-sigma whiteness test).
    """
    frf = np.stack([batch.frf[:, i, j] for i, j in chans], axis=1)  # (P, C, L)
    logmag = np.log(np.maximum(np.abs(frf), 1e-300))
    logmag -= logmag.mean(axis=-1, keepdims=True)
    rho = np.maximum(_lag1(logmag), _lag1(frf))
    if np.all(rho <= 3.0 / np.sqrt(batch.n_freq * batch.n_plants)):
        raise ValueError(
            "batch: no resonances found: every channel is indistinguishable from white "
            f"noise (lag-1 autocorrelation along frequency at most {rho.max():.3f}); check "
            "the data and its frequency grid"
        )


def suggest_modes(
    batch: FRFBatch,
    *,
    max_modes: int | None = None,
    prominence: float = 3.0,
    min_separation: float = 0.02,
    channels: Sequence[tuple[str | int, str | int]] | None = None,
    rigid_fraction: float = 0.3,
) -> list[ModeSpec]:
    """Propose a first mode list from the data, for the designer to edit.

    Per channel, the dB magnitude is averaged over the plants (on an even log-frequency
    grid, lightly smoothed) and its peaks found with :func:`scipy.signal.find_peaks`: a peak
    counts if it stands ``prominence`` dB above the trend within ±15 % of its frequency.
    Each plant's own peak is then located near the average peak; the band is the union over
    plants of peak ± 2 half-power half-widths, kept between the average curve's neighbouring
    minima, so it holds every plant's peak (``notes/findings.md``, "Across a batch"). Peaks
    of several channels that lie in each other's band become one mode on all of them (data
    fusion, paper §III.A); a weaker channel is also listed when most plants show a peak of
    at least ``prominence / 3`` dB within a half-power half-width of their own peak in the
    strongest channel. Overlapping bands of modes sharing a channel are split between the
    two groups of plant peaks. A rigid-body mode is proposed on the channels whose
    low-frequency magnitude (lowest decade, at most the lowest 10 % of the range, below half
    the first resonance) falls at -40 ± 6 dB/decade; its band runs from the lowest frequency
    to ``rigid_fraction`` times the first resonance, or to where the magnitude leaves that
    line by 1 dB if lower.

    Parameters
    ----------
    batch : FRFBatch
        The measured batch (at least 16 frequencies).
    max_modes : int, optional
        Keep at most this many resonant modes, the most prominent ones (the rigid-body mode
        is not counted). Default: all.
    prominence : float, optional
        Least prominence of an average peak, in dB.
    min_separation : float, optional
        Least relative distance between two peaks of one channel; the lower peak of a
        closer pair is dropped.
    channels : sequence of (output, input), optional
        Channels to search, by name or index. Default: every channel.
    rigid_fraction : float, optional
        Top of the rigid-body band as a fraction of the first resonance, in (0, 1).

    Returns
    -------
    list of ModeSpec
        ``"rigid"`` (if found) then ``"mode1"``, ``"mode2"``, ... by increasing frequency;
        channels named as in ``batch``.

    Raises
    ------
    ValueError
        If an argument is invalid (the message names it).

    Warns
    -----
    UserWarning
        If most plants show two peaks where the average shows one (batch spread larger than
        the modes' spacing), if two bands cannot each hold all their plants' peaks, or if
        there is no room for a rigid-body band below the first resonance.

    Examples
    --------
    >>> import ctrl_uncertain as cu
    >>> from ctrl_uncertain.modal.suggest import suggest_modes
    >>> batch, _ = cu.datasets.dual_stage_hdd(n_plants=5)
    >>> [(m.name, len(m.channels)) for m in suggest_modes(batch)]
    [('rigid', 1), ('mode1', 1), ('mode2', 2), ('mode3', 2), ('mode4', 2)]
    """
    _check_batch(batch)
    if batch.n_freq < 16:
        raise ValueError(f"batch: need at least 16 frequencies, got {batch.n_freq}")
    if max_modes is not None:
        max_modes = check_positive_int(max_modes, "max_modes")
    for value, name, ok in (
        (prominence, "prominence", lambda v: v > 0),
        (min_separation, "min_separation", lambda v: 0 <= v < 1),
        (rigid_fraction, "rigid_fraction", lambda v: 0 < v < 1),
    ):
        if not _is_number(value):
            raise ValueError(f"{name}: expected a number, got {value!r}")
        if not (math.isfinite(value) and ok(value)):
            raise ValueError(f"{name}: out of range, got {value!r}")
    if channels is None:
        chans = [(i, j) for i in range(batch.n_outputs) for j in range(batch.n_inputs)]
    else:
        if not _seq(channels):
            raise ValueError(f"channels: expected a list of (output, input), got {channels!r}")
        chans = []
        for k, ch in enumerate(channels):
            if not _seq(ch) or len(ch) != 2:
                raise ValueError(f"channels[{k}]: expected (output, input), got {ch!r}")
            try:
                chans.append(batch.channel_index(*ch))
            except ValueError as exc:
                raise ValueError(f"channels[{k}]: {exc}") from exc
        if not chans or len(set(chans)) != len(chans):
            raise ValueError(f"channels: need distinct channels, got {channels!r}")

    _check_not_noise(batch, chans)
    omega, n_pl, w0 = batch.omega, batch.n_plants, batch.omega[0]
    mag_db, u, curves = _log_curves(batch, chans)
    step = u[1] - u[0]
    wlen = 2 * int(round(np.log1p(_WINDOW) / step)) + 1
    dist = max(1, int(round(np.log1p(min_separation) / step)))

    clusters: list[dict] = []  # one per mode; indices into the log grid u
    for c in range(len(chans)):  # peaks of the batch average, then each plant's own peak
        pk, pr = find_peaks(curves[:, c].mean(0), prominence=prominence, wlen=wlen, distance=dist)
        for p, a, b, prom in zip(pk, *(pr[k] for k in _BASES), strict=True):
            ip, h = _plant_peaks(curves[:, c], int(a), int(b))
            lo = max(a, int(np.floor(np.min(ip - _HALF_WIDTHS * h))))
            hi = min(b, int(np.ceil(np.max(ip + _HALF_WIDTHS * h))))
            d = dict(
                ch={c}, peak=p, prom=prom, lo=lo, hi=hi, ip=ip, h=h, allp=[ip], win={c: (a, b)}
            )
            for cl in clusters:  # same frequency in another channel: one fused mode
                if (
                    not d["ch"] & cl["ch"]
                    and lo <= cl["peak"] <= hi
                    and cl["lo"] <= p <= cl["hi"]
                    and _same_mode(ip, h, cl["ip"], cl["h"])
                ):
                    if prom > cl["prom"]:
                        cl.update(peak=p, prom=prom, ip=ip, h=h)
                    cl.update(lo=min(cl["lo"], lo), hi=max(cl["hi"], hi))
                    cl["ch"] |= d["ch"]
                    cl["allp"].append(ip)
                    cl["win"].update(d["win"])
                    break
            else:
                clusters.append(d)
    plant_pk = [
        [
            find_peaks(curves[p, c], prominence=_SECONDARY * prominence, wlen=wlen)
            for p in range(n_pl)
        ]
        for c in range(len(chans))
    ]
    for cl in clusters:
        # list a weaker channel where most plants peak next to their own strongest-channel peak
        for c in set(range(len(chans))) - cl["ch"]:
            if any(c in o["ch"] and o["lo"] < cl["hi"] and cl["lo"] < o["hi"] for o in clusters):
                continue
            gap = [
                np.abs(plant_pk[c][p][0] - cl["ip"][p]).min(initial=u.size) for p in range(n_pl)
            ]
            if 2 * np.count_nonzero(np.array(gap) <= cl["h"]) >= n_pl and _same_mode(
                _nearest_peaks(plant_pk[c], cl["ip"]), cl["h"], cl["ip"], cl["h"]
            ):
                cl["ch"].add(c)
        for c in cl["ch"]:
            a, b = cl["win"].get(c, (cl["lo"], cl["hi"]))
            many = [
                np.count_nonzero((k >= a) & (k <= b) & (r["prominences"] >= prominence)) > 1
                for k, r in plant_pk[c]
            ]
            if 2 * sum(many) > n_pl:
                warnings.warn(
                    f"suggest_modes: on {_names(batch, chans, [c])[0]}, most plants show two or "
                    f"more peaks near {np.exp(u[cl['peak']]):.6g} rad/s, which the batch spread "
                    "blurs into one average peak; split that band by hand",
                    stacklevel=2,
                )
    if max_modes is not None:
        clusters = sorted(clusters, key=lambda cl: -cl["prom"])[:max_modes]
    clusters.sort(key=lambda cl: cl["peak"])
    for k, cl in enumerate(clusters):
        cl["pk"] = np.concatenate(cl["allp"])
        if k and cl["lo"] < clusters[k - 1]["hi"] and cl["ch"] & clusters[k - 1]["ch"]:
            left, lp, rp = clusters[k - 1], clusters[k - 1]["pk"].max(), cl["pk"].min()
            cut = (left["hi"] + cl["lo"]) // 2
            left["hi"] = cl["lo"] = (lp + rp) // 2 if lp < rp and not lp < cut < rp else cut
    for k, cl in enumerate(clusters, start=1):
        if cl["pk"].min() < cl["lo"] or cl["pk"].max() > cl["hi"]:
            warnings.warn(
                f"suggest_modes: mode{k} is too close to a neighbour for its band to hold "
                "every plant's peak; re-centre the band per plant",
                stacklevel=2,
            )

    out = []  # rigid-body mode: -40 dB/decade at the bottom of the range
    rigid, first, line_top = set(), np.inf, np.inf
    for c in range(len(chans)):
        w_res = min(
            (np.exp(u[cl["pk"].min()]) for cl in clusters if c in cl["ch"]), default=np.inf
        )
        w_fit = min(10.0 * w0, w0 + 0.1 * (omega[-1] - w0), 0.5 * w_res)
        slope, w_line = _low_slope(omega, mag_db[:, c].mean(axis=0), w_fit)
        if abs(slope + 40.0) <= 6.0:
            rigid.add(c)
            first, line_top = min(first, w_res), min(line_top, w_line)
    top = min(rigid_fraction * first, line_top)
    if rigid and top > 1.2 * w0:
        out.append(
            ModeSpec("rigid", (float(w0), float(top)), _names(batch, chans, rigid), "rigid")
        )
    elif rigid:
        warnings.warn(
            "suggest_modes: no room below the first resonance for a rigid-body band", stacklevel=2
        )
    sampled = batch.measurement is not None and batch.measurement.sampled
    images = _images(batch, u, clusters) if sampled and clusters else [0] * len(clusters)
    for k, (cl, alias) in enumerate(zip(clusters, images, strict=True), start=1):
        band = (max(np.exp(u[cl["lo"]]), w0), min(np.exp(u[cl["hi"]]), omega[-1]))
        names = _names(batch, chans, cl["ch"])
        out.append(ModeSpec(f"mode{k}", tuple(map(float, band)), names, alias=alias))
    return out
