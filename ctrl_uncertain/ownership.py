"""Which folders the package may replace: its own (a manifest lists them), empty or new ones.

A folder of outputs carries a manifest (written last by
:func:`ctrl_uncertain.atomic.write_manifest`) that lists every file and subfolder the
run wrote. Only a folder that does not exist, is empty, or holds exactly what its
manifest lists may be replaced; a user's folder, the working folder, ``/`` or an
existing file never is. The checks here only read; the replacement itself is in
:mod:`ctrl_uncertain.atomic`.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from os import PathLike
from pathlib import Path

__all__ = ["check_destination", "foreign_entries", "refusal"]


def _listed(folder: Path, name: str, tag: str) -> set[str] | None:
    try:
        doc = json.loads((folder / name).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != tag:
        return None
    files = doc.get("files")
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        return None
    return set(files)


def foreign_entries(
    folder: Path, name: str, tag: str, listed: Callable[[Path], set[str] | None] | None = None
) -> list[str]:
    """Entries of ``folder`` that this package did not write (empty: safe to replace).

    A folder is this package's when its manifest ``name`` (format ``tag``) lists
    every file and subfolder in it; an empty folder is also safe to replace.

    Parameters
    ----------
    folder : pathlib.Path
        An existing folder.
    name : str
        Manifest file name.
    tag : str
        Its format tag.
    listed : callable, optional
        ``listed(folder) -> set of relative paths or None`` reading another kind of
        manifest (default: the ``"files"`` list of :func:`write_manifest`).

    Returns
    -------
    list of str
        Relative paths not accounted for (sorted, at most 5; every entry when the
        folder has no valid manifest).
    """
    entries = []
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        entries += [(rel / d).as_posix() for d in dirs] + [(rel / f).as_posix() for f in files]
    if not entries:
        return []
    owned = listed(folder) if listed is not None else _listed(folder, name, tag)
    return sorted(e for e in entries if owned is None or e not in owned)[:5]


def refusal(path: Path, name: str, tag: str, foreign: list[str], listed=None) -> ValueError:
    """The error refusing to replace ``path``, naming what in it is not the package's.

    Parameters
    ----------
    path : pathlib.Path
        The folder.
    name : str
        Manifest file name.
    tag : str
        Its format tag.
    foreign : list of str
        Entries not accounted for (:func:`foreign_entries`).
    listed : callable, optional
        Reader of another kind of manifest.

    Returns
    -------
    ValueError
        To raise.
    """
    what = ", ".join(map(repr, foreign))
    if (listed(path) if listed is not None else _listed(path, name, tag)) is not None:
        what += ", which no run of ctrl_uncertain wrote"
    else:
        what += f" and no valid {name}: ctrl_uncertain did not write it"
    return ValueError(
        f"folder {str(path)!r}: refusing to replace it: it holds {what}. Outputs go only "
        "into a new or empty folder or one an earlier run wrote; choose another folder or "
        "move those files away"
    )


def check_destination(
    dest: str | PathLike,
    name: str,
    tag: str,
    *,
    listed: Callable[[Path], set[str] | None] | None = None,
) -> Path:
    """Check, before any work, that a folder of outputs may be written at ``dest``.

    Refused (the message names the path): an empty path, a file-system root, the
    working folder or one that contains it, an existing file, and an existing
    folder that is not empty and not written by this package (see
    :func:`foreign_entries`). The nearest existing parent must be a writable
    folder (checked by creating and removing a probe folder in it).

    Parameters
    ----------
    dest : str or path-like
        Destination folder.
    name : str
        File name of the manifest that marks a folder as this package's.
    tag : str
        Format tag of that manifest.
    listed : callable, optional
        Reader of another kind of manifest (see :func:`foreign_entries`).

    Returns
    -------
    pathlib.Path
        The destination, absolute.

    Raises
    ------
    ValueError
        If the destination may not be written.
    """
    raw = os.fspath(dest)
    if not isinstance(raw, str) or not raw.strip():
        raise ValueError(f"folder: expected a folder name, got {raw!r}")
    path = Path(raw).expanduser().absolute()
    resolved = path.resolve()
    if resolved == Path(resolved.anchor):
        raise ValueError(f"folder {raw!r}: refusing to write outputs over the root {resolved}")
    cwd = Path.cwd().resolve()
    if resolved == cwd or resolved in cwd.parents:
        raise ValueError(
            f"folder {raw!r}: refusing to replace {str(resolved)!r}: it is the working "
            "folder or contains it; name a new folder for the outputs"
        )
    if path.is_symlink() and not path.exists():
        raise ValueError(f"folder {str(path)!r}: is a broken symbolic link")
    if resolved.exists():
        if not resolved.is_dir():
            raise ValueError(
                f"folder {str(resolved)!r}: exists and is not a folder; refusing to replace it"
            )
        foreign = foreign_entries(resolved, name, tag, listed)
        if foreign:
            raise refusal(resolved, name, tag, foreign, listed)
    _probe_writable(resolved)
    return resolved


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if candidate.exists():
            return candidate
    return Path(path.anchor)  # pragma: no cover - the root always exists


def _probe_writable(dest: Path) -> None:
    base = _nearest_existing(dest.parent)
    if not base.is_dir():
        raise ValueError(f"folder {str(dest)!r}: {str(base)!r} is not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".ctrl_uncertain-probe-", dir=base))
    except OSError as exc:
        raise ValueError(
            f"folder {str(dest)!r}: cannot write in {str(base)!r} ({exc.strerror or exc})"
        ) from exc
