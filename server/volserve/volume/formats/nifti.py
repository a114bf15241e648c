"""NIfTI-1/2 volumes (``.nii``, ``.nii.gz``) through nibabel."""

from __future__ import annotations

from pathlib import Path

import nibabel
import numpy as np

from ..model import Volume, VolumeError
from .common import library_errors, make_volume, require_file, spacing_or_default
from .dtypes import rescale
from .orientation import ras_affine_to_lps, split_affine


def read_nifti(path: str | Path) -> Volume:
    """Read a 3D NIfTI image; nibabel indexes (X, Y, Z), so the array is transposed to (Z, Y, X).

    Spacing comes from the header's zooms (pixdim). ``scl_slope``/``scl_inter``
    are applied only when they are not the identity, keeping integer voxels
    integer where possible (see :func:`~.dtypes.rescale`).

    Orientation: the sform when its code is non-zero, else the qform when its code is
    non-zero (the NIfTI-1 rule, as nibabel's ``get_best_affine``), converted from RAS to
    LPS; spacing then comes from that affine's column norms. With both codes 0 the file
    says nothing about orientation (the identity, volume/model.py).
    """
    path = Path(path)
    require_file(path)
    with library_errors(path, "NIfTI"):
        img = nibabel.load(str(path))
        proxy = img.dataobj
        # get_unscaled keeps the on-disk type; np.asarray(proxy) would give float64 for any scaling.
        raw = np.asarray(proxy.get_unscaled()) if hasattr(proxy, "get_unscaled") else np.asarray(proxy)
        slope = getattr(proxy, "slope", 1.0)
        inter = getattr(proxy, "inter", 0.0)
        zooms = img.header.get_zooms()
        affine, source = _affine(img.header)
    if raw.ndim > 3:
        if any(n != 1 for n in raw.shape[3:]):
            raise VolumeError(f"{path}: expected a 3D NIfTI image, got shape {raw.shape} (a time series?)")
        raw = raw.reshape(raw.shape[:3])
    if raw.ndim != 3:
        raise VolumeError(f"{path}: expected a 3D NIfTI image, got shape {raw.shape}")
    # NaN slope means "no scaling" in the NIfTI standard.
    slope = 1.0 if slope is None or not np.isfinite(slope) or slope == 0 else float(slope)
    inter = 0.0 if inter is None or not np.isfinite(inter) else float(inter)
    data = np.ascontiguousarray(raw.transpose(2, 1, 0))
    data = rescale(data, slope, inter, path)
    if affine is None:
        return make_volume(data, spacing_or_default(list(zooms[:3]), path), path)
    m, origin = ras_affine_to_lps(affine)
    spacing, direction, origin = split_affine(m, origin, path, source)
    return make_volume(data, spacing, path, direction=direction, origin=origin, orientation=f"nifti-{source}")


def _affine(header) -> tuple[np.ndarray | None, str]:
    """(index → RAS affine, "sform"/"qform") of a NIfTI header, or (None, "") when neither code is set."""
    sform_code = int(header.get("sform_code", 0)) if "sform_code" in header else 0
    qform_code = int(header.get("qform_code", 0)) if "qform_code" in header else 0
    if sform_code > 0:
        return np.asarray(header.get_sform(), dtype=np.float64), "sform"
    if qform_code > 0:
        return np.asarray(header.get_qform(), dtype=np.float64), "qform"
    return None, ""
