"""``volserve bench shading``: what Blinn–Phong shading costs, per gradient source, against its error.

Rows per dataset, size and step: unshaded, shaded with on-the-fly central differences
(six extra trilinear fetches per sample) and shaded with the precomputed gradient field
(one fetch, built once by OpenCL). Errors are against the float64 reference of the
*shaded* integral (central differences of the trilinear field, fine step), so the
unshaded row shows how much shading changes the image and the shaded rows what each
gradient source costs in accuracy.
"""

from __future__ import annotations

import statistics

from ..render.reference import error_metrics, render_reference, sample_pixels
from ..render.renderer import Renderer
from .render import GROUND_TRUTH_STEP, _time, bench_scene, emit

VARIANTS = {"unshaded": {"shading": False}, "on_the_fly": {"shading": True, "gradients": "on_the_fly"},
            "precomputed": {"shading": True, "gradients": "precomputed"}}


def main(args) -> int:
    from ..cli import volume_from_arg
    renderer = Renderer()
    for ds in args.dataset or ["synthetic:marschner_lobb"]:
        vol = volume_from_arg(ds)
        for size in (int(s) for s in str(args.sizes).split(",")):
            pix = sample_pixels(size, size, args.ref_pixels)
            ref_scene = bench_scene(vol, "extinction", 1.0)
            ref_scene.update({"render": {"shading": True}})
            gt = render_reference(ref_scene, vol, size, size, step=GROUND_TRUTH_STEP, jitter="midpoint", pixels=pix)
            for step in (float(s) for s in str(args.steps).split(",")):
                scenes = {}
                for name, opts in VARIANTS.items():
                    sc = scenes[name] = bench_scene(vol, "extinction", step)
                    sc.update({"render": opts})
                    renderer.render(sc, vol, size, size)  # builds the gradient field outside the timing
                times = {name: [] for name in VARIANTS}
                for _ in range(args.repeat):  # variants alternate frame by frame: same machine state
                    for name, sc in scenes.items():
                        times[name] += _time(lambda: renderer.render(sc, vol, size, size), 1)
                for name, sc in scenes.items():
                    img = renderer.render(sc, vol, size, size)
                    emit({"renderer": f"volserve-{name}", "dataset": vol.name, "dims": list(vol.dims), "width": size,
                          "height": size, "step": step, "compositing": "extinction",
                          "ms_median": statistics.median(times[name]), "ref_pixels": len(pix),
                          "gt_step": GROUND_TRUTH_STEP,
                          **error_metrics(img[pix[:, 1], pix[:, 0]], gt)}, args)
    return 0
