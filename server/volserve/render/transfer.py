"""The TF as the renderers see it: a table of (r, g, b, tau*D0) over the TF's value domain.

Shared by the GL ray caster (uploaded as the LUT texture) and the float64 reference, so both
integrate exactly the same extinction function.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..tf import TransferFunction
from ..volume import Volume

#: Entries of the LUT; 4096 resolves sharp TF edges on 12-bit data without aliasing.
LUT_SIZE = 4096
#: TF opacity is clamped below 1 so tau = -ln(1 - alpha)/D0 stays finite (DESIGN.md, Numerics):
#: one opaque reference step then has optical depth ln(1e6) ~ 13.8, i.e. transmittance 1e-6.
ALPHA_MAX = 1.0 - 1e-6


@dataclass(frozen=True)
class SampledTf:
    domain: tuple[float, float]   # data values of the first and last entry
    rgba: np.ndarray              # (n, 4) float64 straight rgb and alpha per reference step
    tau: np.ndarray               # (n,) float64 optical depth of one reference step D0

    @property
    def nbytes(self) -> int:
        return int(self.rgba.nbytes + self.tau.nbytes)

    @property
    def texture_data(self) -> np.ndarray:
        """(n, 4) float32 rows of (r, g, b, tau*D0) for the LUT texture."""
        return np.column_stack([self.rgba[:, :3], self.tau]).astype(np.float32)


def tf_domain(tf: TransferFunction, value_range: tuple[float, float]) -> tuple[float, float]:
    """The data values of the table's first and last entry (planners need it without building)."""
    lo, hi = (float(v) for v in tf.resolved(value_range).domain)
    if not hi > lo:
        hi = lo + 1.0  # constant volume: any non-empty domain maps it to the first entry
    return lo, hi


def tf_table(tf: TransferFunction, volume: Volume, n: int = LUT_SIZE) -> SampledTf:
    resolved = tf.resolved(volume.value_range)
    lo, hi = tf_domain(tf, volume.value_range)
    rgba = np.asarray(resolved.lut(n), dtype=np.float64)
    alpha = np.clip(rgba[:, 3], 0.0, ALPHA_MAX)
    # Float32 round trip first so GL and the reference integrate the same tabulated numbers.
    tau = (-np.log1p(-alpha)).astype(np.float32).astype(np.float64)
    rgba = rgba.astype(np.float32).astype(np.float64)
    return SampledTf(domain=(lo, hi), rgba=rgba, tau=tau)


def reference_step(volume: Volume) -> float:
    """D0: the TF opacity is defined for a step of one voxel of the smallest spacing."""
    return float(min(volume.spacing))
