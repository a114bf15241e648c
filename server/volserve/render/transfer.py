"""The TF as the renderers see it: a table of (r, g, b, alpha) whose size follows the TF and the data.

The float64 reference never reads this table: it evaluates the TF exactly
(:func:`exact_classification`). The renderers' table is an approximation with a stated
error (:attr:`SampledTf.max_error`), sized so that error is small:

* integer data (u1, u2, i2): one entry per integer level over the part of the TF domain
  the data reaches, refined to 2, 4, ... entries per level while the error at the TF's
  breakpoints exceeds :data:`TABLE_TOLERANCE` (a TF peak one level wide is then exact);
* float data: 4096 entries, doubled while the error exceeds the tolerance.

Both stop at :data:`MAX_ENTRIES`. Entries are laid out in rows of :data:`LUT_ROW` texels
that overlap by one (the last entry of a row is the first of the next), so hardware linear
filtering inside a row is exact and tables longer than GL's texture width still filter.
The table holds opacity per reference step, not tau: TFs are piecewise linear in opacity,
so linear filtering reproduces them exactly between entries that straddle no breakpoint;
shaders take tau*D0 = -ln(1 - alpha) per sample.
"""

from __future__ import annotations

import json
import math
import weakref
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..tf import TransferFunction
from ..volume import Volume

#: Entries of a float volume's table before refinement (4096 resolves 12-bit-like detail).
LUT_SIZE = 4096
#: Refinement stops here: 2^18 entries x 16 bytes = 4 MiB of texture.
MAX_ENTRIES = 1 << 18
#: Refine the table while its error (premultiplied RGBA of one reference step) exceeds this.
TABLE_TOLERANCE = 1e-3
#: Texels per LUT texture row (every GL 4.3 implementation allows 16384).
LUT_ROW = 4096
#: TF opacity is clamped below 1 so tau = -ln(1 - alpha)/D0 stays finite (DESIGN.md, Numerics):
#: one opaque reference step then has optical depth ln(1e6) ~ 13.8, i.e. transmittance 1e-6.
ALPHA_MAX = 1.0 - 1e-6
INTEGER_DTYPES = ("u1", "u2", "i2")


@dataclass(frozen=True)
class SampledTf:
    domain: tuple[float, float]   # data values of the first and last entry
    rgba: np.ndarray              # (n, 4) float64 straight rgb and alpha per reference step (float32 values)
    max_error: float = 0.0        # max |table - exact| in premultiplied RGBA of one reference step

    @property
    def tau(self) -> np.ndarray:
        """(n,) optical depth of one reference step D0 at the entries."""
        return -np.log1p(-self.rgba[:, 3])

    @property
    def entries(self) -> int:
        return int(self.rgba.shape[0])

    @property
    def nbytes(self) -> int:
        return int(self.rgba.nbytes)

    @property
    def rows(self) -> int:
        """Texture rows of :data:`LUT_ROW` texels overlapping by one entry."""
        return texture_rows(self.entries)

    @property
    def texture_data(self) -> np.ndarray:
        """(rows, width, 4) float32 of (r, g, b, alpha), rows overlapping by one entry."""
        flat = self.rgba.astype(np.float32)
        n = flat.shape[0]
        width = texture_width(n)
        rows = texture_rows(n)
        out = np.empty((rows, width, 4), np.float32)
        for r in range(rows):
            seg = flat[r * (width - 1): r * (width - 1) + width]
            out[r, :len(seg)] = seg
            out[r, len(seg):] = flat[-1]
        return out


def texture_width(n: int) -> int:
    return min(n, LUT_ROW)


def texture_rows(n: int) -> int:
    w = texture_width(n)
    return 1 if n <= w else int(math.ceil((n - 1) / (w - 1)))


def tf_domain(tf: TransferFunction, value_range: tuple[float, float]) -> tuple[float, float]:
    """The TF's resolved domain (planners need it without building)."""
    lo, hi = (float(v) for v in tf.resolved(value_range).domain)
    if not hi > lo:
        hi = lo + 1.0  # constant volume: any non-empty domain maps it to the first entry
    return lo, hi


