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


def main(args) -> int:
    from ..compute.context import cl_context
    from ..render.renderer import Renderer
    renderer = Renderer()
    info = renderer.ctx.info
    emit({"section": "machine", "gl": info["GL_RENDERER"], "cl": cl_context().device_info()["name"],
          "cl_fp64": cl_context().has_fp64}, args)
    parts = set((args.parts or "sat,terms,frames").split(","))
    if "sat" in parts:
        bench_sat(args, renderer.ctx)
    if "terms" in parts:
        bench_terms(args, renderer)
    if "frames" in parts:
        bench_frames(args, renderer)
    if "pair" in parts:
        pair(args, renderer)
    return 0
