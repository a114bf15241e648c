"""Splatting (thesis 2.5 and ch. 5): kernels, footprints, effective splats and buckets.

The science lives here, free of GL: :mod:`.kernels` (the Gaussian of Eq. 5.1, the cubic of
Eq. 5.2, slab integrals, the kappa correction, footprint images), :mod:`.buckets` (effective
splats and the O(n) bucket sorts) and :mod:`.reference` (a float64 model of the sheet
methods). :mod:`.nodes` turns them into resource nodes; the planners are
``render/renderers/splat_*.py``.
"""
