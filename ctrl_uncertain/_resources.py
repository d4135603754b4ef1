"""Memory and disk estimates checked before a large allocation or a long run.

A request that cannot fit is refused up front with the estimate in the message,
instead of running into an out-of-memory kill (or a full disk) after the work.
The limits are what the machine reports now: ``MemAvailable`` of
``/proc/meminfo`` (Linux; elsewhere the free physical pages), capped by the
address-space and data-segment limits of the process (``ulimit -v`` / ``-d``),
and the free space of the file system.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

__all__ = ["available_memory", "check_memory", "check_free_space", "format_bytes"]


def format_bytes(n: float) -> str:
    """``n`` bytes as a short human-readable size (``"1.5 GB"``).

    Parameters
    ----------
    n : float
        A number of bytes.

    Returns
    -------
    str
        The size with a decimal unit.
    """
    for unit in ("B", "kB", "MB", "GB", "TB", "PB"):
        if abs(n) < 1000 or unit == "PB":
            return f"{n:.3g} {unit}"
        n /= 1000.0
    return f"{n:.3g} PB"  # pragma: no cover - unreachable


def _meminfo_available() -> int | None:
    try:
        with open("/proc/meminfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _rlimit() -> int | None:
    try:
        import resource
    except ImportError:  # pragma: no cover - Windows
        return None
    limits = []
    for name in ("RLIMIT_AS", "RLIMIT_DATA"):
        kind = getattr(resource, name, None)
        if kind is None:
            continue
        soft = resource.getrlimit(kind)[0]
        if soft != resource.RLIM_INFINITY and soft > 0:
            limits.append(soft)
    return min(limits) if limits else None


def available_memory() -> int | None:
    """Bytes of memory a new allocation can get now, or None if unknown.

    Returns
    -------
    int or None
        ``MemAvailable`` (Linux) or free physical memory, capped by the process's
        address-space / data limits; None where the platform does not say.
    """
    avail = _meminfo_available()
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = None
    limit = _rlimit()
    if limit is not None:
        avail = limit if avail is None else min(avail, limit)
    return avail


def check_memory(nbytes: float, what: str) -> None:
    """Refuse an allocation of about ``nbytes`` that the machine cannot hold.

    Parameters
    ----------
    nbytes : float
        Estimated bytes the operation allocates.
    what : str
        What is being allocated, for the message (names the argument).

    Raises
    ------
    ValueError
        If ``nbytes`` exceeds the available memory; the message gives both.
    """
    avail = available_memory()
    if avail is not None and nbytes > avail:
        raise ValueError(
            f"{what}: needs about {format_bytes(nbytes)} of memory, but only "
            f"{format_bytes(avail)} is available; ask for less"
        )


def check_free_space(path, nbytes: float, what: str) -> None:
    """Refuse to write about ``nbytes`` where the file system has less free space.

    Parameters
    ----------
    path : str or path-like
        Where the files go (its nearest existing parent is checked).
    nbytes : float
        Estimated bytes to write.
    what : str
        What is written, for the message.

    Raises
    ------
    ValueError
        If the free space is smaller than ``nbytes``; the message gives both.
    """
    base = Path(path)
    while not base.exists() and base != base.parent:
        base = base.parent
    free = shutil.disk_usage(base).free
    if nbytes > free:
        raise ValueError(
            f"{what}: needs about {format_bytes(nbytes)} of disk space, but "
            f"{str(base)!r} has only {format_bytes(free)} free"
        )
