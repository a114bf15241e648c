"""What every reader shares: turning library errors and raw arrays into Volumes."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from ..model import Volume, VolumeError
from .dtypes import to_supported


def dataset_name(path: str | Path) -> str:
    """Name shown to users: the file name without its (possibly double) extension."""
    p = Path(path)
    name = p.name
    for ext in (".nii.gz", ".nrrd", ".nhdr", ".nii", ".vti", ".npy", ".npz", ".raw", ".dat",
                ".tiff", ".tif", ".png"):
        if name.lower().endswith(ext) and len(name) > len(ext):
            return name[: -len(ext)]
    return name


def require_file(path: Path) -> None:
    """Fail with a message naming the file when it is missing or not a regular file."""
    if not path.exists():
        raise VolumeError(f"{path}: no such file")
    if not path.is_file():
        raise VolumeError(f"{path}: not a regular file")


@contextlib.contextmanager
def library_errors(path: str | Path, what: str) -> Iterator[None]:
    """Re-raise anything a third-party reader throws as a VolumeError naming the file.

    Why so broad: pynrrd, nibabel, pydicom and numpy signal a bad file with
    ValueError, KeyError, EOFError, zlib.error, struct.error, ... and callers
    (the gateway) must be able to catch one type and show the message.
    VolumeErrors pass through untouched.
    """
    try:
        yield
    except VolumeError:
        raise
    except MemoryError as e:
        raise VolumeError(f"{path}: not enough memory to read {what}") from e
    except Exception as e:  # noqa: BLE001 - see docstring
        detail = str(e) or type(e).__name__
        raise VolumeError(f"{path}: cannot read {what}: {detail}") from e


def spacing_or_default(spacing: Sequence[float] | None, path: str | Path) -> tuple[float, float, float]:
    """Validate a spacing triple, replacing absent/NaN/non-positive entries by 1.

    Why replace instead of fail: headers often leave spacing unknown (NaN in
    NRRD, 0 in NIfTI) and a unit voxel is the honest default; a user-given
    spacing is validated by :class:`Volume` itself.
    """
    if spacing is None:
        return (1.0, 1.0, 1.0)
    try:
        sp = [float(s) for s in spacing]
    except (TypeError, ValueError) as e:
        raise VolumeError(f"{path}: spacing must be three numbers, got {spacing!r}") from e
    if len(sp) != 3:
        raise VolumeError(f"{path}: spacing must be three numbers, got {spacing!r}")
    return tuple(s if np.isfinite(s) and s > 0 else 1.0 for s in sp)  # type: ignore[return-value]


def make_volume(data: np.ndarray, spacing: Sequence[float], path: str | Path,
                name: str | None = None, *, direction=None, origin=None, orientation: str | None = None) -> Volume:
    """Build a Volume from a (Z, Y, X) array of any numeric dtype, naming the file in errors.

    ``direction``/``origin`` (LPS, volume/model.py) default to what a file that says nothing
    means: the identity at the origin. A person who knows better names the axes when opening
    (``open_volume(..., orientation="RPI")``, ``volume.open {orientation}``).
    """
    if data.ndim > 3:
        # Trailing/leading singleton axes (a 4D NIfTI with one frame, NRRD "kinds: scalar") are harmless.
        data = data.reshape([n for n in data.shape if n != 1] or [1])
    if data.ndim != 3:
        raise VolumeError(f"{path}: expected a 3D scalar volume, got an array of shape {tuple(data.shape)}")
    data = to_supported(data, path)
    kw = {}
    if direction is not None:
        kw["direction"] = direction
        kw["orientation"] = orientation or "file"
    if origin is not None:
        kw["origin"] = origin
    try:
        return Volume(np.ascontiguousarray(data), spacing=tuple(spacing),  # type: ignore[arg-type]
                      name=name or dataset_name(path), source=str(path), **kw)
    except VolumeError as e:
        raise VolumeError(f"{path}: {e}") from e
