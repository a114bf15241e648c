"""The one containment check: every path a client names or a file header names goes through here.

``volume.open`` paths are resolved inside the data directory; the side files a reader
opens (NRRD ``data file:``, the ``ObjectFileName`` of a ``.dat``, the slices of a DICOM or
image-stack folder) are resolved inside the folder of the header or series that names
them. Resolving follows symlinks *before* the check, so ``../``, absolute paths, and
links pointing out are all refused by the same comparison.

Why the header's folder and not the data directory for side files: a reader does not
know the data directory (the render worker reloads volumes in another process from the
path alone), and the header's folder lies inside the data directory whenever the header
does, so the rule is at least as strict and needs no plumbing. A dataset whose header
reaches into a sibling folder (``data file: ../raw/x.raw``) is refused with a message
saying so; move the header beside its data.

Errors are :class:`PathError` (a :class:`~.model.VolumeError`), with a ``kind`` the
gateway maps to wire errors (``net/volumes.py``): ``outside`` (-32003), ``bad name``
(-32602: NUL, undecodable, too long), ``missing``, ``loop`` and ``unreadable`` (-32004).
"""

from __future__ import annotations

import errno
import os
from pathlib import Path

from .model import VolumeError

#: Longest path we try to resolve, in bytes: Linux's PATH_MAX. Longer names cannot be
#: opened anyway; refusing them up front keeps the OS error (ENAMETOOLONG) out of the way.
MAX_PATH_BYTES = 4096
#: Longest single path component, in bytes: NAME_MAX on every file system we serve from.
MAX_NAME_BYTES = 255


class PathError(VolumeError):
    """A path that cannot be used; ``kind``: ``outside``, ``bad name``, ``missing``, ``loop``, ``unreadable``."""

    def __init__(self, message: str, kind: str) -> None:
        super().__init__(message)
        self.kind = kind


def check_name(name: str | os.PathLike, what: str = "path") -> bytes:
    """The file-system bytes of ``name``, or a ``bad name`` PathError (NUL, lone surrogate, too long)."""
    text = os.fspath(name)
    if isinstance(text, bytes):
        raw = text
    else:
        try:
            # surrogateescape: names volume.list reported from undecodable bytes round-trip;
            # any other lone surrogate cannot name a file.
            raw = os.fsencode(text)
        except UnicodeEncodeError:
            raise PathError(f"{what} {text!r} is not valid text (a lone surrogate?)", "bad name") from None
    if b"\x00" in raw:
        raise PathError(f"{what} contains a NUL character", "bad name")
    if len(raw) > MAX_PATH_BYTES:
        raise PathError(f"{what} is {len(raw)} bytes long; the most is {MAX_PATH_BYTES}", "bad name")
    longest = max((len(p) for p in raw.split(b"/")), default=0)
    if longest > MAX_NAME_BYTES:
        raise PathError(f"{what} has a component of {longest} bytes; the most is {MAX_NAME_BYTES}", "bad name")
    return raw


def is_inside(root: Path, target: Path) -> bool:
    """True when the already-resolved ``target`` is ``root`` or lies below it."""
    return target == root or root in target.parents


def resolve_inside(root: str | os.PathLike, name: str | os.PathLike, *, what: str = "path",
                   must_exist: bool = False) -> Path:
    """Resolve ``name`` relative to ``root`` (following symlinks) and require the result inside ``root``.

    Args:
        root: the folder that confines the name (resolved here too).
        name: relative or absolute; absolute names must still land inside ``root``.
        what: how messages call the name (``"path"``, ``"data file 'x.raw'"``).
        must_exist: also require that the target exists.

    Raises:
        PathError: ``bad name``, ``outside``, ``loop`` or (with ``must_exist``) ``missing``.
    """
    check_name(name, what)
    base = Path(root).resolve()
    try:
        target = (base / name).resolve()
    except RuntimeError:  # Python < 3.13 raises this for a symlink loop in non-strict mode
        raise PathError(f"{what} {os.fspath(name)!r} cannot be resolved: symlink loop", "loop") from None
    except OSError as e:
        raise _os_error(name, what, e) from None
    if not is_inside(base, target):
        raise PathError(f"{what} {os.fspath(name)!r} is outside the folder it must stay in", "outside")
    if must_exist:
        try:
            target.stat()
        except OSError as e:
            raise _os_error(name, what, e) from None
    return target


def side_file(header: str | os.PathLike, name: str | os.PathLike, what: str = "data file") -> Path:
    """A file named inside a header (or a series folder's entry), confined to the header's folder."""
    header = Path(header)
    try:
        return resolve_inside(header.parent, name, what=f"{what} {os.fspath(name)!r} of {header.name}")
    except PathError as e:
        if e.kind == "outside":
            raise PathError(f"{header}: {what} {os.fspath(name)!r} lies outside the folder of {header.name}; "
                            "a header may only read files beside or below it", "outside") from None
        raise PathError(f"{header}: {e}", e.kind) from None


def contained(folder: str | os.PathLike, entries: list[Path]) -> list[Path]:
    """The entries of a folder listing whose targets stay inside it (symlinked slices pointing out are dropped)."""
    base = Path(folder).resolve()
    out = []
    for p in entries:
        try:
            if is_inside(base, p.resolve()):
                out.append(p)
        except (OSError, RuntimeError):
            continue
    return out


def _os_error(name: str | os.PathLike, what: str, e: OSError) -> PathError:
    shown = repr(os.fspath(name))
    if e.errno == errno.ELOOP:
        return PathError(f"{what} {shown} cannot be resolved: symlink loop", "loop")
    if e.errno == errno.ENAMETOOLONG:
        return PathError(f"{what} {shown} is too long for the file system", "bad name")
    if e.errno in (errno.ENOENT, errno.ENOTDIR):
        return PathError(f"{what} {shown}: no such file or folder", "missing")
    return PathError(f"{what} {shown}: {e.strerror or e}", "unreadable")


__all__ = ["MAX_NAME_BYTES", "MAX_PATH_BYTES", "PathError", "check_name", "contained", "is_inside",
           "resolve_inside", "side_file"]
