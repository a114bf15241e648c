"""All views of a candidate in one pass list, one target, one read-back (the search's render path).

Thesis 3.6: the renderer is the bottleneck of the search. Rendering the N views
of a candidate as N frames pays N times for what a frame costs beside its
pixels: binding, uniform uploads, a synchronising read-back, and on llvmpipe a
64² frame is a single 64×64 tile, i.e. one thread of the rasteriser. Here the
N per-view plans become one :class:`~volserve.render.plan.Plan` whose passes
draw into viewports of one ``(N·size) × size`` target (``Pass.viewport``; the
frame loop shifts the shaders' pixel coordinates by ``u_origin``), read back once: the
tiles of all views rasterise in parallel and the per-frame costs are paid once.
The TF's resources (LUT, empty-space map) are built once, since all views share
the scene's TF version. Images equal separate renders pixel for pixel
(``tests/test_jobs_views.py``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

#: GL's maximum viewport/texture width here and on the GPUs targeted (GL_MAX_TEXTURE_SIZE >= 16384).
MAX_TARGET_WIDTH = 16384


def views_plan(scene: Any, volume: Any, cameras: list[dict], size: int, row: int = 0, rows: int = 1) -> Any:
    """One plan drawing ``scene`` from each camera into a viewport of a ``(len(cameras)·size) × (rows·size)``
    target, at row ``row`` (0 = top). ``scene``'s camera is updated in turn (it ends at the last one).
    """
    from ..render.plan import make_plan

    if len(cameras) * size > MAX_TARGET_WIDTH:
        raise ValueError(f"{len(cameras)} views of {size}² exceed a {MAX_TARGET_WIDTH}-pixel-wide target")
    passes = []
    first = None
    y = (rows - 1 - row) * size                  # GL rows count from the bottom
    for k, camera in enumerate(cameras):
        scene.update({"camera": camera})
        plan = make_plan(scene, volume, size, size)
        first = first or plan
        for p in plan.passes:
            if p.target is not None:
                raise ValueError(f"pass {p.name!r} draws into an intermediate target; views_plan needs frame passes")
            passes.append(replace(p, name=f"{p.name}@view{k}", viewport=(k * size, y, size, size)))
    assert first is not None
    return replace(first, passes=tuple(passes), width=len(cameras) * size, height=rows * size)


def split_views(frame: np.ndarray, views: int, size: int, rows: int = 1) -> np.ndarray:
    """(rows, views, size, size, 4) from a frame read back with row 0 at the top."""
    return frame.reshape(rows, size, views, size, 4).transpose(0, 2, 1, 3, 4)
