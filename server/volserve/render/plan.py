"""From a scene to a plan: pure data saying which passes to draw, with what, into what.

A :class:`Plan` is a tuple of :class:`Pass`\\ es; each names its program (shaders +
defines), the resources bound to its samplers (resource nodes, render/nodes.py), its
uniforms, its geometry and its blend state. ``render.renderer`` picks the planner from
``render/renderers``. No GL import, so tests can assert what a scene costs without a
context, and the frame loop (render/renderer.py) knows no renderer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Mapping

from .nodes import FrameTarget, Node, ProgramVariant
from .volume_texture import dtype_mapping

if TYPE_CHECKING:
    from ..volume import Volume
    from .scene import Scene

#: "auto" precomputes the gradient field up to this many voxels (512 x 256^2: 192 MiB of
#: half-float RGB). Measured on aneurism 256^3 at 512^2 step 0.5 with shading: 748 ms per
#: frame precomputed against 1135 ms on the fly (six extra trilinear fetches per sample),
#: for a one-off 0.55 s OpenCL kernel; beyond the limit memory matters more than speed.
GRADIENT_AUTO_MAX_VOXELS = 512 * 256 * 256


@dataclass(frozen=True)
class VolumeMeta:
    """What planners know of a volume: no voxels, only their description."""

    version: int
    dims: tuple[int, int, int]           # (X, Y, Z)
    spacing: tuple[float, float, float]
    value_range: tuple[float, float]
    dtype: str                            # u1 u2 i2 f4
    #: Rows of the volume's LPS direction matrix (volume/model.py): world = direction @ volume frame.
    direction: tuple[tuple[float, float, float], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    @classmethod
    def of(cls, volume: "Volume") -> "VolumeMeta":
        return cls(volume.version, tuple(volume.dims), tuple(volume.spacing),  # type: ignore[arg-type]
                   volume.value_range, volume.data.dtype.str.lstrip("<>|="),
                   tuple(getattr(volume, "direction", cls.direction)))

    @property
    def voxels(self) -> int:
        return math.prod(self.dims)

    @property
    def extent(self):
        import numpy as np
        return (np.array(self.dims, dtype=np.float64) - 1.0) * np.array(self.spacing)

    @property
    def value_mapping(self) -> tuple[float, float]:
        """(A, B) with data value = A * texel + B (render/volume_texture.py)."""
        return dtype_mapping(self.dtype, self.value_range)


@dataclass(frozen=True)
class FrameRequest:
    width: int
    height: int
    interactive: bool = False
    floor: bool = False      # the benchmark's texture-fetch-only cost floor (ray caster only)


# -- geometry and blending ------------------------------------------------------------

@dataclass(frozen=True)
class FullScreenTriangle:
    """Three vertices from gl_VertexID covering the viewport: one fragment per pixel."""


@dataclass(frozen=True)
class ProxySlices:
    """``n`` instances of a 12-vertex fan (up to 6 polygon corners) the vertex shader places."""

    n: int
    vertices_per_slice: int = 12


@dataclass(frozen=True)
class InstancedSplats:
    """One 4-vertex triangle strip per record of buckets ``lo..hi`` (inclusive) of ``source``.

    ``source`` is a node whose value has ``bucket_range(lo, hi) -> (first, count)`` (the
    bucketed splats, splat/nodes.py); the pass binds it as a sampler too. GLSL 4.30 has no
    gl_BaseInstance, so the frame loop sets ``uniform int u_instance_first`` and instance i
    reads record ``u_instance_first + gl_InstanceID``.
    """

    source: Node
    lo: int
    hi: int


@dataclass(frozen=True)
class BlendState:
    """Fixed-function blending: factor names as in OpenGL, lower case (``one_minus_dst_alpha``)."""

    src_rgb: str
    dst_rgb: str
    src_alpha: str
    dst_alpha: str
    equation: str = "add"


#: Front-to-back "under" (Porter–Duff): dst += (1 − dst.a)·src on premultiplied colour,
#: the recursion of thesis Eq. 2.26 evaluated from the eye outwards.
UNDER = BlendState("one_minus_dst_alpha", "one", "one_minus_dst_alpha", "one")


@dataclass(frozen=True)
class Pass:
    """One draw. ``resources`` maps sampler uniform names to nodes; ``uniforms`` are the
    only other uniforms the frame loop may set (a typo is an error, not a silent no-op)."""

    name: str
    program: ProgramVariant
    resources: Mapping[str, Node] = field(default_factory=dict)
    uniforms: Mapping[str, Any] = field(default_factory=dict)
    geometry: FullScreenTriangle | ProxySlices | InstancedSplats = FullScreenTriangle()
    blend: BlendState | None = None
    clear: tuple[float, float, float, float] | None = None   # clear the target first
    target: Node | None = None   # a node whose value has ``.fbo`` (sheets, layers); None: the frame
    #: (x, y, width, height) in pixels of the frame, y up from its bottom row as GL counts: the pass draws
    #: (and clears) only there, and the frame loop sets its shaders' ``u_origin`` to (x, y) so they place
    #: their pixels (several views in one target, one read-back: search/views.py). None: the whole frame.
    viewport: tuple[int, int, int, int] | None = None

    @property
    def defines(self) -> tuple[tuple[str, Any], ...]:
        return self.program.defines


@dataclass(frozen=True)
class Plan:
    passes: tuple[Pass, ...]
    width: int
    height: int
    step: float          # voxels, after the interactive override
    interactive: bool

    @property
    def target(self) -> FrameTarget:
        return FrameTarget(self.width, self.height)

    @property
    def resources(self) -> frozenset[Node]:
        """Every node the passes bind, with their inputs (transitively): what the frame may build."""
        out: set[Node] = set()
        todo = [n for p in self.passes for n in (*p.resources.values(), *((p.target,) if p.target else ()))]
        while todo:
            n = todo.pop()
            if n not in out:
                out.add(n)
                todo.extend(n.inputs())
        return frozenset(out)

    @property
    def kinds(self) -> frozenset[str]:
        """The kinds of :attr:`resources` (``{"volume_texture", "tf_table", ...}``)."""
        return frozenset(n.kind for n in self.resources)


def sorted_defines(defines: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    """Defines as a program cache key: sorted, so equal feature sets give one variant."""
    return tuple(sorted(defines.items()))


def make_plan(scene: "Scene", volume: VolumeMeta, width: int, height: int, *, interactive: bool = False,
              floor: bool = False) -> Plan:
    """The plan for one frame, by the renderer ``scene.render.renderer`` names.

    Interactive frames render at ``render.interactive.scale`` of the requested size with the
    coarser ``render.interactive.step``; the caller upscales.
    """
    from .renderers import RENDERERS   # the table imports this module for its data types
    entry = RENDERERS[scene.render.renderer]
    return entry.plan(scene, volume, FrameRequest(width, height, interactive, floor))


def frame_size(scene: "Scene", request: FrameRequest) -> tuple[int, int]:
    """The rendered size: interactive frames are scaled down (the client upscales)."""
    if not request.interactive:
        return request.width, request.height
    s = scene.render.interactive.scale
    return max(1, round(request.width * s)), max(1, round(request.height * s))
