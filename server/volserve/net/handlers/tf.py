"""``tf.*``: transfer-function presets and samples, computed by the server's TF model (no voxels).

``tf.sample`` lets a client draw a TF curve (over the histogram) without its own copies of
the thesis's basis functions and the colormaps: it is the same evaluation the LUT uses.
"""

from __future__ import annotations

import asyncio
import base64
import math

import numpy as np

from ...tf import PRESETS, TFError, TransferFunction
from ...tf.files import export_tf, import_tf
from ...tf.modality import fits
from ..errors import InvalidParams
from ..session import Session, render_error
from ..thumbnails import Thumbnail, cache_of, thumbnail_request
from . import method

#: Decimals kept in tf.sample results: 1e-6 is far below an 8-bit display step and keeps
#: a 4096-sample answer around 150 KB.
SAMPLE_DECIMALS = 6


@method("tf.presets", params="scene.json#/$defs/presets_params", result="scene.json#/$defs/presets_result")
async def tf_presets(session: Session, params: dict) -> dict:
    """The preset library; with ``volume`` each preset says whether it fits it (tf/modality.py)."""
    out = [p.to_json() for p in PRESETS.values()]
    if "volume" in params:
        modality = session.volume(params["volume"], "/params/volume").loaded.info.get("modality")
        for p in out:
            ok, why = fits(p["modality"], modality)
            p["fits"] = ok
            if not ok:
                p["why"] = why
    return {"presets": out}


@method("tf.sample", params="scene.json#/$defs/sample_params", result="scene.json#/$defs/sample_result")
async def tf_sample(session: Session, params: dict) -> dict:
    """The TF at ``n`` evenly spaced data values, ends included.

    The TF's own domain is resolved as a scene on ``volume`` would resolve it (``tf.domain``,
    else the volume's value range from ``volume.info``, else [0, 1]); ``domain`` only picks
    the sampled interval.
    """
    value_range = (0.0, 1.0)
    if "volume" in params:
        lo, hi = session.volume(params["volume"], "/params/volume").loaded.info["value_range"]
        value_range = (float(lo), float(hi))
    try:
        tf = TransferFunction.from_json(params["tf"]).resolved(value_range)
    except TFError as e:
        raise InvalidParams(f"/params/tf{e.path}: {e.message}", path=f"/params/tf{e.path}", reason="tf") from None
    lo, hi = tf.domain  # type: ignore[misc]
    where = "/params/tf/domain"
    if "domain" in params:
        lo, hi = (float(v) for v in params["domain"])
        where = "/params/domain"
    # hi - lo must be finite too: [-1e308, 1e308] is two valid numbers but no usable interval.
    if not (lo < hi and math.isfinite(hi - lo)):
        raise InvalidParams(f"{where}: needs lo < hi with a finite width, got [{lo}, {hi}]", path=where,
                            reason="domain")
    n = int(params.get("n", 256))
    values = np.linspace(lo, hi, n)
    with np.errstate(all="ignore"):
        rgba = np.round(tf.evaluate(values), SAMPLE_DECIMALS)
    if not np.isfinite(rgba).all():  # e.g. control points so far apart that their spacing overflows
        raise InvalidParams("/params/tf: the TF has no finite value on this domain", path="/params/tf", reason="tf")
    # Round only what rounding cannot overflow: np.round(1e308, 6) is inf (found by bench fuzz).
    with np.errstate(all="ignore"):
        shown = np.where(np.abs(values) < 1e290, np.round(values, SAMPLE_DECIMALS), values)
    gradient = None
    if "volume" in params:
        gradient = session.volume(params["volume"], "/params/volume").loaded.info.get("gradient")
    return {"domain": [lo, hi], "n": n, "values": shown.tolist(),
            "color": rgba[:, :3].tolist(), "opacity": rgba[:, 3].tolist(),
            "gradient_opacity": gradient_curve(tf, min(n, GRADIENT_SAMPLES), gradient)}


#: Samples of the gradient-opacity curve in tf.sample at most (an editor's small second plot).
GRADIENT_SAMPLES = 256


