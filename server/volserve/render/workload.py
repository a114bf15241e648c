"""What one frame costs, before it is drawn: the samples bound of a frame, and the quality ladder.

``samples_bound`` is the number of volume samples a frame may take at most: pixels times the
samples along the longest chord of the volume box (its diagonal) at the world step. The ray
caster's loop runs at most that many iterations per pixel (``u_max_steps`` is the same
number, cropped box), the slicing renderer draws at most that many slices over every pixel.
The gateway checks it against ``limits.max_samples_per_frame`` before a frame is queued
(issue 12, hole 4: one 2048² frame at step 1e-4 held the worker for 464 s; step 1e-9
overflowed ``u_max_steps``), and the engine reports it in every frame header, from which the
gateway learns the worker's throughput.

The *quality ladder* is how a frame-time target becomes an image scale and a step (like
ParaView's LOD: resolution first, then sampling): a relative cost ``r`` (1 = the full image
at the still's step) maps to ``scale = r^(1/3)`` and ``step ratio = scale² / r``, so a
reduction is taken two thirds from pixels and one third from samples per ray (in log
terms). ``r`` moves on a ladder of ``2^(-k/2)``, so a drag alternates between few frame
sizes and the render targets they need stay cached. No GL, no numpy in the gateway's path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

#: Coarsest interactive image scale and step ratio the controller may choose.
MIN_SCALE = 0.1
MAX_STEP_RATIO = 8.0
#: Rung of a preview when nothing is known yet of the worker's speed (1/64 of the still's cost).
PREVIEW_RUNG = 12
#: Rungs of the quality ladder: r = 2^(-k/2) for k in 0..LADDER (past rung 20 both scale and step are at their bounds).
LADDER = 20


def samples_bound(width: int, height: int, dims: Sequence[int], spacing: Sequence[float], step: float) -> int:
    """Upper bound of the samples one frame takes: pixels × (diagonal / world step + 2).

    ``step`` is in voxels of the smallest spacing (``render.step``), as the renderers read it.
    """
    extent = [max(int(n) - 1, 0) * float(s) for n, s in zip(dims, spacing)]
    diagonal = math.sqrt(sum(e * e for e in extent))
    world_step = float(step) * min(float(s) for s in spacing)
    if not (world_step > 0.0 and math.isfinite(world_step)):
        return 2**63
    per_ray = math.ceil(diagonal / world_step) + 2
    return int(width) * int(height) * per_ray


@dataclass(frozen=True)
class Quality:
    """One rung: image scale and step ratio (interactive step / still step) of an interactive frame."""

    rung: int
    scale: float
    step_ratio: float

    def to_json(self) -> dict:
        return {"rung": self.rung, "scale": self.scale, "step_ratio": round(self.step_ratio, 4)}

    @property
    def cost(self) -> float:
        return rung_cost(self.rung)


def rung_cost(rung: int) -> float:
    return 2.0 ** (-rung / 2.0)


def quality(rung: int) -> Quality:
    """The image scale and step ratio of ladder rung ``rung``."""
    rung = min(max(int(rung), 0), LADDER)
    r = rung_cost(rung)
    scale = min(1.0, max(MIN_SCALE, r ** (1.0 / 3.0)))
    ratio = min(MAX_STEP_RATIO, max(1.0, scale * scale / r))
    # Round the scale so equal rungs give equal frame sizes; 1/64 steps are finer than a pixel of most views.
    scale = max(MIN_SCALE, round(scale * 64) / 64)
    return Quality(rung, scale, ratio)


def rung_for(relative_cost: float) -> int:
    """The finest rung whose cost is at most ``relative_cost`` (clamped to the ladder)."""
    if not relative_cost > 0.0:
        return LADDER
    if relative_cost >= 1.0:
        return 0
    return min(LADDER, max(0, math.ceil(-2.0 * math.log2(relative_cost) - 1e-9)))


def rung_of(scale: float, step: float, still_step: float) -> int:
    """The rung nearest to a scene's own interactive settings (where a stream starts)."""
    ratio = max(1.0, step / still_step) if still_step > 0 else 1.0
    return rung_for(scale * scale / ratio)


__all__ = ["LADDER", "MAX_STEP_RATIO", "MIN_SCALE", "PREVIEW_RUNG", "Quality", "quality", "rung_cost", "rung_for", "rung_of",
           "samples_bound"]
