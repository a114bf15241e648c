"""Extinction-based illumination (thesis ch. 4): the light cache and its float64 reference.

One idea per module: ``options`` (render.illumination), ``geometry`` (the cache grid, lights
as caches see them), ``extinction`` (τ and τ·RGB per cell), ``sat`` (the exact fixed-point
summed-area table), ``ambient`` (AO / colour bleeding from cube shells), ``shadows`` (soft-shadow
cones and shadow rays), ``gpu`` (compute-shader plumbing), ``nodes`` (the resource graph),
``plan`` (what a pass binds), ``reference`` (the same models evaluated densely in float64).
"""
