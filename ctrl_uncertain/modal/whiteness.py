"""Is a fit's residual white at the noise level? A scan test over frequency windows.

With relative measurement noise ``F = G (1 + σ e)`` (``E|e|² = 1``, independent lines)
and σ from the data alone (:func:`ctrl_uncertain.data.noise.estimate_noise`), the
normalised residual of an adequate model,

    r_l = (F_l − G_model(jω_l)) / (σ F_l),                                       (W1)

is close to white complex Gaussian noise of unit variance. Dynamics the model misses
(an unfitted resonance, the in-band tail of a mode above the band, a delay) leave a
*smooth* residual, coherent over many adjacent lines. The mean of r over a window of w
lines is then far from zero, while for white noise ``w |mean|²`` is exponential with
mean 1. Over half-overlapping windows of every width ``w = 4, 8, 16, …`` up to the
whole band (M windows in all) the largest of these statistics is compared with

    τ = ln(M / α),                                                               (W2)

the level that white noise exceeds with probability at most α (a union bound over the
windows; α = 1 % by default). A window above τ marks unmodelled dynamics at its centre.
The test is insensitive to the exact σ (a 10 % error changes the statistics by 20 %,
not by the orders of magnitude of a missed resonance); what it does not see is a
misfit that stays below the noise, which is the point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["WhitenessTest", "whiteness_test"]

_MIN_WIDTH = 4
_MAX_REGIONS = 64  # enough to locate the worst misfits; the test itself sees every window


@dataclass(frozen=True)
class WhitenessTest:
    """Outcome of :func:`whiteness_test`.

    Parameters
    ----------
    statistic : float
        Largest window statistic ``w |mean(r)|²`` (eq. W1).
    threshold : float
        τ of eq. W2.
    regions : tuple of (int, int)
        Line index ranges ``[start, stop)`` of the disjoint windows above τ, most
        significant first (at most one per overlapping cluster).
    rms : float
        RMS of the normalised residual (1 for white noise at the estimated level).
    """

    statistic: float
    threshold: float
    regions: tuple[tuple[int, int], ...]
    rms: float

    @property
    def white(self) -> bool:
        """True when no window exceeds the threshold."""
        return self.statistic <= self.threshold


def _windows(n: int) -> list[tuple[int, np.ndarray]]:
    """(width, starts) of the half-overlapping windows of every width 4, 8, ... up to n."""
    out, w = [], _MIN_WIDTH
    while w < n:
        starts = np.arange(0, n - w + 1, max(w // 2, 1))
        if starts[-1] != n - w:
            starts = np.append(starts, n - w)
        out.append((w, starts))
        w *= 2
    out.append((n, np.array([0])))
    return out


def whiteness_test(residual, alpha: float = 0.01) -> WhitenessTest:
    """Scan test of a normalised residual for unmodelled dynamics (eqs. W1, W2).

    Parameters
    ----------
    residual : array_like of complex, shape (L,)
        ``(F − G_model) / (σ F)`` on consecutive lines (eq. W1).
    alpha : float, optional
        Probability that white noise fails the test (family-wise over all windows).

    Returns
    -------
    WhitenessTest
        Largest statistic, threshold, the offending regions and the residual's RMS.

    Raises
    ------
    ValueError
        If ``alpha`` is not in (0, 1) or there are fewer than 4 lines.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> e = (rng.standard_normal(4000) + 1j * rng.standard_normal(4000)) / np.sqrt(2)
    >>> whiteness_test(e).white
    True
    >>> bump = 2.0 / (1 + ((np.arange(4000) - 1200) / 20.0) ** 2)  # twice the noise
    >>> start, stop = whiteness_test(e + bump).regions[0]
    >>> bool(start < 1200 < stop)
    True
    """
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha: must be in (0, 1), got {alpha!r}")
    r = np.asarray(residual, complex).ravel()
    if r.size < _MIN_WIDTH:
        raise ValueError(f"residual: need at least {_MIN_WIDTH} lines, got {r.size}")
    cum = np.concatenate([[0.0], np.cumsum(r)])
    stats, spans = [], []
    for w, starts in _windows(r.size):
        mean = (cum[starts + w] - cum[starts]) / w
        stats.append(w * np.abs(mean) ** 2)  # exponential, mean 1, for white noise (W1)
        spans.append(np.column_stack([starts, starts + w]))
    stats, spans = np.concatenate(stats), np.vstack(spans)
    threshold = float(np.log(stats.size / alpha))  # eq. W2
    regions: list[tuple[int, int]] = []
    covered = np.zeros(r.size, bool)
    above = np.flatnonzero(stats > threshold)
    for k in above[np.argsort(stats[above])[::-1]]:
        a, b = spans[k]
        if not covered[a:b].any():
            regions.append((int(a), int(b)))
            covered[a:b] = True
            if len(regions) == _MAX_REGIONS:
                break
    return WhitenessTest(
        float(stats.max()), threshold, tuple(regions), float(np.sqrt(np.mean(np.abs(r) ** 2)))
    )
