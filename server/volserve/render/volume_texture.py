"""Upload of a volume into a 3D texture and the affine map from texel value back to data value."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..volume import Volume

if TYPE_CHECKING:  # planners import value_mapping and must stay GL-free
    import moderngl

# (texture dtype, scale A, offset B): data value = A * s + B for a sampled texel value s.
# u1/u2 use normalised formats so they filter linearly (PLATFORM.md: 'u2' is an integer
# texture that cannot filter); i2 is offset into the unsigned range.
_FORMATS = {
    # u1 is widened to R16 (v * 257, so s = v / 255 exactly): llvmpipe (and NVIDIA's
    # 8-bit-fraction filtering) interpolate R8 with 8-bit weights, an error of up to 0.12 in
    # opacity against the float64 reference on sharp TFs; R16 filtering is exact to ~1e-5.
    "u1": ("nu2", 255.0, 0.0),
    "u2": ("nu2", 65535.0, 0.0),
    "i2": ("nu2", 65535.0, -32768.0),
    "f4": ("f4", 1.0, 0.0),
}


def value_mapping(volume: Volume) -> tuple[float, float]:
    """(A, B) with data value = A * s + B."""
    return dtype_mapping(volume.data.dtype.str.lstrip("<>|="))


def dtype_mapping(dtype: str) -> tuple[float, float]:
    """(A, B) for a volume dtype code (u1, u2, i2, f4)."""
    _, a, b = _FORMATS[dtype]
    return a, b


def upload_volume(ctx: "moderngl.Context", volume: Volume) -> "moderngl.Texture3D":
    import moderngl
    key = volume.data.dtype.str.lstrip("<>|=")
    fmt, _, _ = _FORMATS[key]
    data = volume.data
    if key == "i2":
        data = (data.astype(np.int32) + 32768).astype(np.uint16)
    elif key == "u1":
        data = data.astype(np.uint16) * np.uint16(257)
    tex = ctx.texture3d(volume.dims, 1, data.tobytes(), dtype=fmt)
    tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    tex.repeat_x = tex.repeat_y = tex.repeat_z = False  # clamp to edge: no wrap-around bleeding
    return tex
