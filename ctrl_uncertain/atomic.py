"""Atomic writes: a file or a folder appears complete or not at all.

Every writer of the package goes through here.

Files
    A file is written to a temporary file in the destination folder and renamed
    onto its name (:func:`os.replace` is atomic within one file system), so a
    crash, a kill or a full disk never leaves half a file where the user looks.
    The temporary file gets the permissions a plain ``open`` would give (``0666``
    minus the umask), not ``mkstemp``'s ``0600``.

Folders (:func:`staged_folder`)
    A folder of outputs is written into a hidden staging folder beside the
    destination, ``.NAME.ctrl_uncertain-tmp-PID-XXXX``, which the writer holds an
    advisory lock on (``flock``) while it lives. When it is complete it replaces
    the destination under a lock on the parent folder, so concurrent writers take
    turns:

    1. the destination is checked again: absent, an empty folder, or a folder
       this package wrote (its manifest lists every entry; see
       :mod:`ctrl_uncertain.ownership`) — anything else is refused and left alone;
    2. on Linux, one ``renameat2(RENAME_EXCHANGE)`` swaps the new folder and the
       old one: there is no moment without a complete folder at the destination;
       the old folder, now at the staging name, is then removed. Elsewhere (or on
       a file system without the exchange) the old folder is renamed aside to
       ``.NAME.ctrl_uncertain-old-PID-XXXX`` and the new one renamed in; a kill
       between those two renames is repaired by the next writer, which puts the
       old folder back;
    3. SIGINT and SIGTERM are held back during the swap, so an interrupt never
       lands between two of its steps.

    The next writer also removes staging folders whose writer died (their lock is
    free) and old folders left by a killed swap: nothing is left behind for good.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import secrets
import shutil
import signal
import sys
import tempfile
from collections.abc import Callable, Iterator
from os import PathLike
from pathlib import Path

from .ownership import check_destination, foreign_entries, refusal

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: no advisory locks
    fcntl = None

__all__ = [
    "atomic_path",
    "atomic_write",
    "check_folder_destination",
    "foreign_entries",
    "recover",
    "replace_folder",
    "staged_folder",
    "umask",
    "write_manifest",
]

_TMP = ".ctrl_uncertain-tmp-"
_OLD = ".ctrl_uncertain-old-"
#: environment variable read only by :func:`_test_hook_kill_at` (fault-injection tests)
TEST_KILL_ENV = "CTRL_UNCERTAIN_TEST_KILL_AT"
#: called with the name of every step of a folder replacement (tests replace it)
fault_hook: Callable[[str], None] | None = None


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


# ---------------------------------------------------------------------------- files
def _destination(path: str | PathLike) -> Path:
    path = Path(os.fspath(path))
    if not path.parent.is_dir():
        raise ValueError(f"path: folder {str(path.parent)!r} does not exist")
    if path.is_dir():
        raise ValueError(f"path: {str(path)!r} is a folder, not a file name")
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
        If the destination folder does not exist or ``path`` is a folder.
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
        If the destination folder does not exist or ``path`` is a folder.
    """
    text = "b" not in mode
    with atomic_path(path) as tmp:
        kwargs = {"newline": "", "encoding": encoding or "utf-8"} if text else {}
        with open(tmp, mode, **kwargs) as handle:
            yield handle, tmp
            handle.flush()
            os.fsync(handle.fileno())


# ---------------------------------------------------------------------------- manifests
def write_manifest(folder: Path, name: str, tag: str, **extra) -> None:
    """Write ``folder/name``: JSON with the format ``tag`` and every entry of ``folder``.

    Parameters
    ----------
    folder : pathlib.Path
        A complete folder of outputs.
    name : str
        File name of the manifest (listed in it too).
    tag : str
        Format tag, e.g. ``"ctrl_uncertain.output/1"``.
    **extra
        More JSON-serialisable fields.
    """
    entries = [name]
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        entries += [(rel / d).as_posix() for d in dirs] + [(rel / f).as_posix() for f in files]
    doc = {"format": tag, **extra, "files": sorted(set(entries))}
    with atomic_write(folder / name, "w") as (handle, _):
        json.dump(doc, handle, indent=1)


