"""The frame loop: scene → plan (by the renderer table) → resources → passes → float RGBA frame.

It knows no renderer: it runs ``plan.passes`` in order, and for each binds the declared
resources to texture units, sets exactly the declared uniforms, applies the blend state
and draws the geometry. Every GL object goes through the resource cache.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Any

import moderngl
import numpy as np

from ..volume import Volume
from .context import gl_context
from .plan import FullScreenTriangle, InstancedSplats, Pass, Plan, ProxySlices, VolumeMeta, make_plan
from .resources import DEFAULT_GPU_BYTES, DEFAULT_HOST_BYTES, BuildContext, ResourceCache
from .scene import Scene
from .shaders import expand

_FACTORS = {"zero": moderngl.ZERO, "one": moderngl.ONE, "src_alpha": moderngl.SRC_ALPHA,
            "one_minus_src_alpha": moderngl.ONE_MINUS_SRC_ALPHA, "dst_alpha": moderngl.DST_ALPHA,
            "one_minus_dst_alpha": moderngl.ONE_MINUS_DST_ALPHA}
_EQUATIONS = {"add": moderngl.FUNC_ADD, "max": moderngl.MAX, "min": moderngl.MIN}
_UNIFORM = re.compile(r"^\s*uniform\s+\w+\s+(\w+)", re.M)


class UndeclaredUniform(KeyError):
    """A uniform the pass did not declare, or one its shaders do not have (a typo)."""


@lru_cache(maxsize=None)
def source_uniforms(*names: str) -> frozenset[str]:
    """Uniform names declared in the given shader sources (includes expanded, every #if branch)."""
    return frozenset(u for n in names for u in _UNIFORM.findall(expand(n)))


class UniformBinder:
    """Sets a pass's uniforms on its program; anything the pass did not declare raises.

    A declared uniform that the compiler dropped (unused in this variant) is skipped, but
    only if the shader source declares it: a name in no source is a typo.
    """

    def __init__(self, program: moderngl.Program, p: Pass) -> None:
        self.program = program
        self.declared = set(p.uniforms) | set(p.resources)
        self.sources = (p.program.vertex, p.program.fragment)

    def set(self, name: str, value: Any) -> None:
        if name not in self.declared:
            raise UndeclaredUniform(f"uniform {name!r} is not declared by the pass")
        if name not in self.program:
            if name not in source_uniforms(*self.sources):
                raise UndeclaredUniform(f"uniform {name!r} is in no shader of {self.sources}")
            return
        u = self.program[name]
        # moderngl takes a 1-element uniform array (vec4 u_planes[1]) as a plain vec4.
        if u.array_length == 1 and isinstance(value, list) and len(value) == 1:
            value = value[0]
        u.value = value


class Renderer:
    """Runs plans in one process's GL context; every derived resource goes through ``cache``.

    Args:
        gpu_cache_bytes, host_cache_bytes: the cache budgets (render/resources.py defaults).
    """

    def __init__(self, ctx: moderngl.Context | None = None, gpu_cache_bytes: int = DEFAULT_GPU_BYTES,
                 host_cache_bytes: int = DEFAULT_HOST_BYTES) -> None:
        self.ctx = ctx or gl_context()
        self.cache = ResourceCache(gpu_cache_bytes, host_cache_bytes)
        self.frames = 0

    def render(self, scene: Scene, volume: Volume, width: int, height: int, interactive: bool = False,
               floor: bool = False, rows: tuple[int, int] | None = None, read: Any = None) -> Any:
        """One frame, (H', W', 4) float32 premultiplied RGBA, row 0 at the top.

        Interactive frames come back at ``render.interactive.scale`` of the requested size.
        ``rows`` and ``read``: see :meth:`run`.
        """
        plan = make_plan(scene, VolumeMeta.of(volume), width, height, interactive=interactive, floor=floor)
        sources = BuildContext(self.ctx, volumes={volume.version: volume}, tfs={scene.versions["tf"]: scene.tf})
        return self.run(plan, sources, rows=rows, read=read)

    def run(self, plan: Plan, sources: BuildContext, rows: tuple[int, int] | None = None, read: Any = None) -> Any:
        """Draw the plan's passes; return the float frame, or what ``read(target, sources, plan)`` returns.

        ``rows`` = image rows [y0, y1) (top to bottom) limits drawing to them by a scissor: the
        pixels are the whole frame's (progressive stills, render/stills.py). ``read`` replaces the
        float read-back (render/readback.py: the 8-bit sRGB pass and a read into the frame's bytes).
        """
        with self.cache.frame():
            target = self.cache.get(plan.target, sources)
            fbo = target.fbo
            fbo.scissor = None if rows is None else (0, plan.height - rows[1], plan.width, rows[1] - rows[0])
            fbo.use()
            fbo.viewport = (0, 0, plan.width, plan.height)
            try:
                for p in plan.passes:
                    fbo.viewport = p.viewport if p.viewport is not None else (0, 0, plan.width, plan.height)
                    self._draw(p, sources, fbo)
                if read is not None:
                    out = read(target, sources, plan)
                else:
                    data = fbo.read(components=4, dtype="f4")
            finally:
                fbo.scissor = None
        self.ctx.disable(moderngl.BLEND)
        if read is not None:
            self.frames += 1
            return out
        self.frames += 1
        img = np.frombuffer(data, dtype=np.float32).reshape(plan.height, plan.width, 4)
        return np.ascontiguousarray(img[::-1])

    def _draw(self, p: Pass, sources: BuildContext, fbo: moderngl.Framebuffer) -> None:
        if p.target is not None:   # an intermediate target (sheets, layers): the frame's scissor applies
            frame, fbo = fbo, self.cache.get(p.target, sources).fbo
            fbo.scissor = frame.scissor
        fbo.use()
        compiled = self.cache.get(p.program, sources)
        binder = UniformBinder(compiled.program, p)
        # Build every resource before binding any: a build may use GL itself (the light caches run
        # compute passes that bind their own textures), which would unbind units bound earlier.
        values = [(sampler, self.cache.get(node, sources)) for sampler, node in p.resources.items()]
        for unit, (sampler, value) in enumerate(values):
            value.use(location=unit)
            binder.set(sampler, unit)
        for name, value in p.uniforms.items():
            binder.set(name, value)
        if "u_origin" in compiled.program:
            # The frame loop's own uniform (rays.glsl): a program keeps uniform values between draws, so a
            # whole-frame pass after a viewport pass of the same program must get its 0 back.
            compiled.program["u_origin"].value = (float(p.viewport[0]), float(p.viewport[1])) if p.viewport else (0.0, 0.0)
        if p.clear is not None:
            fbo.clear(*p.clear, viewport=p.viewport)
        if p.blend is None:
            self.ctx.disable(moderngl.BLEND)
        else:
            self.ctx.enable(moderngl.BLEND)
            b = p.blend
            self.ctx.blend_func = (_FACTORS[b.src_rgb], _FACTORS[b.dst_rgb], _FACTORS[b.src_alpha], _FACTORS[b.dst_alpha])
            self.ctx.blend_equation = _EQUATIONS[b.equation]
        g = p.geometry
        if isinstance(g, FullScreenTriangle):
            compiled.vao.render(moderngl.TRIANGLES, vertices=3)
        elif isinstance(g, ProxySlices):
            if g.n > 0:
                compiled.vao.render(moderngl.TRIANGLES, vertices=g.vertices_per_slice, instances=g.n)
        elif isinstance(g, InstancedSplats):
            first, count = self.cache.get(g.source, sources).bucket_range(g.lo, g.hi)
            if count > 0:
                compiled.program["u_instance_first"].value = first
                compiled.vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=count)
        else:
            raise TypeError(f"pass {p.name!r}: unknown geometry {g!r}")

    def stats(self) -> dict:
        return {**self.cache.stats(), "frames": self.frames}
