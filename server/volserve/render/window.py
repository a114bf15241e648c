"""Windows: data value → grey for slices and projections, and the automatic window of projections.

A window (center c, width w, data units) maps a value v to y = clamp((v − c)/w + 0.5, 0, 1)
(render/slice_options.py), a display grey level: frames hold linear light, so the shaders
store display_linear(y) and the frame's 8-bit sRGB encoding shows round(255 y). Shaders see it in texel units s (v = A s + B, the texture's
value mapping) as y = clamp((s − s_c) k + 0.5, 0, 1) with s_c = (c − B)/A, k = A/w (the
difference first, as include/lut.glsl does: no large terms that cancel in float32).

``render.window: "auto"`` for a MIP, MinIP or average projection takes the window from the data
the rays see: the same projection along each of the three voxel axes, through the crop box,
computed on the voxels (:func:`projection_window`); the window spans the 1st to 99th
percentile of each axis's projected values (the median of the three axes' ends), so it does
not move while the camera orbits. A slice's
automatic window is the volume's value range. When the projected values are all equal the
window is centred on that value (the image is uniform mid-grey, not black: the data are constant
along every ray, e.g. MinIP of a volume with background on every ray).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .resources import BuildContext, Node
from .slice_options import Window

#: Voxels above this are strided for the automatic window (the percentile barely moves).
AUTO_WINDOW_MAX_VOXELS = 1 << 24
PERCENTILES = (1.0, 99.0)


def window_of_range(lo: float, hi: float) -> Window:
    """The window spanning [lo, hi]; a degenerate range gives a narrow window centred on it."""
    lo, hi = float(lo), float(hi)
    width = hi - lo
    floor = max(abs(lo), abs(hi), 1.0) * 1e-6
    return Window(0.5 * (lo + hi), width if width > floor else floor)


def texel_window(window: Window, value_mapping: tuple[float, float]) -> tuple[float, float]:
    """(s_c, k) with y = (s − s_c) k + 0.5 for texel values s (v = A s + B)."""
    a, b = value_mapping
    return ((window.center - b) / a, a / window.width)


def cropped_block(data: np.ndarray, crop) -> np.ndarray:
    """The voxels inside the normalised crop box (Z, Y, X), at least one per axis."""
    if crop is None:
        return data
    (x0, y0, z0), (x1, y1, z1) = crop
    out = data
    for axis, (a, b) in zip((2, 1, 0), ((x0, x1), (y0, y1), (z0, z1))):
        n = data.shape[axis]
        i0 = int(np.ceil(a * (n - 1) - 1e-9))
        i1 = max(i0, int(np.floor(b * (n - 1) + 1e-9)))
        out = np.take(out, np.arange(i0, i1 + 1), axis=axis)
    return out


def projection_window(data: np.ndarray, compositing: str, crop=None) -> Window:
    """The automatic window of a ``compositing`` projection (mip, minip, average) of ``data``."""
    block = cropped_block(data, crop)
    stride = 1
    while block[::stride, ::stride, ::stride].size > AUTO_WINDOW_MAX_VOXELS:
        stride += 1
    block = block[::stride, ::stride, ::stride]
    parts = []
    for axis in range(3):
        if compositing == "mip":
            parts.append(block.max(axis=axis).ravel())
        elif compositing == "minip":
            parts.append(block.min(axis=axis).ravel())
        elif compositing == "average":
            parts.append(block.mean(axis=axis, dtype=np.float64).ravel())
        else:
            raise ValueError(f"no automatic window for compositing {compositing!r}")
    # Per axis the 1st and 99th percentile; then the median over the three axes, so one axis
    # whose rays see something else (the top of a head, a table) does not set the window alone.
    ends = np.array([np.percentile(p.astype(np.float64), PERCENTILES) for p in parts])
    lo, hi = np.median(ends[:, 0]), np.median(ends[:, 1])
    return window_of_range(lo, max(hi, lo))


def window_for(window, volume_value_range, value_mapping) -> tuple[float, float]:
    """(s_c, k) of an explicit :class:`Window` or, for "auto", of the value range (slices)."""
    w = window if isinstance(window, Window) else window_of_range(*volume_value_range)
    return texel_window(w, value_mapping)


@dataclass(frozen=True)
class ProjectionWindow(Node):
    """The automatic window of a projection: (s_c, k) in texel units as a 1x1 RG float texture.

    Keyed by what it depends on: the voxels, the compositing form and the crop box.
    """

    volume: int
    compositing: str
    crop: Any = None
    kind: ClassVar[str] = "projection_window"

    def build(self, ctx: BuildContext) -> Any:
        import moderngl

        from .volume_texture import value_mapping
        vol = ctx.volume(self.volume)
        sc, k = texel_window(projection_window(vol.data, self.compositing, self.crop), value_mapping(vol))
        tex = ctx.gl.texture((1, 1), 2, np.array([sc, k], dtype=np.float32).tobytes(), dtype="f4")
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return tex

    def nbytes(self, value: Any) -> int:
        return 8


@dataclass(frozen=True)
class ColormapLut(Node):
    """A colormap (tf/colormaps.py) sampled at 256 texel centres as a linearly filtered RGBA texture."""

    name: str
    entries: int = 256
    kind: ClassVar[str] = "colormap_lut"

    def build(self, ctx: BuildContext) -> Any:
        import moderngl

        from ..tf.colormaps import colormap
        rgb = colormap(self.name)(np.linspace(0.0, 1.0, self.entries))
        data = np.concatenate([rgb, np.ones((self.entries, 1))], axis=1).astype(np.float32)
        tex = ctx.gl.texture((self.entries, 1), 4, data.tobytes(), dtype="f4")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        return tex

    def nbytes(self, value: Any) -> int:
        return self.entries * 16


#: The compositing forms whose result is one value per ray, windowed by ``render.window``.
PROJECTIONS = ("mip", "minip", "average")


def projection_feature(opts, volume, f) -> bool:
    """Defines, resources and uniforms of a windowed MIP/MinIP/average (raycast.frag with
    include/window.glsl); False (nothing added) for other forms and for ``window: "tf"`` (the TF
    classifies the projected value): then the caller binds the TF."""
    if opts.compositing not in PROJECTIONS or opts.window == "tf":
        return False
    from .nodes import VolumeTexture
    f.resources["u_volume"] = VolumeTexture(volume.version)
    if isinstance(opts.window, Window):
        f.defines["WINDOW"] = True
        f.uniforms["u_window_k"] = texel_window(opts.window, volume.value_mapping)
    else:
        f.defines["WINDOW_AUTO"] = True
        crop = None if opts.crop is None else tuple(tuple(float(c) for c in v) for v in opts.crop)
        f.resources["u_window"] = ProjectionWindow(volume.version, opts.compositing, crop)
    return True


_AUTO_CACHE: dict[tuple, Window] = {}


def projection_window_of(volume, compositing: str, crop=None) -> Window:
    """:func:`projection_window` of a Volume, remembered by (volume version, form, crop) for the
    float64 reference, which asks once per batch of rays."""
    key = (volume.version, compositing, None if crop is None else tuple(map(tuple, crop)))
    if key not in _AUTO_CACHE:
        if len(_AUTO_CACHE) > 64:
            _AUTO_CACHE.clear()
        _AUTO_CACHE[key] = projection_window(volume.data, compositing, crop)
    return _AUTO_CACHE[key]


def grey(values, window: Window):
    """The window applied to data values (numpy): display grey, as include/window.glsl's window_grey."""
    return np.clip((np.asarray(values, dtype=np.float64) - window.center) / window.width + 0.5, 0.0, 1.0)


def display_linear(y):
    """Display (sRGB-encoded) values -> linear light, include/window.glsl's display_linear: a frame
    holding it shows grey level round(255 y) once encoded to 8-bit sRGB (render/encode.py)."""
    y = np.clip(np.asarray(y, dtype=np.float64), 0.0, 1.0)
    return np.where(y > 0.04045, ((y + 0.055) / 1.055) ** 2.4, y / 12.92)


#: Window/level presets in Hounsfield units (the common radiology settings), offered for CT in HU
#: only (``volume.info.modality.hounsfield``, tf/modality.py).
WINDOW_PRESETS: dict[str, Window] = {
    "brain": Window(40.0, 80.0),
    "bone": Window(400.0, 1800.0),
    "lung": Window(-600.0, 1500.0),
    "abdomen": Window(50.0, 400.0),
}


def window_presets_json() -> dict:
    """``server.hello`` capabilities.windows: ``{name: {center, width, units: "HU"}}``."""
    return {name: {**w.to_json(), "units": "HU"} for name, w in WINDOW_PRESETS.items()}