def check_folder_destination(
    dest: str | PathLike,
    name: str,
    tag: str,
    *,
    listed: Callable[[Path], set[str] | None] | None = None,
) -> Path:
    """Check, before any work, that a folder of outputs may be written at ``dest``.

    First repairs what a killed writer of ``dest`` left (:func:`recover`), then
    applies :func:`ctrl_uncertain.ownership.check_destination`.

    Parameters
    ----------
    dest : str or path-like
        Destination folder.
    name : str
        File name of the manifest that marks a folder as this package's.
    tag : str
        Format tag of that manifest.
    listed : callable, optional
        Reader of another kind of manifest (see
        :func:`~ctrl_uncertain.ownership.foreign_entries`).

    Returns
    -------
    pathlib.Path
        The destination, absolute.

    Raises
    ------
    ValueError
        If the destination may not be written (the message names the path).
    """
    raw = os.fspath(dest)
    if isinstance(raw, str) and raw.strip():
        resolved = Path(raw).expanduser().absolute().resolve()
        if resolved != resolved.parent:
            recover(resolved)
    return check_destination(dest, name, tag, listed=listed)


# ---------------------------------------------------------------------------- folders
def _test_hook_kill_at(step: str) -> None:
    """TEST HOOK: signal this process at ``step`` if ``$CTRL_UNCERTAIN_TEST_KILL_AT`` says so.

    ``CTRL_UNCERTAIN_TEST_KILL_AT=STEP`` sends SIGKILL at that step,
    ``STEP:TERM`` sends SIGTERM. Used only by the fault-injection tests, which run
    a writer in a subprocess and stop it between two filesystem steps of a folder
    replacement.
    """
    wanted = os.environ.get(TEST_KILL_ENV)
    if wanted is None:
        return
    name, _, how = wanted.partition(":")
    if name == step:  # pragma: no cover - the process dies here
        os.kill(os.getpid(), signal.SIGTERM if how == "TERM" else signal.SIGKILL)


def _step(step: str) -> None:
    """A point between two filesystem steps of a folder replacement."""
    _test_hook_kill_at(step)
    if fault_hook is not None:
        fault_hook(step)


def _open_dir(path: Path) -> int:
    return os.open(path, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))


def _try_lock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


