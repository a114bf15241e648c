"""DICOM series: a directory of single-frame slices, stacked along the slice normal."""

from __future__ import annotations

import logging
from collections import defaultdict
from pathlib import Path

import numpy as np
import pydicom

from ..model import Volume, VolumeError
from ..paths import contained
from .common import library_errors, make_volume
from .dtypes import rescale
from .orientation import split_affine

log = logging.getLogger(__name__)


def is_dicom_file(path: Path) -> bool:
    """True for ``*.dcm`` or a file with the 'DICM' magic at byte 128 (files without extension)."""
    if path.suffix.lower() == ".dcm":
        return True
    if path.suffix or not path.is_file():
        return False
    try:
        with open(path, "rb") as fh:
            fh.seek(128)
            return fh.read(4) == b"DICM"
    except OSError:
        return False


def dicom_files(directory: Path) -> list[Path]:
    """The DICOM files directly inside a directory (not recursive)."""
    # Entries that are symlinks out of the folder are not part of the series (paths.py).
    entries = contained(directory, [p for p in directory.iterdir() if not p.name.startswith(".")])
    return sorted(p for p in entries if is_dicom_file(p))


def _is_image(ds: pydicom.Dataset) -> bool:
    """True for an image object (it has Rows, or an '... Image Storage' SOP class)."""
    meta = getattr(ds, "file_meta", None)
    sop = ds.get("SOPClassUID") or (meta.get("MediaStorageSOPClassUID") if meta is not None else None)
    return "Rows" in ds or "Image Storage" in str(getattr(sop, "name", ""))


def _slice_position(ds: pydicom.Dataset) -> float | None:
    """Position of a slice along its normal: ImagePositionPatient · (row × column direction)."""
    ipp = ds.get("ImagePositionPatient")
    iop = ds.get("ImageOrientationPatient")
    if ipp is None or iop is None or len(ipp) != 3 or len(iop) != 6:
        return None
    row, col = np.asarray(iop[:3], dtype=np.float64), np.asarray(iop[3:], dtype=np.float64)
    return float(np.dot(np.asarray(ipp, dtype=np.float64), np.cross(row, col)))


def read_dicom_series(directory: str | Path) -> Volume:
    """Read a DICOM series from a directory.

    Slices are ordered by ImagePositionPatient projected on the slice normal,
    falling back to InstanceNumber when positions are missing. Spacing is
    (PixelSpacing[1], PixelSpacing[0], median position step); without
    positions the slice step is SpacingBetweenSlices or SliceThickness.
    Rescale slope/intercept are applied when they are not the identity.
    With positions, orientation comes from ImageOrientationPatient and the first slice's
    ImagePositionPatient (LPS, volume/model.py); without, the series has none (identity).
    When the directory holds several series the one with the most slices is
    read (PACS exports often add a localiser) and the choice is logged.
    """
    directory = Path(directory)
    if not directory.is_dir():
        raise VolumeError(f"{directory}: no such directory")
    files = dicom_files(directory)
    if not files:
        raise VolumeError(f"{directory}: no DICOM files (*.dcm) in the directory")
    series: dict[str, list[tuple[Path, pydicom.Dataset]]] = defaultdict(list)
    for f in files:
        with library_errors(f, "DICOM"):
            ds = pydicom.dcmread(str(f), force=True)
        if "PixelData" in ds:
            series[str(ds.get("SeriesInstanceUID", ""))].append((f, ds))
        elif _is_image(ds):
            # pydicom reads a truncated slice "successfully", only without its pixel data.
            raise VolumeError(f"{f}: image slice without pixel data (truncated file?)")
        # else: DICOMDIR, presentation states, reports: no voxels, skipped
    if not series:
        raise VolumeError(f"{directory}: no DICOM file in the directory holds pixel data")
    uid, slices = max(series.items(), key=lambda kv: len(kv[1]))
    if len(series) > 1:
        log.warning("%s: %d series found, reading %s (%d slices)", directory, len(series), uid, len(slices))
    if len(slices) < 2:
        raise VolumeError(f"{directory}: a DICOM series needs at least 2 slices, found {len(slices)}")

    positions = [_slice_position(ds) for _, ds in slices]
    if all(p is not None for p in positions):
        order = np.argsort(np.asarray(positions, dtype=np.float64), kind="stable")
        steps = np.diff(np.sort(np.asarray(positions, dtype=np.float64)))
        if np.any(steps == 0):
            raise VolumeError(f"{directory}: two slices share one ImagePositionPatient (mixed series?)")
        dz = float(np.median(steps))
        if steps.max() > 1.01 * steps.min():
            # A missing slice or a mixed acquisition: the volume will be stretched there.
            log.warning("%s: uneven slice steps %.4g..%.4g, using the median %.4g",
                        directory, steps.min(), steps.max(), dz)
    else:
        order = np.argsort([int(ds.get("InstanceNumber", 0) or 0) for _, ds in slices], kind="stable")
        first = slices[0][1]
        dz = float(first.get("SpacingBetweenSlices") or first.get("SliceThickness") or 1.0)
    slices = [slices[i] for i in order]

    first = slices[0][1]
    shape = (int(first.Rows), int(first.Columns))
    if int(first.get("SamplesPerPixel", 1)) != 1 or int(first.get("NumberOfFrames", 1) or 1) != 1:
        raise VolumeError(f"{slices[0][0]}: only single-frame greyscale DICOM slices are supported")
    planes = []
    slopes, intercepts = [], []
    for f, ds in slices:
        if (int(ds.Rows), int(ds.Columns)) != shape:
            raise VolumeError(f"{f}: slice is {ds.Columns}x{ds.Rows}, the series is {shape[1]}x{shape[0]}")
        with library_errors(f, "DICOM pixel data"):
            planes.append(ds.pixel_array)
        slopes.append(float(ds.get("RescaleSlope", 1.0) or 1.0))
        intercepts.append(float(ds.get("RescaleIntercept", 0.0) or 0.0))
    data = rescale(np.stack(planes), slopes, intercepts, directory)

    ps = first.get("PixelSpacing")
    # PixelSpacing is (row spacing, column spacing) = (Y, X).
    sx, sy = (float(ps[1]), float(ps[0])) if ps is not None and len(ps) == 2 else (1.0, 1.0)
    spacing = (sx, sy, abs(dz) or 1.0)
    if all(p is not None for p in positions):
        # Patient space is LPS already. ImageOrientationPatient is (row direction: the way the
        # column index i grows, column direction: the way the row index j grows); slices were
        # sorted along their normal row x column, so k grows along it; the origin is the first
        # slice's ImagePositionPatient (the centre of its first pixel).
        iop = np.asarray(first.ImageOrientationPatient, dtype=np.float64)
        normal = np.cross(iop[:3], iop[3:])
        m = np.stack([iop[:3], iop[3:], normal / (np.linalg.norm(normal) or 1.0)], axis=1) * np.asarray(spacing)
        with library_errors(directory, "DICOM orientation"):
            spacing, direction, origin = split_affine(m, np.asarray(first.ImagePositionPatient, dtype=np.float64),
                                                      directory, "ImageOrientationPatient")
        return make_volume(data, spacing, directory, direction=direction, origin=origin, orientation="dicom")
    return make_volume(data, spacing, directory)
