"""The light cache as resource nodes (thesis Algorithm 4 through the resource graph).

::

    TfTable ── ExtinctionVolume(tau) ── ExtinctionSAT(tau) ─┬─ AmbientCache (shells, radius, bleeding)
            └─ ExtinctionVolume(rgb) ── ExtinctionSAT(rgb) ─┘   (bleeding only)
                                        ExtinctionSAT(tau) ──── ShadowCache(cone) per light
    VolumeTexture + TfLut ───────────────────────────────────── ShadowCache(ray) per light
    AO and shadow caches, four at a time ────────────────────── LightCache (RGBA: one lookup)

Keys hold versions (``tf``, ``volume``), the cache grid and the parameters that define each
resource, so Algorithm 4's invalidation falls out of the keys: orbiting changes none of them
(volume-fixed lights); moving a light changes only its :class:`LightGeometry`, i.e. only its
shadow cache (and the copy of it in its pack); a TF edit changes ``tf`` in every one of them; the AO radius is a key of the AO
cache alone. A camera-fixed light's geometry moves with the camera, and so its cache rebuilds
on orbit, as Algorithm 4 says it must.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..render.nodes import TfLut, TfTable, VolumeTexture
from ..render.resources import PROGRAM_BYTES, BuildContext, Node
from .geometry import CacheGrid, Cut, LightGeometry


def _grid(ctx: BuildContext, volume: int, cells: tuple[int, int, int]) -> tuple[CacheGrid, float]:
    vol = ctx.volume(volume)
    extent = tuple(float((n - 1) * s) for n, s in zip(vol.dims, vol.spacing))
    return CacheGrid(tuple(cells), extent), float(min(vol.spacing))  # type: ignore[arg-type]


@dataclass(frozen=True)
class LightProgram(Node):
    """A compiled light-cache compute shader (``shaders/light_*.comp``) and its defines."""

    name: str
    defines: tuple[tuple[str, Any], ...] = ()
    kind: ClassVar[str] = "light_program"

    def build(self, ctx: BuildContext) -> Any:
        from .gpu import compile_compute
        return compile_compute(ctx.gl, self.name, dict(self.defines))

    def nbytes(self, value: Any) -> int:
        return PROGRAM_BYTES


class ExtinctionCells:
    """Mean τ (or τ·RGB) per cell, float32 (cz, cy, cx[, 3])."""

    def __init__(self, values: np.ndarray) -> None:
        self.values = values

    @property
    def nbytes(self) -> int:
        return int(self.values.nbytes)


@dataclass(frozen=True)
class ExtinctionVolume(Node):
    """τ (``channel`` "tau") or τ·RGB ("rgb") per light-cache cell, by OpenCL (light/extinction.py)."""

    tf: int
    volume: int
    cells: tuple[int, int, int]
    channel: str = "tau"
    cut: Cut | None = None          # crop box and clip planes: cut-away cells hold no extinction
    kind: ClassVar[str] = "extinction_volume"
    memory: ClassVar[str] = "host"

    def inputs(self) -> tuple[Node, ...]:
        return (TfTable(self.tf, self.volume),)

    def build(self, ctx: BuildContext, table: Any) -> ExtinctionCells:
        from .extinction import extinction_volume
        tau, rgb = extinction_volume(ctx.volume(self.volume).data, table, self.cells, with_rgb=self.channel == "rgb")
        values = tau if self.channel == "tau" else rgb
        if self.cut is not None:
            kept = self.cut.coverage(_grid(ctx, self.volume, self.cells)[0])
            values = values * (kept if values.ndim == 3 else kept[..., None])
        return ExtinctionCells(values)


class SatTextures:
    """The SAT of one or three channels as RG32UI 3D textures (light/sat.py)."""

    def __init__(self, textures: list[Any], nbytes: int) -> None:
        self.textures = textures
        self.nbytes = nbytes

    def release(self) -> None:
        for t in self.textures:
            t.release()


@dataclass(frozen=True)
class ExtinctionSAT(Node):
    """The exact fixed-point summed-area table of an :class:`ExtinctionVolume`, on the GPU."""

    tf: int
    volume: int
    cells: tuple[int, int, int]
    channel: str = "tau"
    cut: Cut | None = None
    kind: ClassVar[str] = "extinction_sat"

    def inputs(self) -> tuple[Node, ...]:
        return (ExtinctionVolume(self.tf, self.volume, self.cells, self.channel, self.cut),)

    def build(self, ctx: BuildContext, cells: ExtinctionCells) -> SatTextures:
        from .sat import build_sat, upload_sat
        v = cells.values
        planes = [v] if v.ndim == 3 else [v[..., k] for k in range(v.shape[-1])]
        textures, nbytes = [], 0
        for plane in planes:
            sat = build_sat(plane)
            textures.append(upload_sat(ctx.gl, sat))
            nbytes += sat.nbytes
        return SatTextures(textures, nbytes)


@dataclass(frozen=True)
class AmbientCache(Node):
    """AO (and bleeding) optical depth per cache point from cube shells (light/ambient.py)."""

    tf: int
    volume: int
    cells: tuple[int, int, int]
    shells: int
    radius: float           # voxels of the smallest spacing
    bleeding: bool = False
    cut: Cut | None = None
    kind: ClassVar[str] = "ao_cache"

    def inputs(self) -> tuple[Node, ...]:
        sats: tuple[Node, ...] = (ExtinctionSAT(self.tf, self.volume, self.cells, "tau", self.cut),)
        if self.bleeding:
            sats += (ExtinctionSAT(self.tf, self.volume, self.cells, "rgb", self.cut),)
        defines = (("N_SHELLS", self.shells),) + ((("BLEEDING", True),) if self.bleeding else ())
        return sats + (LightProgram("light_ao.comp", defines),)

    def build(self, ctx: BuildContext, *inputs: Any) -> Any:
        from .ambient import run_ambient, shell_table
        *sats, program = inputs
        grid, d0 = _grid(ctx, self.volume, self.cells)
        half, weight, _ = shell_table(grid, self.radius * d0, self.shells, d0)
        textures = [t for s in sats for t in s.textures]
        return run_ambient(ctx.gl, program, textures, grid, half, weight, self.bleeding)


@dataclass(frozen=True)
class ShadowCache(Node):
    """One light's optical depth per cache point: a soft-shadow cone (``method`` "cone") or shadow rays ("ray").

    ``lut`` (ray method only) is the classification's uniforms (name, value) the planner computed
    for this TF and volume, so the rays classify samples exactly as the ray caster does.
    """

    tf: int
    volume: int
    cells: tuple[int, int, int]
    light: LightGeometry
    method: str = "cone"
    samples_per_unit: float = 50.0
    growth: float = 0.0
    lut: tuple[tuple[str, Any], ...] = ()
    cut: Cut | None = None
    kind: ClassVar[str] = "shadow_cache"

    def inputs(self) -> tuple[Node, ...]:
        from .shadows import cut_defines, ray_targets
        if self.method == "cone":
            return (ExtinctionSAT(self.tf, self.volume, self.cells, "tau", self.cut),
                    LightProgram("light_shadow.comp", cut_defines(self.cut)))
        return (VolumeTexture(self.volume), TfLut(self.tf, self.volume),
                LightProgram("light_shadow_ray.comp", (("N_TARGETS", ray_targets(self.light)),) + cut_defines(self.cut)))

    def build(self, ctx: BuildContext, *inputs: Any) -> Any:
        from .shadows import run_cone, run_rays
        grid, d0 = _grid(ctx, self.volume, self.cells)
        if self.method == "cone":
            sat, program = inputs
            return run_cone(ctx.gl, program, sat.textures[0], grid, self.light, self.samples_per_unit,
                            self.growth, d0, self.cut)
        volume_tex, lut_tex, program = inputs
        return run_rays(ctx.gl, program, volume_tex, lut_tex, dict(self.lut), grid, self.light,
                        self.samples_per_unit, self.cut)


@dataclass(frozen=True)
class LightCache(Node):
    """Up to four terms (AO, shadows) packed into one RGBA texture: the renderers' one lookup per sample.

    Its key is its terms' keys, so a term that rebuilds rebuilds its pack too — a copy of one
    value per cache point, cheap beside any term's own build.
    """

    terms: tuple[Node, ...]
    kind: ClassVar[str] = "light_cache"

    def inputs(self) -> tuple[Node, ...]:
        return self.terms + (LightProgram("light_pack.comp", (("N_TERMS", len(self.terms)),)),)

    def build(self, ctx: BuildContext, *inputs: Any) -> Any:
        from .gpu import cache_texture, dispatch
        *terms, program = inputs
        points = tuple(terms[0].size)
        out = cache_texture(ctx.gl, points, 4)
        for unit, tex in enumerate(terms):
            tex.use(location=unit)
            program[f"u_term{unit}"].value = unit
        program["u_points"].value = points
        dispatch(ctx.gl, program, out, points)
        return out


__all__ = ["AmbientCache", "ExtinctionSAT", "ExtinctionVolume", "LightCache", "LightProgram", "ShadowCache"]
