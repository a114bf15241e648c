"""The derived resources, one node type each: key fields, inputs, and how to build them.

Keys hold versions, never contents (STYLE.md: pygfx resources, VTK's MTime): a field named
``volume`` is a worker volume version, ``tf`` a scene's TF version. Planners import these
classes to name what a pass needs, so this module imports moderngl and the OpenCL kernels
only inside ``build``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from .resources import PROGRAM_BYTES, BuildContext, Node

#: Voxels per brick edge of the min-max bricks: 8 keeps the empty-space map small (32^3 for
#: 256^3) while still skipping most of the air around CT data.
BRICK = 8


@dataclass(frozen=True)
class VolumeTexture(Node):
    """The voxels as a linearly filtered 3D texture (render/volume_texture.py)."""

    volume: int
    kind: ClassVar[str] = "volume_texture"

    def build(self, ctx: BuildContext) -> Any:
        from .volume_texture import upload_volume
        return upload_volume(ctx.gl, ctx.volume(self.volume))


@dataclass(frozen=True)
class TfTable(Node):
    """The TF sampled as (r, g, b, alpha per reference step), sized by the data type (render/transfer.py).

    Depends on the volume too: an unset TF domain follows the volume's value range.
    """

    tf: int
    volume: int
    kind: ClassVar[str] = "tf_table"
    memory: ClassVar[str] = "host"

    def build(self, ctx: BuildContext) -> Any:
        from .transfer import tf_table
        return tf_table(ctx.tf(self.tf), ctx.volume(self.volume))


@dataclass(frozen=True)
class TfLut(Node):
    """The TF table as float RGBA rows (overlapping by one entry) the shaders filter linearly (include/lut.glsl)."""

    tf: int
    volume: int
    kind: ClassVar[str] = "tf_lut"

    def inputs(self) -> tuple[Node, ...]:
        return (TfTable(self.tf, self.volume),)

    def build(self, ctx: BuildContext, table: Any) -> Any:
        import moderngl
        data = table.texture_data
        tex = ctx.gl.texture((data.shape[1], data.shape[0]), 4, data.tobytes(), dtype="f4")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        return tex


@dataclass(frozen=True)
class MinMaxBricks(Node):
    """Per-brick (min, max) of the voxels, float32 (Z, Y, X, 2), by OpenCL."""

    volume: int
    brick: int = BRICK
    kind: ClassVar[str] = "minmax_bricks"
    memory: ClassVar[str] = "host"

    def build(self, ctx: BuildContext) -> np.ndarray:
        from ..compute.fields import minmax_bricks
        return minmax_bricks(ctx.volume(self.volume).data, self.brick)


@dataclass(frozen=True)
class EmptySpaceMap(Node):
    """1 where the TF is transparent over a brick's value range: a nearest-filtered R8 3D texture."""

    tf: int
    volume: int
    brick: int = BRICK
    kind: ClassVar[str] = "empty_space_map"

    def inputs(self) -> tuple[Node, ...]:
        return (TfTable(self.tf, self.volume), MinMaxBricks(self.volume, self.brick))

    def build(self, ctx: BuildContext, table: Any, bricks: np.ndarray) -> Any:
        import moderngl

        from ..compute.fields import empty_space_map
        empty = empty_space_map(bricks, table.tau, table.domain)
        bz, by, bx = empty.shape
        tex = ctx.gl.texture3d((bx, by, bz), 1, np.ascontiguousarray(empty, dtype=np.uint8).tobytes(), dtype="f1")
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return tex


def gradient_field_scale(value_range: tuple[float, float], spacing: tuple[float, float, float]) -> float:
    """What the GradientField texture is divided by, so texel × this is data units per world length:
    B / 2^15 with B = (max − min) / smallest spacing, a bound on every component of a voxel central or
    one-sided difference (compute/fields.py: gradient_field). Stored values stay below 2^15 < 65504
    (half float's largest), and small gradients sit 2^15 higher above half float's subnormal range
    (6.1e-5) than dividing by the peak would put them, so fewer round to zero."""
    width = float(value_range[1]) - float(value_range[0])
    bound = width / float(min(spacing)) / 32768.0
    return bound if bound > 0 and np.isfinite(bound) else 1.0


@dataclass(frozen=True)
class GradientField(Node):
    """Central-difference gradients (thesis Eq. 2.30) as a half-float RGB 3D texture."""

    volume: int
    kind: ClassVar[str] = "gradient_field"

    def build(self, ctx: BuildContext) -> Any:
        import moderngl

        from ..compute.fields import gradient_field
        volume = ctx.volume(self.volume)
        # Scale into [-2^15, 2^15] so half floats (11-bit mantissa, max 65504) hold 16-bit data on fine
        # spacings too, at half the memory; by a bound planners know (gradient opacity needs the length).
        g = gradient_field(volume.data, volume.spacing)
        g = np.ascontiguousarray(g / gradient_field_scale(volume.value_range, volume.spacing), dtype=np.float16)
        tex = ctx.gl.texture3d(volume.dims, 3, g.tobytes(), dtype="f2")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = tex.repeat_z = False
        return tex


@dataclass(frozen=True)
class ProgramVariant(Node):
    """A linked program: vertex + fragment shader names and the compile-time defines (sorted)."""

    vertex: str
    fragment: str
    defines: tuple[tuple[str, Any], ...] = ()
    kind: ClassVar[str] = "program"

    def build(self, ctx: BuildContext) -> "CompiledProgram":
        from .shaders import ShaderError, declared_defines, source
        defines = dict(self.defines)
        # Each stage gets the defines it declares; one that no stage declares is a typo.
        stages = {name: {k: v for k, v in defines.items() if k in declared_defines(name)}
                  for name in (self.vertex, self.fragment)}
        unknown = set(defines) - set().union(*(set(d) for d in stages.values()))
        if unknown:
            raise ShaderError(f"{self.vertex}+{self.fragment}: undeclared define(s) {sorted(unknown)}")
        prog = ctx.gl.program(vertex_shader=source(self.vertex, stages[self.vertex]),
                              fragment_shader=source(self.fragment, stages[self.fragment]))
        return CompiledProgram(prog, ctx.gl.vertex_array(prog, []))

    def nbytes(self, value: Any) -> int:
        return PROGRAM_BYTES


class CompiledProgram:
    """A program and its attribute-less vertex array (geometry comes from gl_VertexID);
    released together, so a vertex array never outlives the program it was made for."""

    def __init__(self, program: Any, vao: Any) -> None:
        self.program = program
        self.vao = vao

    def release(self) -> None:
        self.vao.release()
        self.program.release()


@dataclass(frozen=True)
class FrameTarget(Node):
    """A float RGBA render target of one size (cached: a drag alternates two sizes)."""

    width: int
    height: int
    kind: ClassVar[str] = "frame_target"

    def build(self, ctx: BuildContext) -> "TargetBuffers":
        return TargetBuffers(ctx.gl, self.width, self.height)

    def nbytes(self, value: Any) -> int:
        return self.width * self.height * 16


class TargetBuffers:
    """The colour texture and its framebuffer; ``release`` frees both."""

    def __init__(self, gl: Any, width: int, height: int) -> None:
        self.color = gl.texture((width, height), 4, dtype="f4")
        self.fbo = gl.framebuffer(color_attachments=[self.color])

    def release(self) -> None:
        self.fbo.release()
        self.color.release()


__all__ = ["BRICK", "CompiledProgram", "EmptySpaceMap", "FrameTarget", "GradientField", "MinMaxBricks",
           "ProgramVariant", "TargetBuffers", "TfLut", "TfTable", "VolumeTexture", "gradient_field_scale"]
