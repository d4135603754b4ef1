"""Atomic writes: a file or a folder appears complete or not at all.

Every writer of the package goes through here. A file is written to a temporary
file in the destination folder and renamed onto its name (:func:`os.replace` is
atomic within one file system), so a crash, a kill or a full disk never leaves
half a file where the user looks. The temporary file gets the permissions a
plain ``open`` would give (``0666`` minus the umask), not ``mkstemp``'s ``0600``.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from os import PathLike
from pathlib import Path

__all__ = ["atomic_path", "atomic_write", "replace_folder", "umask"]


def umask() -> int:
    """The process umask (read without changing it for longer than one call).

    Returns
    -------
    int
        The current umask, e.g. ``0o022``.
    """
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _destination(path: str | PathLike) -> Path:
    path = Path(os.fspath(path))
    if not path.parent.is_dir():
        raise ValueError(f"path: folder {str(path.parent)!r} does not exist")
    return path


@contextlib.contextmanager
def atomic_path(path: str | PathLike, suffix: str = ".tmp") -> Iterator[Path]:
    """Yield a temporary path beside ``path``; move it onto ``path`` on success.

    For writers that want a file name (``scipy.io.savemat``, ``numpy.savez``).
    On any exception the temporary file is removed and ``path`` is untouched.

    Parameters
    ----------
    path : str or path-like
        Final destination; its folder must exist.
    suffix : str, optional
        Suffix of the temporary name (some writers infer the format from it).

    Yields
    ------
    pathlib.Path
        The temporary file (already created, empty).

    Raises
    ------
    ValueError
        If the destination folder does not exist.
    """
    path = _destination(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_write(path: str | PathLike, mode: str = "wb", encoding: str | None = None):
    """Open a temporary file beside ``path``; rename it onto ``path`` on success.

    Parameters
    ----------
    path : str or path-like
        Final destination; its folder must exist.
    mode : {"wb", "w"}, optional
        File mode.
    encoding : str, optional
        Text encoding for ``mode="w"`` (default UTF-8, whatever the locale).

    Yields
    ------
    tuple
        ``(file_object, temp_path)``; the file is flushed to disk and closed
        before the rename.

    Raises
    ------
    ValueError
        If the destination folder does not exist.
    """
    text = "b" not in mode
    with atomic_path(path) as tmp:
        kwargs = {"newline": "", "encoding": encoding or "utf-8"} if text else {}
        with open(tmp, mode, **kwargs) as handle:
            yield handle, tmp
            handle.flush()
            os.fsync(handle.fileno())


def replace_folder(tmp: Path, dest: Path) -> None:
    """Move the finished folder ``tmp`` onto ``dest``, replacing an old one.

    The old folder is first renamed aside, then ``tmp`` renamed into place, then
    the old one removed; if the second rename fails the old one is put back.

    Parameters
    ----------
    tmp : pathlib.Path
        Complete new folder, on the same file system as ``dest``.
    dest : pathlib.Path
        Destination (absent, an empty folder, or a folder this package wrote).
    """
    if not dest.exists():
        os.replace(tmp, dest)
        return
    if dest.is_dir() and not any(dest.iterdir()):
        dest.rmdir()
        os.replace(tmp, dest)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".old", dir=dest.parent))
    old.rmdir()
    os.replace(dest, old)
    try:
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(OSError):
            os.replace(old, dest)
        raise
    shutil.rmtree(old, ignore_errors=True)