@contextlib.contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """Exclusive advisory lock on ``folder`` (released when the process dies)."""
    if fcntl is None:  # pragma: no cover - Windows: writers are not serialised
        yield
        return
    fd = _open_dir(folder)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Hold SIGINT and SIGTERM back (delivered on exit), on platforms that can."""
    block = getattr(signal, "pthread_sigmask", None)
    if block is None:  # pragma: no cover - Windows
        yield
        return
    old = block(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        block(signal.SIG_SETMASK, old)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2``); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        renameat2 = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    result = renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange)
    if result == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.EOPNOTSUPP, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(a), None, str(b))


#: replaced by tests to exercise the rename-aside path where the exchange exists
exchange = _exchange


def _same(st: os.stat_result, path: Path) -> bool:
    try:
        other = os.lstat(path)
    except FileNotFoundError:
        return False
    return (st.st_dev, st.st_ino) == (other.st_dev, other.st_ino)


def clean_stale(dest: Path) -> None:
    """Tidy what killed writers of ``dest`` left (call with the parent locked).

    An old folder renamed aside by a swap that was killed is put back if the
    destination is missing, else removed; staging folders whose writer died
    (their lock is free) are removed.

    Parameters
    ----------
    dest : pathlib.Path
        Destination folder (absolute); its parent must exist.
    """
    parent = dest.parent
    olds = sorted(parent.glob(f".{_glob_escape(dest.name)}{_OLD}*"))
    for old in olds:
        if not os.path.lexists(dest):
            os.replace(old, dest)
            _step("restored-old")
        else:
            shutil.rmtree(old, ignore_errors=True)
    if fcntl is None:  # pragma: no cover - Windows: a live writer cannot be told apart
        return
    for tmp in parent.glob(f".{_glob_escape(dest.name)}{_TMP}*"):
        try:
            fd = _open_dir(tmp)
        except OSError:
            continue
        try:
            if _try_lock(fd):  # its writer is gone
                shutil.rmtree(tmp, ignore_errors=True)
        finally:
            os.close(fd)


def recover(dest: Path) -> None:
    """Repair what a killed writer of ``dest`` left (see :func:`clean_stale`), under the lock.

    Parameters
    ----------
    dest : pathlib.Path
        Destination folder (absolute); nothing happens if its parent does not exist.
    """
    if not dest.parent.is_dir():
        return
    try:
        with _locked(dest.parent):
            clean_stale(dest)
    except PermissionError:
        return  # a read-only parent: nothing of ours can be there to repair


def _glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def replace_folder(
    tmp: Path,
    dest: Path,
    name: str,
    tag: str,
    *,
    listed: Callable[[Path], set[str] | None] | None = None,
) -> None:
    """Move the complete folder ``tmp`` onto ``dest`` (see the module docstring).

    Parameters
    ----------
    tmp : pathlib.Path
        Complete new folder in the same parent as ``dest``.
    dest : pathlib.Path
        Destination (absent, an empty folder, or a folder this package wrote).
    name : str
        Manifest file name that marks a folder as this package's.
    tag : str
        Format tag of that manifest.
    listed : callable, optional
        Reader of another kind of manifest (see :func:`foreign_entries`).

    Raises
    ------
    ValueError
        If ``dest`` is (now) something this package may not replace; ``dest`` is
        then untouched and ``tmp`` is left for the caller to remove.
    """
    with _locked(dest.parent), _signals_held():
        _step("locked")
        clean_stale(dest)
        _step("cleaned")
        if not os.path.lexists(dest):
            os.rename(tmp, dest)
            _step("moved-in")
            return
        if dest.is_symlink() or not dest.is_dir():
            raise ValueError(f"folder {str(dest)!r}: exists and is not a folder; not replaced")
        foreign = foreign_entries(dest, name, tag, listed)
        if foreign:
            raise refusal(dest, name, tag, foreign, listed)
        checked = os.lstat(dest)
        _step("checked")
        if exchange(tmp, dest):
            _step("exchanged")
            if not _same(checked, tmp):  # something else landed at dest meanwhile
                exchange(tmp, dest)
                raise ValueError(f"folder {str(dest)!r}: changed while writing; not replaced")
            shutil.rmtree(tmp, ignore_errors=True)
            _step("removed-old")
            return
        old = dest.with_name(f".{dest.name}{_OLD}{os.getpid()}-{secrets.token_hex(4)}")
        os.rename(dest, old)
        _step("moved-aside")
        if not _same(checked, old):  # something else landed at dest meanwhile
            os.rename(old, dest)
            raise ValueError(f"folder {str(dest)!r}: changed while writing; not replaced")
        try:
            os.rename(tmp, dest)
        except BaseException:
            os.rename(old, dest)
            raise
        _step("moved-in")
        shutil.rmtree(old, ignore_errors=True)
        _step("removed-old")


@contextlib.contextmanager
def staged_folder(
    dest: str | PathLike,
    name: str,
    tag: str,
    *,
    listed: Callable[[Path], set[str] | None] | None = None,
) -> Iterator[Path]:
    """Yield an empty staging folder that replaces ``dest`` when the block succeeds.

    The caller writes every file, its manifest last (:func:`write_manifest`). On
    any exception (also SIGINT, or SIGTERM where the application turns it into
    an exception) the staging folder is removed and ``dest`` is untouched; after
    SIGKILL the next writer removes it. The staging folder gets ``0777`` minus
    the umask, as ``mkdir`` would give.

    Parameters
    ----------
    dest : str or path-like
        Destination folder; checked as in :func:`check_folder_destination`,
        missing parent folders are created.
    name : str
        Manifest file name that marks a folder as this package's.
    tag : str
        Format tag of that manifest.
    listed : callable, optional
        Reader of another kind of manifest (see :func:`foreign_entries`).

    Yields
    ------
    pathlib.Path
        The staging folder.

    Raises
    ------
    ValueError
        If ``dest`` may not be written (the message names it).
    """
    dest = check_folder_destination(dest, name, tag, listed=listed)
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"folder {str(dest)!r}: cannot create its parent ({exc})") from exc
    with _locked(dest.parent):
        tmp = dest.with_name(f".{dest.name}{_TMP}{os.getpid()}-{secrets.token_hex(4)}")
        tmp.mkdir()
        fd = _open_dir(tmp) if fcntl is not None else None
        if fd is not None:
            _try_lock(fd)  # held while this writer lives: tells clean_stale it is not stale
        staged = os.lstat(tmp)
    try:
        _step("staged")
        os.chmod(tmp, 0o777 & ~umask())
        yield tmp
        _step("written")
        replace_folder(tmp, dest, name, tag, listed=listed)
        _step("replaced")
    finally:
        if fd is not None:
            os.close(fd)
        if _same(staged, tmp):  # only our own staging folder, never what a swap displaced
            shutil.rmtree(tmp, ignore_errors=True)
