"""GL compute plumbing of the light cache: programs from ``shaders/``, cache textures, dispatch.

The cache builds run as compute shaders in the render worker's GL context (thesis 4.3:
render-to-3D-texture passes), so the caches are textures the ray caster samples directly;
only the SAT is built by OpenCL (light/sat.py) and uploaded once per TF.
"""

from __future__ import annotations

import math
from typing import Any

#: Work-group edge of every light-cache compute shader (``local_size`` 4 x 4 x 4).
GROUP = 4


def compile_compute(gl: Any, name: str, defines: dict | None = None) -> Any:
    from ..render.shaders import source
    return gl.compute_shader(source(name, defines or {}))


def cache_texture(gl: Any, points: tuple[int, int, int], components: int = 1) -> Any:
    """An empty float 3D texture of one value per cache point, filtered linearly when sampled:
    its values (optical depths) vary smoothly, and linear filtering of depth is exact in a
    homogeneous medium (depth is linear in position there)."""
    import moderngl
    tex = gl.texture3d(points, components, dtype="f4")
    tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
    tex.repeat_x = tex.repeat_y = tex.repeat_z = False
    return tex


def dispatch(gl: Any, program: Any, out: Any, points: tuple[int, int, int]) -> None:
    """Run ``program`` once per cache point, writing image unit 0 = ``out``; wait for the writes."""
    out.bind_to_image(0, read=False, write=True)
    program.run(*(math.ceil(n / GROUP) for n in points))
    gl.memory_barrier()


def set_uniforms(program: Any, values: dict) -> None:
    """Set uniforms the program has (the compiler drops unused ones)."""
    for name, value in values.items():
        if name in program:
            program[name].value = value


def read_texture(tex: Any) -> Any:
    """A float cache texture as numpy (points_z, points_y, points_x[, components])."""
    import numpy as np
    w, h, d = tex.size
    a = np.frombuffer(tex.read(), dtype=np.float32)
    return a.reshape(d, h, w, tex.components) if tex.components > 1 else a.reshape(d, h, w)
