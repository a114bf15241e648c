"""From a scene to a plan: the passes to run, their compile-time defines, the resources they need.

Pure function of the scene and the frame request — no GL import — so tests can assert
what a scene costs without a context.
"""

from __future__ import annotations

from dataclasses import dataclass

from .scene import Scene

#: Resources the ray caster may need; each is built lazily by render/resources.py.
VOLUME_TEXTURE = "volume_texture"
TF_LUT = "tf_lut"
MINMAX_BRICKS = "minmax_bricks"
EMPTY_SPACE_MAP = "empty_space_map"
GRADIENT_FIELD = "gradient_field"

#: "auto" precomputes the gradient field up to this many voxels (512 x 256^2: 192 MiB of
#: half-float RGB). Measured on aneurism 256^3 at 512^2 step 0.5 with shading: 748 ms per
#: frame precomputed against 1135 ms on the fly (six extra trilinear fetches per sample),
#: for a one-off 0.55 s OpenCL kernel; beyond the limit memory matters more than speed.
GRADIENT_AUTO_MAX_VOXELS = 512 * 256 * 256

#: Compositing forms for which a brick with zero opacity contributes nothing; MIP, MinIP
#: and average look at every value, so skipping would change their result.
_SKIPPABLE = ("extinction", "alpha")


@dataclass(frozen=True)
class PassPlan:
    name: str
    shader: str
    defines: tuple[tuple[str, object], ...]   # sorted: part of the program cache key
    requires: frozenset[str]


@dataclass(frozen=True)
class Plan:
    passes: tuple[PassPlan, ...]
    width: int
    height: int
    step: float          # voxels, after the interactive override
    interactive: bool

    @property
    def resources(self) -> frozenset[str]:
        out: frozenset[str] = frozenset()
        for p in self.passes:
            out |= p.requires
        return out


def make_plan(scene: Scene, width: int, height: int, interactive: bool = False, floor: bool = False,
              voxels: int = 0) -> Plan:
    """The plan for one frame.

    Interactive frames render at ``render.interactive.scale`` of the requested size with the
    coarser ``render.interactive.step``; the caller upscales. ``floor`` plans the
    texture-fetch-only loop used as the benchmark's cost floor. ``voxels`` (the volume's
    voxel count) resolves ``render.gradients = "auto"``.
    """
    opts = scene.render.for_quality(interactive)
    if interactive:
        width = max(1, round(width * opts.interactive.scale))
        height = max(1, round(height * opts.interactive.scale))
    requires = {VOLUME_TEXTURE}
    defines: dict[str, object] = {}
    if floor:
        defines["FLOOR"] = True
    else:
        requires.add(TF_LUT)
        defines[f"COMPOSITING_{opts.compositing.upper()}"] = True
        if opts.compositing in _SKIPPABLE:
            if opts.skip_empty:
                defines["SKIP_EMPTY"] = True
                requires |= {MINMAX_BRICKS, EMPTY_SPACE_MAP}
            if opts.shading:
                defines["SHADING"] = True
                precompute = opts.gradients == "precomputed" or (
                    opts.gradients == "auto" and voxels <= GRADIENT_AUTO_MAX_VOXELS)
                if precompute:
                    defines["GRADIENT_PRECOMPUTED"] = True
                    requires.add(GRADIENT_FIELD)
        if opts.clip_planes:
            defines["N_CLIP_PLANES"] = len(opts.clip_planes)
    raycast = PassPlan("raycast", "raycast.frag", tuple(sorted(defines.items())), frozenset(requires))
    return Plan(passes=(raycast,), width=width, height=height, step=opts.step, interactive=interactive)
