"""``volserve bench light``: the light cache's speed against its error (thesis Tables 4.2, 4.3, SAT timings of 4.4).

Sections (rows carry ``section``):

* ``sat`` — the exact fixed-point SAT (light/sat.py) of random τ grids up to the clamp, 64³ … 512³:
  OpenCL build time (read-back included) and GL upload time, medians; the largest relative and
  absolute box-sum error over random 1–8-cell boxes against float64 sums straight from the grid,
  and what a float32 SAT gives for the same boxes (≤ 256³).
* ``ao`` — AO from 3/7/11 cube shells against explicit neighbourhood sampling of radius 7 cells
  (light_ao_sampled.comp), at two cache sizes of a real dataset: GL time, time ratio, and each
  one's factor error against the dense float64 reference (sampled-sphere AO, light/reference.py).
* ``soft_shadows`` — cones of 20 and 50 cuboids per unit (growth 0) against one shadow ray of 250
  samples per unit, same cache sizes: time, and errors against the dense-cone reference (the ray
  against the dense ray too); ``cone_sweep`` finds the cuboid count below which the error departs
  from the converged one (cuboid artefacts, thesis Fig. 4.7).
* ``pair`` (only with ``--parts pair``) — docs/light-pair.png, phong against extinction for the README.
* ``frame`` — ray-cast frame time with ``phong`` and with ``extinction`` (AO + soft shadows, caches
  warm) for 1, 4 and 8 lights, alternating in one run; plus the frame right after a TF edit
  (everything rebuilt).
* ``frame_error`` — whole lit colour frames (ray caster, 48², a 40³ ball over a floor) against the
  float64 frame reference with every lighting term dense (light/frame_reference.py), covered-pixel
  RMSE at sampled covered pixels, beside the same RMSE against the reference with one term
  removed (what a shader that dropped the term would be away from the truth); cases in
  :data:`FRAME_CASES`, each at cache scale 1 and 0.5. tests/test_light_frame.py asserts them.

Errors are on the factors exp(−depth) at random cache points; times are medians of ``--repeat``.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from pathlib import Path

import numpy as np

SAT_SIZES = (64, 128, 192, 256, 512)
#: Thesis 4.4: SAT construction on a GTX 285 for 64³, 128³, 192³, 256³ (seconds).
THESIS_SAT_S = {64: 0.029, 128: 0.067, 192: 0.148, 256: 0.311}
#: Thesis Table 4.2 (AO, seconds: 11, 7, 3 shells, sampled radius 7) and 4.3 (50, 20 cone samples, 1 ray).
THESIS_AO_S = {64: (0.0039, 0.0030, 0.0022, 0.2099), 128: (0.0202, 0.0126, 0.0065, 0.4441)}
THESIS_SHADOW_S = {64: (0.0079, 0.0061, 0.0098), 128: (0.0385, 0.0270, 0.0361)}


def emit(row: dict, args) -> None:
    if getattr(args, "json", False):
        print(json.dumps(row), flush=True)
    else:
        print("  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()), flush=True)


def _median_ms(fn, repeat: int, finish=None) -> float:
    fn()
    if finish:
        finish()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        if finish:
            finish()
        out.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(out)


def bench_sat(args, gl) -> None:
    from ..light import sat as S
    rng = np.random.default_rng(8)
    sizes = [int(x) for x in str(getattr(args, "sat_sizes", None) or ",".join(map(str, SAT_SIZES))).split(",")]
    for n in sizes:
        v = rng.random((n, n, n), dtype=np.float32)
        v **= 3
        v *= np.float32(S.TAU_MAX)
        holder = {}
        build = _median_ms(lambda: holder.__setitem__("s", S.build_sat(v)), max(1, args.repeat if n < 512 else 1))
        sat = holder["s"]
        upload = None
        if n <= 256:
            tex = []
            upload = _median_ms(lambda: tex.append(S.upload_sat(gl, sat)), 1, gl.finish)
            for t in tex:
                t.release()
        lo, hi = S.random_boxes((n, n, n), 4000, rng)
        ref = S.direct_box_sums(v, lo, hi)
        got = S.box_sums(sat, lo, hi)
        cells = np.prod(hi - lo, axis=1)
        meaningful = ref >= cells * 2.0 ** -33 / 1e-4
        rel = np.abs(got - ref) / np.maximum(ref, 1e-300)
        row = {"section": "sat", "cells": f"{n}^3", "build_ms": build, "upload_ms": upload,
               "thesis_gtx285_ms": THESIS_SAT_S.get(n, None) and THESIS_SAT_S[n] * 1e3,
               "max_rel_error": float(rel[meaningful].max()), "max_abs_error_per_cell": float((np.abs(got - ref) / cells).max()),
               "bound_abs_per_cell": 2.0 ** -33, "boxes": len(lo), "bytes": int(sat.nbytes)}
        if n <= 256:
            f32 = S.float32_box_sums(v, lo, hi)
            row["float32_max_rel_error"] = float((np.abs(f32 - ref) / np.maximum(ref, 1e-300))[meaningful].max())
        emit(row, args)
        del sat, v, holder


def _dataset(args):
    from ..cli import volume_from_arg
    from .render import bench_scene
    if args.dataset:
        vol = volume_from_arg(args.dataset[0])
    else:
        from .. import __file__ as pkg
        eng = Path(pkg).resolve().parents[2].parent / "shared" / "datasets" / "engine.nrrd"
        vol = volume_from_arg(str(eng) if eng.is_file() else "synthetic:phantom:128")
    return vol, bench_scene(vol, "extinction", 1.0).tf


def _cache_sizes(vol):
    """Cache scales giving ~64 and ~128 cells on the longest axis."""
    longest = max(vol.dims) - 1
    return [(c, min(1.0, c / longest)) for c in (64, 128) if c <= longest]


def bench_terms(args, renderer) -> None:
    from ..light.ambient import run_ambient, sampled_ambient, shell_table
    from ..light.geometry import LightGeometry, cache_grid
    from ..light.gpu import compile_compute, read_texture
    from ..light.nodes import ExtinctionSAT, ExtinctionVolume
    from ..light.reference import DenseLight
    from ..light.shadows import run_cone, run_rays
    from ..render.nodes import TfLut, VolumeTexture
    from ..render.plan import VolumeMeta
    from ..render.renderers import common
    from ..render.resources import BuildContext
    from ..render.scene import Scene
    gl = renderer.ctx
    vol, tf = _dataset(args)
    tf_v = 990001
    ctx = BuildContext(gl, volumes={vol.version: vol}, tfs={tf_v: tf})
    dense = DenseLight(vol, tf)
    d0 = dense.d0
    rng = np.random.default_rng(3)
    d = np.array([0.35, 0.75, 0.56])
    sun = tuple(d / np.linalg.norm(d))
    cone = LightGeometry("directional", sun, math.tan(math.radians(3.0)))
    ray = LightGeometry("directional", sun)
    scene = Scene.from_json({"tf": tf.to_json()})
    f = common.Feature()
    common.classification(scene, VolumeMeta.of(vol), f)
    lut = {k: v for k, v in f.uniforms.items() if k.startswith("u_lut") or k in ("u_inv_extent", "u_inv_ref_step")}
    for target, scale in _cache_sizes(vol):
        grid = cache_grid(vol.dims, vol.spacing, scale)
        cells = grid.cells
        sat = renderer.cache.get(ExtinctionSAT(tf_v, vol.version, cells), ctx)
        tau = renderer.cache.get(ExtinctionVolume(tf_v, vol.version, cells), ctx).values
        pts = np.stack([rng.integers(0, n + 1, args.points) for n in cells], axis=1)
        x = grid.point_positions(pts)

        def at(tex):
            a = read_texture(tex)
            tex.release()
            return a[pts[:, 2], pts[:, 1], pts[:, 0]]

        def err(depth, ref_depth):
            e = np.exp(-depth) - np.exp(-ref_depth)
            return {"rmse": float(np.sqrt(np.mean(e ** 2))), "max_abs": float(np.abs(e).max())}
        # -- AO: shells against explicit sampling, radius 7 cells -----------------------------------------
        radius = 7.0 * float(grid.cell.min())
        ref = dense.ao_depth(x, radius, directions=256)
        sampled_prog = compile_compute(gl, "light_ao_sampled.comp")
        t_sampled = _median_ms(lambda: sampled_ambient(gl, sampled_prog, tau, grid, radius, d0).release(), 1, gl.finish)
        e_sampled = err(at(sampled_ambient(gl, sampled_prog, tau, grid, radius, d0)), ref)
        for k, shells in enumerate((11, 7, 3)):
            prog = compile_compute(gl, "light_ao.comp", {"N_SHELLS": shells})
            half, w, _ = shell_table(grid, radius, shells, d0)
            t = _median_ms(lambda: run_ambient(gl, prog, sat.textures, grid, half, w, False).release(), args.repeat,
                           gl.finish)
            e = err(at(run_ambient(gl, prog, sat.textures, grid, half, w, False)), ref)
            emit({"section": "ao", "dataset": vol.name, "cells": list(cells), "method": f"{shells} shells",
                  "ms": t, "sampled_r7_ms": t_sampled, "speedup_vs_sampled": t_sampled / t, **e,
                  "sampled_rmse": e_sampled["rmse"], "sampled_max_abs": e_sampled["max_abs"],
                  "thesis_ms": THESIS_AO_S.get(target, (None,) * 4)[k] and THESIS_AO_S[target][k] * 1e3,
                  "thesis_sampled_ms": THESIS_AO_S.get(target, (None,) * 4)[3] and THESIS_AO_S[target][3] * 1e3}, args)
            prog.release()
        sampled_prog.release()
        # -- soft shadows: cones against one shadow ray -----------------------------------------------------
        ref_cone = dense.cone_depth(x, cone)
        ref_ray = dense.shadow_ray_depth(x, ray)
        cone_prog = compile_compute(gl, "light_shadow.comp")
        ray_prog = compile_compute(gl, "light_shadow_ray.comp", {"N_TARGETS": 1})
        vtex = renderer.cache.get(VolumeTexture(vol.version), ctx)
        ltex = renderer.cache.get(TfLut(tf_v, vol.version), ctx)
        t_ray = _median_ms(lambda: run_rays(gl, ray_prog, vtex, ltex, lut, grid, ray, 250.0).release(), 1, gl.finish)
        ray_depth = at(run_rays(gl, ray_prog, vtex, ltex, lut, grid, ray, 250.0))
        for k, spu in enumerate((50.0, 20.0)):
            t = _median_ms(lambda: run_cone(gl, cone_prog, sat.textures[0], grid, cone, spu, 0.0, d0).release(),
                           args.repeat, gl.finish)
            e = err(at(run_cone(gl, cone_prog, sat.textures[0], grid, cone, spu, 0.0, d0)), ref_cone)
            emit({"section": "soft_shadows", "dataset": vol.name, "cells": list(cells), "method": f"cone {spu:g}/unit",
                  "cone_half_angle": 3.0, "ms": t, "ray250_ms": t_ray, "ratio_ray_over_cone": t_ray / t, **e,
                  "thesis_ms": THESIS_SHADOW_S.get(target, (None,) * 3)[k] and THESIS_SHADOW_S[target][k] * 1e3}, args)
        e_ray_cone, e_ray_ray = err(ray_depth, ref_cone), err(ray_depth, ref_ray)
        emit({"section": "soft_shadows", "dataset": vol.name, "cells": list(cells), "method": "shadow ray 250/unit",
              "ms": t_ray, "rmse": e_ray_cone["rmse"], "max_abs": e_ray_cone["max_abs"],
              "rmse_vs_dense_ray": e_ray_ray["rmse"], "max_abs_vs_dense_ray": e_ray_ray["max_abs"],
              "thesis_ms": THESIS_SHADOW_S.get(target, (None,) * 3)[2] and THESIS_SHADOW_S[target][2] * 1e3}, args)
        # -- cuboid artefacts: error against cuboids per unit --------------------------------------------------
        sweep = {}
        for spu in (2.0, 4.0, 6.0, 8.0, 12.0, 16.0, 20.0, 30.0, 50.0, 100.0, 200.0):
            sweep[spu] = err(at(run_cone(gl, cone_prog, sat.textures[0], grid, cone, spu, 0.0, d0)), ref_cone)["rmse"]
        plateau = sweep[30.0]   # past ~30 cuboids per unit the error is the cache grid's, not the cuboids'
        onset = max((s for s, e in sweep.items() if e > 2.0 * plateau), default=None)
        emit({"section": "cone_sweep", "dataset": vol.name, "cells": list(cells),
              "rmse_by_samples_per_unit": {f"{s:g}": e for s, e in sweep.items()},
              "artefacts_below_or_at": onset, "criterion": "rmse > 2x the 30/unit cone's"}, args)
        cone_prog.release()
        ray_prog.release()


def bench_frames(args, renderer) -> None:
    from ..render.camera import framing_camera
    from ..render.scene import Scene
    vol, tf = _dataset(args)
    size = args.frame_size
    cam = framing_camera(vol.extent).orbit(30, 20)
    r = float(np.linalg.norm(vol.extent))
    pool = [{"type": "directional", "space": "world", "direction": [0.4, -0.8, -0.5]},
            {"type": "point", "space": "world", "position": [0.6 * r, 0.3 * r, 0.4 * r]},
            {"type": "spot", "space": "world", "position": [-0.5 * r, 0.5 * r, 0.5 * r], "direction": [1, -1, -1],
             "spot_angle": 40},
            {"type": "directional", "space": "world", "direction": [-0.7, -0.2, -0.6]},
            {"type": "point", "space": "world", "position": [0.0, 0.0, 0.0]},
            {"type": "area", "space": "world", "position": [0.0, 0.6 * r, 0.0], "edge_u": [0.2 * r, 0, 0],
             "edge_v": [0, 0, 0.2 * r]},
            {"type": "directional", "space": "world", "direction": [0.1, 0.9, -0.4]},
            {"type": "point", "space": "world", "position": [-0.4 * r, -0.4 * r, 0.5 * r]}]
    for n in (1, 4, 8):
        lights = [{**lt, "shadows": True} for lt in pool[:n]]
        scenes = {}
        for model in ("phong", "extinction"):
            scenes[model] = Scene.from_json({"tf": tf.to_json(), "lights": lights, "render": {
                "jitter": False, "illumination": {"model": model}}}, default_camera=cam)
            for _ in range(3):   # caches built, programs compiled (llvmpipe JIT-compiles on the first draws too)
                renderer.render(scenes[model], vol, size, size)
        times = {m: [] for m in scenes}
        for _ in range(args.repeat):
            for m, sc in scenes.items():
                t0 = time.perf_counter()
                renderer.render(sc, vol, size, size)
                times[m].append((time.perf_counter() - t0) * 1e3)
        sc = scenes["extinction"]
        tfj = sc.tf.to_json()
        tfj["opacity_scale"] = 0.9
        sc.update({"tf": tfj})
        t0 = time.perf_counter()
        renderer.render(sc, vol, size, size)
        tf_edit = (time.perf_counter() - t0) * 1e3
        ph, ex = statistics.median(times["phong"]), statistics.median(times["extinction"])
        emit({"section": "frame", "dataset": vol.name, "image": f"{size}x{size}", "lights": n, "phong_ms": ph,
              "extinction_warm_ms": ex, "ratio": ex / ph, "extinction_after_tf_edit_ms": tf_edit,
              "cache_cells": list(__import__("volserve.light.geometry", fromlist=["cache_grid"]).cache_grid(
                  vol.dims, vol.spacing, sc.render.illumination.cache_scale).cells)}, args)


#: The README pair: engine.nrrd (courtesy of General Electric), a warm TF over the metal, a volume-fixed
#: key light with shadows (cone half angle 2 degrees) and a camera-fixed fill light without.
PAIR_TF = {"points": [{"x": 0, "rgba": [0, 0, 0, 0]}, {"x": 90, "rgba": [0.9, 0.8, 0.65, 0.0]},
                      {"x": 120, "rgba": [0.9, 0.8, 0.65, 0.25]}, {"x": 180, "rgba": [0.85, 0.85, 0.9, 0.6]},
                      {"x": 255, "rgba": [1, 1, 1, 0.9]}], "domain": [0, 255]}
PAIR_LIGHTS = [{"type": "directional", "space": "world", "direction": [0.6, -0.7, -0.4], "shadows": True,
                "cone_angle": 2, "intensity": 1.3},
               {"type": "directional", "space": "camera", "direction": [0, 0, -1], "intensity": 0.3}]


def pair(args, renderer, path: str = "docs/light-pair.png") -> None:
    """phong (left) against extinction (right), same dataset, TF, lights and camera; cropped to the volume."""
    from ..render.camera import framing_camera
    from ..render.encode import write_image
    from ..render.scene import Scene
    vol, _ = _dataset(args)
    cam = framing_camera(vol.extent).orbit(30, 20)
    size = max(args.frame_size, 512)
    imgs, times = [], {}
    for model in ("phong", "extinction"):
        sc = Scene.from_json({"tf": PAIR_TF, "lights": PAIR_LIGHTS, "render": {
            "step": 0.5, "illumination": {"model": model, "ao": {"radius": 6}}}}, default_camera=cam)
        t0 = time.perf_counter()
        imgs.append(renderer.render(sc, vol, size, size))
        times[model] = (time.perf_counter() - t0) * 1e3
    covered = np.argwhere((imgs[0][..., 3] > 0.01) | (imgs[1][..., 3] > 0.01))
    (y0, x0), (y1, x1) = covered.min(axis=0), covered.max(axis=0) + 1
    m = size // 32
    y0, x0, y1, x1 = max(0, y0 - m), max(0, x0 - m), min(size, y1 + m), min(size, x1 + m)
    bg = np.array([0.1, 0.1, 0.12, 1.0], dtype=np.float32)
    side = [im[y0:y1, x0:x1] + (1.0 - im[y0:y1, x0:x1, 3:4]) * bg for im in imgs]
    out = np.concatenate([side[0], np.broadcast_to(bg, (y1 - y0, m, 4)), side[1]], axis=1)
    write_image(path, np.ascontiguousarray(out))
    emit({"section": "pair", "path": path, "dataset": vol.name, "image": f"{size}x{size}",
          "phong_first_frame_ms": times["phong"], "extinction_first_frame_ms": times["extinction"]}, args)


# -- lit frames against the float64 frame reference ---------------------------------------------------

#: The frame cases' TF: a faint white floor (v ≈ 0.25) and a red ball (v ≈ 1).
FRAME_TF = {"points": [{"x": 0.0, "rgba": [1, 1, 1, 0]}, {"x": 0.15, "rgba": [1, 1, 1, 0.0]},
                       {"x": 0.3, "rgba": [0.9, 0.9, 0.8, 0.15]}, {"x": 0.6, "rgba": [0.9, 0.3, 0.2, 0.3]},
                       {"x": 1.0, "rgba": [0.9, 0.3, 0.2, 0.5]}], "domain": [0, 1]}
#: A large ambient coefficient, so that AO and bleeding move the frame as much as the lights do.
FRAME_MATERIAL = {"ambient": 0.5, "diffuse": 0.7, "specular": 0.2}
FRAME_SUN = {"type": "directional", "space": "world", "direction": [0.3, 0.2, -1], "shadows": True, "cone_angle": 3}
#: Three kinds, three spaces: a world spot outside, a world point light inside the volume (between
#: the ball and the floor), a camera-fixed directional light; all cast shadows.
FRAME_LIGHTS = [
    {"type": "spot", "space": "world", "position": [0.9, 0.6, 0.9], "direction": [-0.9, -0.6, -1.2], "spot_angle": 25,
     "spot_falloff": 0.4, "shadows": True, "cone_angle": 2, "color": [1, 0.9, 0.8]},
    {"type": "point", "space": "world", "position": [0.0, 0.05, -0.2], "shadows": True, "cone_angle": 4,
     "intensity": 0.6, "color": [0.6, 0.7, 1.0]},
    {"type": "directional", "space": "camera", "direction": [0.2, -0.3, -1], "shadows": True, "cone_angle": 3,
     "intensity": 0.5}]
FRAME_AREA = {"type": "area", "space": "world", "position": [0.5, -0.4, 1.4], "edge_u": [0.6, 0, 0],
              "edge_v": [0, 0.4, 0.2], "shadows": True, "cone_angle": 2}
#: The dense terms' resolution (AO directions, cone cross-section points, path step in D0): doubling
#: every one changed the three-light extinction frame by 4e-4 covered RMSE (a 25th of its error).
FRAME_LIT = {"directions": 32, "disk": 16, "step": 0.5}
FRAME_SIZE = 48
FRAME_PIXELS = 120


def frame_volume(n: int = 40, direction=None):
    """A smooth ball (v → 1, radius 0.3 at z = 0.25) over a floor slab (v → 0.25, |z + 0.55| < 0.15)
    on [−1, 1]³; edges tanh profiles one voxel wide, so every sample has a gradient and the frame's
    integrand is smooth (the reference converges at second order)."""
    from ..volume import Volume
    c = np.linspace(-1.0, 1.0, n)
    z, y, x = c[:, None, None], c[None, :, None], c[None, None, :]
    w = 2.0 / (n - 1)
    floor = 0.25 * (1.0 - np.tanh((np.abs(z + 0.55) - 0.15) / w))
    ball = 0.5 * (1.0 - np.tanh((np.sqrt(x ** 2 + (y - 0.05) ** 2 + (z - 0.25) ** 2) - 0.3) / w))
    kw = {} if direction is None else {"direction": direction}
    return Volume(np.maximum(floor * 0.5, ball).astype(np.float32), spacing=(w, w, w), name="ball_floor", **kw)


def _no_shadow(lights, k):
    return [{**lt, "shadows": False} if i == k else lt for i, lt in enumerate(lights)]


def _spot_as_point(lights):
    return [{k: v for k, v in lt.items() if k not in ("direction", "spot_angle", "spot_falloff")} | {"type": "point"}
            if lt["type"] == "spot" else lt for lt in lights]


def _area_as_point(lights):
    return [{k: v for k, v in lt.items() if k not in ("edge_u", "edge_v")} | {"type": "point"}
            if lt["type"] == "area" else lt for lt in lights]


def _case(model, lights, ao=None, bleeding=False, orbit=False, rotated=False, without=(), volume="ball_floor",
          pixels=FRAME_PIXELS):
    ill = {"model": model}
    if model == "extinction":
        ill.update({"ao": {"radius": 4, **(ao or {})}, "bleeding": bleeding})
    return {"ill": ill, "lights": lights, "orbit": orbit, "rotated": rotated, "without": dict(without),
            "volume": volume, "pixels": pixels}


def _ill(ill, **kw):
    return {**ill, **kw}


#: name → the scene and, per removed term, (illumination, lights) without it.
FRAME_CASES = {
    # (a) hard shadow rays, one directional light.
    "phong_shadows_sun": _case("phong_shadows", [FRAME_SUN], without={
        "shadow": (None, _no_shadow([FRAME_SUN], 0))}),
    # (b) AO + one soft-shadow light.
    "extinction_ao_sun": _case("extinction", [FRAME_SUN], without={
        "ao": ("no_ao", [FRAME_SUN]), "shadow": (None, _no_shadow([FRAME_SUN], 0))}),
    # (c) spot + inside point light + camera-fixed light, after an orbit (the camera light's cache must
    # follow), volume axes rotated from world (beams and light positions go through the volume frame).
    "phong_shadows_three": _case("phong_shadows", FRAME_LIGHTS, orbit=True, rotated=True, without={
        "spot beam": (None, _spot_as_point(FRAME_LIGHTS)), "inside point's shadow": (None, _no_shadow(FRAME_LIGHTS, 1)),
        "camera light's shadow": (None, _no_shadow(FRAME_LIGHTS, 2)), "stale camera light": ("stale", FRAME_LIGHTS)}),
    "extinction_three": _case("extinction", FRAME_LIGHTS, orbit=True, rotated=True, without={
        "spot beam": (None, _spot_as_point(FRAME_LIGHTS)), "inside point's shadow": (None, _no_shadow(FRAME_LIGHTS, 1)),
        "camera light's shadow": (None, _no_shadow(FRAME_LIGHTS, 2)), "ao": ("no_ao", FRAME_LIGHTS)}),
    # (d) colour bleeding, with an area light.
    "extinction_bleeding_area": _case("extinction", [FRAME_AREA], bleeding=True, without={
        "bleeding (plain AO)": ("no_bleeding", [FRAME_AREA]), "area cosine": (None, _area_as_point([FRAME_AREA])),
        "shadow": (None, _no_shadow([FRAME_AREA], 0))}),
    # (e) a homogeneous medium filling the box: no gradient anywhere, lit isotropically (LIGHT_MEDIUM).
    "extinction_medium": _case("extinction", [FRAME_SUN], volume="fog", pixels=60, without={
        "isotropic medium (unlit)": ("no_medium", [FRAME_SUN]), "ao": ("no_ao", [FRAME_SUN]),
        "shadow": (None, _no_shadow([FRAME_SUN], 0))}),
}
#: The medium case's TF: grey fog of opacity 0.06 per reference step (optical depth 2.4 across the box).
FOG_TF = {"points": [{"x": 0.0, "rgba": [0.8, 0.85, 0.9, 0.06]}, {"x": 2.0, "rgba": [0.8, 0.85, 0.9, 0.06]}],
          "domain": [0.0, 2.0]}
#: A rotation about z between the volume's axes and world (LPS).
_ROTATED = ((0.0, -1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))


def frame_error_case(renderer, name: str, scales: tuple[float, ...] = (1.0, 0.5), *, size: int = FRAME_SIZE,
                     pixels: int | None = None, lit: dict | None = None, without: bool = True) -> dict:
    """One case of :data:`FRAME_CASES`: the GL frames' covered RMSE (one per cache scale in ``scales``)
    against one converged float64 frame reference (light/frame_reference.py) at ``pixels`` covered pixels
    (seeded), and the first frame's RMSE against the reference without each term.

    The reference's ray step starts at 0.5 voxels and halves until it changes by less than a tenth of
    the smallest error measured (render/reference.py ``converged_reference``, finest 1/8); the term-less
    references use step 0.5 (their gaps are 10-100x the step's effect). Returns
    {"case", "model", "image", "pixels", "gt_step", "gt_change", "converged", "by_scale": [{cache_scale,
    cache_cells, rmse_covered, max_abs}], "without": {term: rmse_covered}, "seconds"}.
    """
    from dataclasses import replace

    from ..light.geometry import cache_grid
    from ..render.camera import framing_camera
    from ..render.reference import COVERED_ALPHA, converged_reference, error_metrics, render_reference
    from ..render.scene import Scene
    t_start = time.perf_counter()
    case = FRAME_CASES[name]
    lit = lit or FRAME_LIT
    pixels = pixels or case["pixels"]
    if case["volume"] == "fog":
        from ..volume.synthetic import make_synthetic
        vol, tf = make_synthetic({"kind": "slab", "size": 40, "thickness": 3.0}), FOG_TF
    else:
        vol, tf = frame_volume(direction=_ROTATED if case["rotated"] else None), FRAME_TF
    rot = np.asarray(vol.direction, dtype=np.float64)
    # The camera looks down at the floor (volume frame), wherever the volume's axes point in world.
    cam0 = replace(framing_camera(vol.extent, direction=tuple(rot @ np.array([0.2, -1.0, 0.6]))),
                   up=tuple(float(c) for c in rot @ np.array([0.0, 1.0, 0.0])))
    cam = cam0.orbit(35.0, 10.0) if case["orbit"] else cam0

    def scene(ill, lights, camera=cam, cache_scale=scales[0]):
        return Scene.from_json({"tf": tf, "lights": lights, "render": {
            "jitter": False, "step": 0.5, "ert": 0.0, "material": FRAME_MATERIAL,
            "illumination": {**ill, "cache_scale": cache_scale}}}, default_camera=camera)
    frames = []
    for scale in scales:
        if case["orbit"]:   # the first view's caches first: what the orbit must rebuild (or keep)
            renderer.render(scene(case["ill"], case["lights"], cam0, scale), vol, size, size)
        frames.append(renderer.render(scene(case["ill"], case["lights"], cam, scale), vol, size, size))
    covered = np.argwhere(frames[0][..., 3] > COVERED_ALPHA)[:, ::-1]
    pix = covered[np.random.default_rng(7).choice(len(covered), min(pixels, len(covered)), replace=False)]
    got = [f[pix[:, 1], pix[:, 0]] for f in frames]
    sc = scene(case["ill"], case["lights"])
    ref, info = converged_reference(sc, vol, size, size, images=got, pixels=pix, start=0.5, finest=0.125, lit=lit)
    row = {"section": "frame_error", "case": name, "model": case["ill"]["model"], "image": f"{size}x{size}",
           "pixels": len(pix), **info, "by_scale": [
               {"cache_scale": s, "cache_cells": list(cache_grid(vol.dims, vol.spacing, s).cells),
                "rmse_covered": error_metrics(g, ref)["rmse_covered"], "max_abs": error_metrics(g, ref)["max_abs"]}
               for s, g in zip(scales, got)]}
    if without:
        out = {}
        for term, (ill_kind, lights) in case["without"].items():
            ill = dict(case["ill"])
            term_lit = lit
            if ill_kind == "no_ao":
                ill["ao"] = {**ill["ao"], "enabled": False}
            elif ill_kind == "no_medium":
                term_lit = {**lit, "medium": False}
            elif ill_kind == "no_bleeding":
                ill["bleeding"] = False
            elif ill_kind == "stale":
                # The camera-fixed light where it was before the orbit: a cache that missed the move.
                from ..render.lighting import camera_frame
                _, right, up, fwd = camera_frame(cam0)
                lights = [dict(lt) for lt in lights]
                for lt in lights:
                    if lt["space"] == "camera" and lt["type"] == "directional":
                        v = np.asarray(lt["direction"], dtype=np.float64)
                        lt.update(space="world", direction=[float(c) for c in v[0] * right + v[1] * up - v[2] * fwd])
            r = render_reference(scene(ill, lights), vol, size, size, step=0.5, jitter="midpoint", pixels=pix,
                                 lit=term_lit)
            out[term] = error_metrics(got[0], r)["rmse_covered"]
        row["without"] = out
    row["seconds"] = time.perf_counter() - t_start
    return row


def bench_frame_error(args, renderer) -> None:
    for name in FRAME_CASES:
        emit(frame_error_case(renderer, name), args)


def main(args) -> int:
    from ..compute.context import cl_context
    from ..render.renderer import Renderer
    renderer = Renderer()
    info = renderer.ctx.info
    emit({"section": "machine", "gl": info["GL_RENDERER"], "cl": cl_context().device_info()["name"],
          "cl_fp64": cl_context().has_fp64}, args)
    parts = set((args.parts or "sat,terms,frames,frame_error").split(","))
    if "sat" in parts:
        bench_sat(args, renderer.ctx)
    if "terms" in parts:
        bench_terms(args, renderer)
    if "frames" in parts:
        bench_frames(args, renderer)
    if "pair" in parts:
        pair(args, renderer)
    if "frame_error" in parts:
        bench_frame_error(args, renderer)
    return 0
