"""Upload of a volume into a 3D texture and the affine map from texel value back to data value."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..volume import Volume

if TYPE_CHECKING:  # planners import value_mapping and must stay GL-free
    import moderngl

# (texture dtype, scale A): data value = A * s + B for a sampled texel value s, with the
# offset B from the volume's value range (texel_offset): integer data is stored minus its
# minimum and float data minus its (float32) mid-range, so texel values are small and a
# narrow range far from zero keeps float32 precision (u16 at 65000-65003, floats near 1e6).
# u1/u2/i2 use normalised formats so they filter linearly (PLATFORM.md: 'u2' is an integer
# texture that cannot filter).
_FORMATS = {
    # u1 is widened to R16 ((v - B) * 257, so s = (v - B) / 255 exactly). Measured on llvmpipe
    # only: it interpolates R8 with 8-bit weights, up to 0.42 opacity error on a +-1-level TF
    # spike against the float64 reference (tests/test_accuracy.py); R16 filtering is exact to ~1e-5.
    "u1": ("nu2", 255.0),
    "u2": ("nu2", 65535.0),
    "i2": ("nu2", 65535.0),
    "f4": ("f4", 1.0),
}


def texel_offset(dtype: str, value_range: tuple[float, float]) -> float:
    """B of the texel mapping: the integer minimum, or the float32 mid-range of float data."""
    lo, hi = float(value_range[0]), float(value_range[1])
    if dtype == "f4":
        mid = 0.5 * (lo + hi)
        return float(np.float32(mid)) if np.isfinite(mid) else 0.0
    return float(np.floor(lo))


def value_mapping(volume: Volume) -> tuple[float, float]:
    """(A, B) with data value = A * s + B."""
    return dtype_mapping(volume.data.dtype.str.lstrip("<>|="), volume.value_range)


def dtype_mapping(dtype: str, value_range: tuple[float, float]) -> tuple[float, float]:
    """(A, B) for a volume dtype code (u1, u2, i2, f4) and its value range."""
    _, a = _FORMATS[dtype]
    return a, texel_offset(dtype, value_range)


def upload_volume(ctx: "moderngl.Context", volume: Volume) -> "moderngl.Texture3D":
    import moderngl
    key = volume.data.dtype.str.lstrip("<>|=")
    fmt, _ = _FORMATS[key]
    b = texel_offset(key, volume.value_range)
    data = volume.data
    if key == "f4":
        data = (data.astype(np.float64) - b).astype(np.float32) if b != 0.0 else data
    elif key == "u1":
        data = (data.astype(np.uint16) - np.uint16(b)) * np.uint16(257)
    else:
        data = (data.astype(np.int32) - int(b)).astype(np.uint16)
    tex = ctx.texture3d(volume.dims, 1, data.tobytes(), dtype=fmt)
    tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    tex.repeat_x = tex.repeat_y = tex.repeat_z = False  # clamp to edge: no wrap-around bleeding
    return tex
