"""Pre-integrated classification (Engel, Kraus, Ertl 2001) in the integral-function form of
Lum, Wilson and Ma (2004): a 2-D table over (s_front, s_back) built in O(n^2) from 1-D prefix
integrals of the exact TF.

Along a segment of length dt whose value runs linearly from s_f to s_b, the optical depth is
dt/D0 * (T(s_b) - T(s_f)) / (s_b - s_f) with T(s) the integral of tau*D0 over the value, and
the emitted colour is the tau-weighted mean colour (K(s_b) - K(s_f)) / (T(s_b) - T(s_f)) with
K the integral of rgb*tau*D0, composited with opacity 1 - exp(-depth) (Lum et al.'s
normalised form; it neglects the attenuation inside one segment, a second-order term). The
table stores the mean tau*D0 and the mean colour, so it does not depend on the step: a step
change rebuilds nothing, and adaptive steps (render/adaptive.py) use the same table with any
segment length. The depth of a segment is then mean tau * dt, the exact integral of the TF
along the linear segment: a TF peak narrower than the step still contributes its full mass
instead of vanishing between two samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..tf import TransferFunction
from .resources import BuildContext, Node
from .transfer import INTEGER_DTYPES, exact_classification, table_grid

#: Table side for float data, and the most entries per side for integer data (one per level
#: below that): 512^2 x 16 bytes = 4 MiB.
PREINT_SIZE = 512
#: Sub-intervals per table interval for the prefix integrals (midpoint rule, second order).
_SUBSTEPS = 16


@dataclass(frozen=True)
class PreintTable:
    domain: tuple[float, float]     # data values of the first and last entry per axis
    rgba: np.ndarray                 # (n, n, 4) float32: mean rgb, mean tau*D0; [back, front]

    @property
    def n(self) -> int:
        return int(self.rgba.shape[0])

    @property
    def nbytes(self) -> int:
        return int(self.rgba.nbytes)


def preint_grid(tf: TransferFunction, value_range: tuple[float, float], dtype: str) -> tuple[float, float, int]:
    """(first value, last value, entries per axis): one entry per level for integer data up to PREINT_SIZE."""
    a, b, count = table_grid(tf, value_range, dtype, 1, PREINT_SIZE)
    if dtype in INTEGER_DTYPES:
        count = min(count, PREINT_SIZE)
    return a, b, max(2, count)


def prefix_integrals(tf: TransferFunction, value_range, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """T(x) = int tau*D0 ds and K(x) = int rgb tau*D0 ds from xs[0] to each xs[i] (exact TF, midpoint rule)."""
    n = len(xs)
    h = (xs[-1] - xs[0]) / ((n - 1) * _SUBSTEPS)
    mids = xs[0] + (np.arange((n - 1) * _SUBSTEPS) + 0.5) * h
    rgb, tau = exact_classification(tf, value_range, mids)
    t_cells = (tau * h).reshape(n - 1, _SUBSTEPS).sum(1)
    k_cells = (rgb * (tau * h)[:, None]).reshape(n - 1, _SUBSTEPS, 3).sum(1)
    T = np.concatenate([[0.0], np.cumsum(t_cells)])
    K = np.concatenate([np.zeros((1, 3)), np.cumsum(k_cells, axis=0)])
    return T, K


def build_preint_table(tf: TransferFunction, value_range: tuple[float, float], dtype: str) -> PreintTable:
    a, b, n = preint_grid(tf, value_range, dtype)
    xs = np.linspace(a, b, n)
    T, K = prefix_integrals(tf, value_range, xs)
    rgb0, tau0 = exact_classification(tf, value_range, xs)
    ds = xs[None, :] - xs[:, None]                       # [front, back]
    dT = T[None, :] - T[:, None]
    dK = K[None, :, :] - K[:, None, :]
    diag = np.abs(ds) < 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        mean_tau = np.where(diag, tau0[:, None], dT / np.where(diag, 1.0, ds))
        thin = np.abs(dT) < 1e-12
        mid = 0.5 * (rgb0[:, None, :] + rgb0[None, :, :])
        mean_rgb = np.where(thin[..., None], mid, dK / np.where(thin, 1.0, dT)[..., None])
    out = np.concatenate([np.clip(mean_rgb, 0.0, 1.0), np.maximum(mean_tau, 0.0)[..., None]], axis=-1)
    # Texture rows are the back value, columns the front value: texture(u, (front, back)).
    return PreintTable(domain=(a, b), rgba=np.ascontiguousarray(out.transpose(1, 0, 2), dtype=np.float32))


@dataclass(frozen=True)
class PreintegratedTf(Node):
    """The pre-integrated table as an n x n float RGBA texture (linear filtering): rebuilt on a TF change only."""

    tf: int
    volume: int
    kind: ClassVar[str] = "preintegrated_tf"

    def build(self, ctx: BuildContext) -> Any:
        import moderngl
        vol = ctx.volume(self.volume)
        table = build_preint_table(ctx.tf(self.tf), vol.value_range, vol.data.dtype.str.lstrip("<>|="))
        tex = ctx.gl.texture((table.n, table.n), 4, table.rgba.tobytes(), dtype="f4")
        tex.filter = (moderngl.LINEAR, moderngl.LINEAR)
        tex.repeat_x = tex.repeat_y = False
        return tex
