"""The renderer: scene → plan → resources → passes → premultiplied linear RGBA float frame."""

from __future__ import annotations

import moderngl
import numpy as np

from ..volume import Volume
from . import plan as P
from .context import gl_context
from .raycast import BRICK, RaycastPass, frame_uniforms
from .resources import ResourceCache
from .scene import Scene
from .shaders import source
from .transfer import tf_table
from .volume_texture import upload_volume


class Renderer:
    """Owns the GL objects of one process; every derived resource goes through ``cache``."""

    def __init__(self, ctx: moderngl.Context | None = None) -> None:
        self.ctx = ctx or gl_context()
        self.cache = ResourceCache()
        self.raycast = RaycastPass(self.ctx)
        self.frames = 0

    # -- resources (each one: key from input versions, build only on a miss) --------------
    def _volume_texture(self, volume: Volume):
        return self.cache.get(P.VOLUME_TEXTURE, volume.version, lambda: upload_volume(self.ctx, volume))

    def _tf_table(self, scene: Scene, volume: Volume):
        # The TF domain defaults to the volume's range, so the table depends on both.
        return self.cache.get("tf_table", (scene.versions["tf"], volume.version), lambda: tf_table(scene.tf, volume))

    def _tf_lut(self, scene: Scene, volume: Volume):
        def build():
            data = self._tf_table(scene, volume).texture_data
            tex = self.ctx.texture((data.shape[0], 1), 4, data.tobytes(), dtype="f4")
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            tex.repeat_x = tex.repeat_y = False
            return tex
        return self.cache.get(P.TF_LUT, (scene.versions["tf"], volume.version), build)

    def _minmax_bricks(self, volume: Volume) -> np.ndarray:
        from ..compute.fields import minmax_bricks
        return self.cache.get(P.MINMAX_BRICKS, (volume.version, BRICK), lambda: minmax_bricks(volume.data, BRICK))

    def _empty_space_map(self, scene: Scene, volume: Volume):
        from ..compute.fields import empty_space_map

        def build():
            table = self._tf_table(scene, volume)
            empty = empty_space_map(self._minmax_bricks(volume), table.tau, table.domain)
            bz, by, bx = empty.shape
            tex = self.ctx.texture3d((bx, by, bz), 1, np.ascontiguousarray(empty, dtype=np.uint8).tobytes(), dtype="f1")
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            return tex
        return self.cache.get(P.EMPTY_SPACE_MAP, (scene.versions["tf"], volume.version, BRICK), build)

    def _gradient_field(self, volume: Volume):
        from ..compute.fields import gradient_field

        def build():
            # Shading needs only the direction: scale into [-1, 1] so half floats (11-bit
            # mantissa, max 65504) hold 16-bit data on fine spacings too, at half the memory.
            g = gradient_field(volume.data, volume.spacing)
            peak = float(np.abs(g).max())
            g = np.ascontiguousarray(g / peak if peak > 0 else g, dtype=np.float16)
            tex = self.ctx.texture3d(volume.dims, 3, g.tobytes(), dtype="f2")
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
            tex.repeat_x = tex.repeat_y = tex.repeat_z = False
            return tex
        return self.cache.get(P.GRADIENT_FIELD, volume.version, build)

    def _program(self, pplan: P.PassPlan) -> moderngl.Program:
        def build():
            return self.ctx.program(vertex_shader=source("fullscreen.vert"),
                                    fragment_shader=source(pplan.shader, dict(pplan.defines)))
        return self.cache.get("program", (pplan.shader, pplan.defines), build)

    def _target(self, width: int, height: int) -> moderngl.Framebuffer:
        # Cached per size: a drag alternates interactive and still sizes, and reallocating
        # the float target on every switch would sit on the per-frame path.
        return self.cache.get("frame_target", (width, height), lambda: _FrameTarget(self.ctx, width, height)).fbo

    # -- frames -------------------------------------------------------------------------
    def render(self, scene: Scene, volume: Volume, width: int, height: int, interactive: bool = False,
               floor: bool = False) -> np.ndarray:
        """One frame, (H', W', 4) float32 premultiplied RGBA, row 0 at the top.

        Interactive frames come back at ``render.interactive.scale`` of the requested size.
        """
        plan = P.make_plan(scene, width, height, interactive=interactive, floor=floor,
                           voxels=int(volume.data.size))
        pplan = plan.passes[0]
        textures = {P.VOLUME_TEXTURE: self._volume_texture(volume)}
        lut_domain, lut_size = (0.0, 1.0), 2
        if P.TF_LUT in pplan.requires:
            table = self._tf_table(scene, volume)
            lut_domain, lut_size = table.domain, table.tau.shape[0]
            textures[P.TF_LUT] = self._tf_lut(scene, volume)
        brick_dims = None
        if P.EMPTY_SPACE_MAP in pplan.requires:
            tex = textures[P.EMPTY_SPACE_MAP] = self._empty_space_map(scene, volume)
            brick_dims = tex.size
        if P.GRADIENT_FIELD in pplan.requires:
            textures[P.GRADIENT_FIELD] = self._gradient_field(volume)
        prog = self._program(pplan)
        uniforms = frame_uniforms(scene, volume, plan, lut_domain, lut_size)
        if brick_dims is not None:
            uniforms["u_brick_dims"] = tuple(brick_dims)
        fbo = self._target(plan.width, plan.height)
        self.raycast.run(prog, pplan, uniforms, textures, fbo)
        data = fbo.read(components=4, dtype="f4")
        self.frames += 1
        img = np.frombuffer(data, dtype=np.float32).reshape(plan.height, plan.width, 4)
        return np.ascontiguousarray(img[::-1])

    def stats(self) -> dict:
        return {**self.cache.stats(), "frames": self.frames}


class _FrameTarget:
    """A float RGBA render target; ``release`` frees the texture with the framebuffer."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int) -> None:
        self.color = ctx.texture((width, height), 4, dtype="f4")
        self.fbo = ctx.framebuffer(color_attachments=[self.color])

    def release(self) -> None:
        self.fbo.release()
        self.color.release()
