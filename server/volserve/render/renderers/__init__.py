"""The renderer table: ``render.renderer`` names an entry; its ``plan`` turns a scene into passes.

Adding a renderer is one module here plus one entry below (and its shaders); the frame
loop (render/renderer.py), the options check and ``server.hello`` read this table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

from . import raycast, slicing
from . import splat_axis, splat_layered, splat_view
from . import slice as slice_plane

if TYPE_CHECKING:
    from ..plan import FrameRequest, Plan, VolumeMeta
    from ..scene import Scene


@dataclass(frozen=True)
class RendererEntry:
    name: str
    description: str
    compositing: tuple[str, ...]          # the compositing forms it supports, default first
    plan: Callable[["Scene", "VolumeMeta", "FrameRequest"], "Plan"]
    #: Sampling options beyond the step it implements ("preintegrated", "adaptive") and "gradient_opacity"
    #: (the TF's second curve, render/scene.py: gradient_opacity_conflict); others are refused.
    features: tuple[str, ...] = ()

    def to_json(self) -> dict:
        """As ``server.hello`` lists it."""
        return {"name": self.name, "description": self.description, "compositing": list(self.compositing),
                "features": list(self.features)}


RENDERERS: dict[str, RendererEntry] = {
    e.name: e for e in (
        RendererEntry("raycast", raycast.DESCRIPTION, raycast.COMPOSITING, raycast.plan, raycast.FEATURES),
        RendererEntry("slicing", slicing.DESCRIPTION, slicing.COMPOSITING, slicing.plan, slicing.FEATURES),
        RendererEntry("splat_axis", splat_axis.DESCRIPTION, splat_axis.COMPOSITING, splat_axis.plan),
        RendererEntry("splat_view", splat_view.DESCRIPTION, splat_view.COMPOSITING, splat_view.plan),
        RendererEntry("splat_layered", splat_layered.DESCRIPTION, splat_layered.COMPOSITING, splat_layered.plan),
        RendererEntry(slice_plane.NAME, slice_plane.DESCRIPTION, slice_plane.COMPOSITING, slice_plane.plan),
    )
}

__all__ = ["RENDERERS", "RendererEntry"]