def gradient_curve(tf: TransferFunction, n: int, volume_gradient: dict | None) -> dict:
    """tf.sample's ``gradient_opacity``: the factor at ``n`` magnitudes over [0, hi], hi covering the
    volume's gradients (1.25 × their 99th percentile) and the curve's last point; factor 1 without a curve."""
    go = tf.gradient_opacity
    hi = 0.0
    if volume_gradient:
        hi = 1.25 * float(volume_gradient.get("p99") or volume_gradient.get("max") or 0.0)
    if go is not None:
        hi = max(hi, 1.05 * go.points[-1][0])
    if not (hi > 0 and math.isfinite(hi)):
        hi = 1.0
    g = np.linspace(0.0, hi, n)
    factor = go.factor(g) if go is not None and go.enabled else np.ones(n)
    out = {"domain": [0.0, hi], "values": [float(f"{v:.7g}") for v in g],   # significant digits: any data scale
           "factor": np.round(factor, SAMPLE_DECIMALS).tolist(), "enabled": tf.gradient_active}
    if volume_gradient:
        out["volume"] = volume_gradient
    return out


@method("tf.thumbnail", params="scene.json#/$defs/thumbnail_params", result="scene.json#/$defs/thumbnail_result",
        concurrent=True)
async def tf_thumbnail(session: Session, params: dict) -> dict:
    """One preset rendered small on an open volume (net/thumbnails.py), base64 in the result; cached."""
    vol = session.volume(params["volume"], "/params/volume")
    name = params["preset"]
    if name not in PRESETS:
        raise InvalidParams(f"/params/preset: unknown preset {name!r}; tf.presets lists them", path="/params/preset",
                            reason="preset")
    size = int(params.get("size", 96))
    fmt = params.get("format", "jpeg")
    cache = cache_of(session.services)
    key = (vol.key, name, size, fmt)
    item = cache.get(key)
    cached = item is not None
    if item is None:
        try:
            header, payload = await session.stills.submit(thumbnail_request(vol, name, size, fmt))
        except asyncio.CancelledError:
            raise
        except BaseException as e:  # noqa: BLE001 - mapped to a wire error
            raise render_error(e) from None
        cache.renders += 1
        item = Thumbnail(header, payload)
        cache.put(key, item)
    return {"preset": name, "width": int(item.header["width"]), "height": int(item.header["height"]),
            "format": fmt, "cached": cached, "render_ms": float(item.header.get("render_ms", 0.0)),
            "data": base64.b64encode(item.payload).decode("ascii")}


def _value_range(session: Session, params: dict) -> tuple[float, float] | None:
    if "volume" not in params:
        return None
    lo, hi = session.volume(params["volume"], "/params/volume").loaded.info["value_range"]
    return (float(lo), float(hi))


def _spacing(session: Session, params: dict) -> tuple[float, float, float] | None:
    """The volume's spacing: Slicer files measure gradient magnitudes per voxel (tf/files.py: vtk_gradient_unit)."""
    if "volume" not in params:
        return None
    sp = session.volume(params["volume"], "/params/volume").loaded.info.get("spacing")
    return tuple(float(s) for s in sp) if sp else None  # type: ignore[return-value]


@method("tf.import", params="scene.json#/$defs/import_params", result="scene.json#/$defs/import_result")
async def tf_import(session: Session, params: dict) -> dict:
    """A TF file's text (volserve, ParaView preset JSON, Slicer .vp) as TF JSON plus the render options it sets."""
    value_range = _value_range(session, params)
    try:
        return import_tf(params["text"], params.get("format", "auto"), value_range,
                         params.get("rescale", "auto"), int(params.get("index", 0)), _spacing(session, params))
    except TFError as e:
        where = f" (at {e.path} of the file)" if e.path.startswith("/line") else ""
        field = "/params/format" if e.path == "/format" else "/params/index" if e.path == "/index" else "/params/text"
        raise InvalidParams(f"{field}: {e.message}{where}", path=field, reason="tf file") from None


@method("tf.export", params="scene.json#/$defs/export_params", result="scene.json#/$defs/export_result")
async def tf_export(session: Session, params: dict) -> dict:
    """A TF (and the render options a file can carry) written as a volserve, ParaView or Slicer file."""
    value_range = _value_range(session, params)
    try:
        return export_tf(params["tf"], params["format"], value_range, params.get("render"),
                         params.get("name", "volserve"), _spacing(session, params))
    except TFError as e:
        raise InvalidParams(f"/params/tf{e.path}: {e.message}", path=f"/params/tf{e.path}", reason="tf") from None