def exact_classification(tf: TransferFunction, value_range: tuple[float, float],
                         values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The TF evaluated exactly at data ``values``: (straight rgb (..., 3), tau*D0 (...)), float64.

    Values outside the TF's domain take its end values (the table's clamp-to-edge
    convention, ``TransferFunction.lut``); opacity is clamped to :data:`ALPHA_MAX`.
    """
    resolved = tf.resolved(value_range)
    lo, hi = tf_domain(tf, value_range)
    rgba = resolved.evaluate(np.clip(np.asarray(values, dtype=np.float64), lo, hi))
    alpha = np.clip(rgba[..., 3], 0.0, ALPHA_MAX)
    return rgba[..., :3], -np.log1p(-alpha)


def table_grid(tf: TransferFunction, value_range: tuple[float, float], dtype: str,
               per_level: int = 1, n: int = LUT_SIZE) -> tuple[float, float, int]:
    """(first value, last value, entries) of a table: integer data by levels, float data by ``n``."""
    lo, hi = tf_domain(tf, value_range)
    vmin, vmax = float(value_range[0]), float(value_range[1])
    # Only the part of the domain the data reaches matters: samples never leave [vmin, vmax].
    a, b = max(lo, vmin), min(hi, vmax)
    if not b > a:
        a, b = vmin, vmax
    if dtype in INTEGER_DTYPES:
        a, b = math.floor(a), math.ceil(b)
        if not b > a:
            b = a + 1
        return float(a), float(b), int(b - a) * per_level + 1
    if not b > a:
        b = a + 1.0
    return a, b, n


def _breakpoints(tf: TransferFunction, a: float, b: float) -> np.ndarray:
    xs = [p.x for p in tf.points] + list(tf.resolved((a, b)).domain or ())
    xs = np.array([x for x in xs if a < x < b], dtype=np.float64)
    eps = 1e-9 * max(abs(a), abs(b), b - a)
    return np.concatenate([xs - eps, xs, xs + eps]) if xs.size else xs


def _premultiplied(rgb: np.ndarray, tau: np.ndarray) -> np.ndarray:
    alpha = -np.expm1(-tau)
    return np.concatenate([rgb * alpha[..., None], alpha[..., None]], axis=-1)


def table_error(tf: TransferFunction, value_range: tuple[float, float], xs: np.ndarray,
                rgba: np.ndarray) -> float:
    """Max |linear interpolation of the table - exact TF| in premultiplied RGBA of one reference step,
    at every midpoint between entries and on both sides of every TF breakpoint."""
    a, b = float(xs[0]), float(xs[-1])
    probe = np.concatenate([0.5 * (xs[1:] + xs[:-1]), _breakpoints(tf, a, b)])
    if not probe.size:
        return 0.0
    u = np.clip((probe - a) / (b - a) * (len(xs) - 1), 0.0, len(xs) - 1.0)
    i0 = np.minimum(np.floor(u).astype(np.intp), len(xs) - 2)
    f = (u - i0)[:, None]
    t = rgba[i0] * (1 - f) + rgba[i0 + 1] * f
    e_rgb, e_tau = exact_classification(tf, value_range, probe)
    exact = _premultiplied(e_rgb, e_tau)
    table = np.concatenate([t[:, :3] * t[:, 3:4], t[:, 3:4]], axis=1)
    return float(np.abs(table - exact).max())


@dataclass(frozen=True)
class TableLayout:
    """Where a table's entries sit: what planners need for the shader's LUT coordinate."""

    domain: tuple[float, float]   # data values of the first and last entry
    entries: int
    max_error: float

    @property
    def width(self) -> int:
        return texture_width(self.entries)

    @property
    def rows(self) -> int:
        return texture_rows(self.entries)


def tf_table(tf: TransferFunction, volume: Volume, *, n: int | None = None) -> SampledTf:
    """The renderers' table for ``tf`` on ``volume``: sized by the data type, refined to the tolerance.

    ``n`` forces a table of exactly n entries over the TF domain (peers fed a table, tests).
    """
    if n is not None:
        lo, hi = tf_domain(tf, volume.value_range)
        return _sample(tf, volume.value_range, lo, hi, n)
    return table_for(tf, volume.value_range, volume.data.dtype.str.lstrip("<>|="))


def table_for(tf: TransferFunction, value_range: tuple[float, float], dtype: str) -> SampledTf:
    """The refined table for a TF on data of this value range and dtype code."""
    layout = table_layout(tf, value_range, dtype)
    return _sample(tf, value_range, *layout.domain, layout.entries)


def table_layout(tf: TransferFunction, value_range: tuple[float, float], dtype: str) -> TableLayout:
    """The refined table's layout; memoised on the TF's content (planners ask every frame).

    A TF object asked again (the TF search plans six views of one scene) is answered from a memo keyed
    by the object itself — TFs are frozen, so its content cannot have changed — which saves encoding a
    256-point TF to JSON per view.
    """
    vr = tuple(map(float, value_range))
    hit = _BY_OBJECT.get(id(tf))
    if hit is not None and hit[0]() is tf and hit[1] == (vr, dtype):
        return hit[2]
    layout = _layout(json.dumps(tf.to_json(), sort_keys=True), vr, dtype)
    if len(_BY_OBJECT) >= 256:
        for k in [k for k, v in _BY_OBJECT.items() if v[0]() is None]:
            del _BY_OBJECT[k]
        if len(_BY_OBJECT) >= 256:
            _BY_OBJECT.clear()
    _BY_OBJECT[id(tf)] = (weakref.ref(tf), (vr, dtype), layout)
    return layout


#: id(tf) -> (weak reference to it, (value range, dtype), layout): see table_layout.
_BY_OBJECT: dict[int, tuple] = {}


@lru_cache(maxsize=64)
def _layout(tf_json: str, value_range: tuple[float, float], dtype: str) -> TableLayout:
    tf = TransferFunction.from_json(json.loads(tf_json))
    per_level, size = 1, LUT_SIZE
    while True:
        a, b, count = table_grid(tf, value_range, dtype, per_level, size)
        table = _sample(tf, value_range, a, b, count)
        _, _, next_count = table_grid(tf, value_range, dtype, per_level * 2, size * 2)
        if table.max_error <= TABLE_TOLERANCE or next_count > MAX_ENTRIES:
            return TableLayout((a, b), count, table.max_error)
        per_level, size = per_level * 2, size * 2


def _sample(tf: TransferFunction, value_range, a: float, b: float, count: int) -> SampledTf:
    xs = np.linspace(a, b, count)
    rgb, tau = exact_classification(tf, value_range, xs)
    # Float32 first: the error is stated for the numbers the texture holds.
    rgba = np.column_stack([rgb, -np.expm1(-tau)]).astype(np.float32).astype(np.float64)
    return SampledTf(domain=(a, b), rgba=rgba, max_error=table_error(tf, value_range, xs, rgba))


def reference_step(volume: Volume) -> float:
    """D0: the TF opacity is defined for a step of one voxel of the smallest spacing."""
    return float(min(volume.spacing))
