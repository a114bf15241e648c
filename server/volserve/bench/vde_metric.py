"""Bench: the VDE metric's image statistics in vectorised numpy against an OpenCL (PoCL) kernel.

Answers "where does the metric pay" (DESIGN.md: "the image statistics of the VDE
metric when batched" may go to OpenCL). The kernel computes the same numbers as
:func:`volserve.search.metric.vde_scores` (checked here) — one work-item per
view pair histogram and per patch — so the timing compares like with like.
Run: ``python -m volserve.bench.vde_metric [--batch B] [--views V] [--sizes 64,128,256]``.
"""

from __future__ import annotations

import argparse
import json
import time
from itertools import combinations

import numpy as np
import pyopencl as cl

from ..compute.context import cl_context
from ..search.metric import NEIGHBOURS, VdeParams, coverage_term, drop_off, vde_scores

_SOURCE = r"""
// VDE metric statistics (thesis Eqs. 3.4-3.13) over a batch of B candidates x V views of H x W 8-bit gray.
__kernel void pair_entropy(__global const uchar *g, __global const int2 *pairs, const int npairs,
                           const int hw, __global float *out) {
    const int b = get_global_id(0) / npairs, p = get_global_id(0) % npairs;
    int hist[256];
    for (int k = 0; k < 256; ++k) hist[k] = 0;
    __global const uchar *ri = g + ((long)b * get_global_size(1) + pairs[p].x) * hw;
    __global const uchar *rj = g + ((long)b * get_global_size(1) + pairs[p].y) * hw;
    for (int k = 0; k < hw; ++k) hist[abs((int)ri[k] - (int)rj[k])]++;
    int n = 0; float clogc = 0.0f;
    for (int k = 1; k < 256; ++k) { n += hist[k]; if (hist[k]) clogc += hist[k] * log2((float)hist[k]); }
    out[get_global_id(0)] = n ? log2((float)n) - clogc / n : 0.0f;
}

// One work-item per (image, patch): sum, sum of squares and any-non-empty of a std patch, and the
// summed 4-neighbour deviation of a deviation patch (edge replicated).
__kernel void patch_stats(__global const uchar *g, __global const uchar *ne, const int h, const int w,
                          const int ps, const int pd, __global float4 *std_out, __global float2 *dev_out) {
    const int img = get_global_id(0), patch = get_global_id(1);
    __global const uchar *r = g + (long)img * h * w;
    __global const uchar *m = ne + (long)img * h * w;
    const int scols = (w + ps - 1) / ps, srows = (h + ps - 1) / ps;
    const int dcols = (w + pd - 1) / pd, drows = (h + pd - 1) / pd;
    if (patch < srows * scols) {
        int r0 = (patch / scols) * ps, c0 = (patch % scols) * ps;
        float s = 0, s2 = 0; int any = 0, n = 0;
        for (int y = r0; y < min(r0 + ps, h); ++y)
            for (int x = c0; x < min(c0 + ps, w); ++x) { float v = r[y * w + x]; s += v; s2 += v * v; any |= m[y * w + x]; ++n; }
        std_out[(long)img * srows * scols + patch] = (float4)(s / n, s2 / n, (float)any, 0);
    }
    if (patch < drows * dcols) {
        int r0 = (patch / dcols) * pd, c0 = (patch % dcols) * pd;
        const int du[4] = {1, -1, 0, 1}, dv[4] = {0, 1, 1, 1};
        float s = 0; int any = 0, n = 0;
        for (int y = r0; y < min(r0 + pd, h); ++y)
            for (int x = c0; x < min(c0 + pd, w); ++x) {
                int c = r[y * w + x];
                for (int k = 0; k < 4; ++k) {
                    int yy = clamp(y + du[k], 0, h - 1), xx = clamp(x + dv[k], 0, w - 1);
                    s += abs(c - (int)r[yy * w + xx]);
                }
                any |= m[y * w + x]; ++n;
            }
        dev_out[(long)img * drows * dcols + patch] = (float2)(s / (4.0f * n), (float)any);
    }
}
"""


class ClVdeStats:
    """The metric's statistics on the process's OpenCL device (float32 accumulation)."""

    def __init__(self, params: VdeParams = VdeParams()) -> None:
        self.ctx = cl_context()
        prog = cl.Program(self.ctx.context, _SOURCE).build()
        self.pair_entropy = cl.Kernel(prog, "pair_entropy")
        self.patch_stats = cl.Kernel(prog, "patch_stats")
        self.params = params

    def scores(self, gray: np.ndarray, nonempty: np.ndarray) -> dict[str, np.ndarray]:
        p = self.params
        b, v, h, w = gray.shape
        pairs = np.array(list(combinations(range(v), 2)), dtype=np.int32).reshape(-1, 2)
        mf = cl.mem_flags
        q = self.ctx.queue
        g = np.ascontiguousarray(np.where(nonempty, gray, 0), dtype=np.uint8)
        gbuf = cl.Buffer(self.ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=g)
        nbuf = cl.Buffer(self.ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=nonempty.astype(np.uint8))
        pbuf = cl.Buffer(self.ctx.context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=pairs)
        ent = np.empty(b * len(pairs), np.float32)
        ebuf = cl.Buffer(self.ctx.context, mf.WRITE_ONLY, ent.nbytes)
        self.pair_entropy(q, (b * len(pairs), v), (1, v), gbuf, pbuf, np.int32(len(pairs)),
                               np.int32(h * w), ebuf)
        ns = -(-h // p.std_patch) * -(-w // p.std_patch)
        nd = -(-h // p.dev_patch) * -(-w // p.dev_patch)
        std = np.empty((b * v, ns, 4), np.float32)
        dev = np.empty((b * v, nd, 2), np.float32)
        sbuf = cl.Buffer(self.ctx.context, mf.WRITE_ONLY, std.nbytes)
        dbuf = cl.Buffer(self.ctx.context, mf.WRITE_ONLY, dev.nbytes)
        self.patch_stats(q, (b * v, max(ns, nd)), None, gbuf, nbuf, np.int32(h), np.int32(w),
                              np.int32(p.std_patch), np.int32(p.dev_patch), sbuf, dbuf)
        cl.enqueue_copy(q, ent, ebuf)
        cl.enqueue_copy(q, std, sbuf)
        cl.enqueue_copy(q, dev, dbuf)
        m_h = ent.reshape(b, -1).mean(axis=1) if len(pairs) else np.zeros(b)
        sd = np.sqrt(np.maximum(std[..., 1] - std[..., 0] ** 2, 0)).reshape(b, -1)
        smask = std[..., 2].reshape(b, -1) > 0
        dmask = dev[..., 1].reshape(b, -1) > 0
        sigma = np.where(smask.any(1), (sd * smask).sum(1) / np.maximum(smask.sum(1), 1), 0)
        o = np.where(dmask.any(1), (dev[..., 0].reshape(b, -1) * dmask).sum(1) / np.maximum(dmask.sum(1), 1), 0)
        theta = nonempty.reshape(b, v, -1).mean(axis=2).mean(axis=1)
        m_n = drop_off(sigma, p.a_sigma, p.b_sigma) * drop_off(o, p.a_o, p.b_o)
        return {"m": m_h * m_n * coverage_term(theta, p.b_theta), "m_h": m_h, "sigma": sigma, "o": o}


def _time(fn, repeat: int) -> float:
    fn()
    t = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t) / repeat


def run(batch: int = 1, views: int = 6, sizes: tuple[int, ...] = (64, 128, 256), repeat: int = 20) -> list[dict]:
    assert len(NEIGHBOURS) == 4
    rng = np.random.default_rng(0)
    cl_stats = ClVdeStats()
    rows = []
    for s in sizes:
        # Smooth images with low noise (so M_N is not 0 and the whole formula is compared).
        base = rng.integers(40, 200, (batch, views, 1, 1)) + rng.normal(0, 3, (batch, views, s, s))
        gray = np.clip(np.rint(base), 0, 255).astype(np.uint8)
        yy, xx = np.mgrid[:s, :s] / s
        centres = rng.uniform(0.4, 0.6, (batch, views, 2, 1, 1))
        ne = (yy - centres[:, :, 0]) ** 2 + (xx - centres[:, :, 1]) ** 2 < 0.35 ** 2   # a disc per view
        ref = vde_scores(gray, ne)
        got = cl_stats.scores(gray, ne)
        # The literal noise term is 0 on these discs (their silhouettes), so compare the parts, not just M.
        diff = {k: float(np.abs(getattr(ref, k) - got[k]).max()) for k in ("m", "m_h", "sigma", "o")}
        rows.append({"size": s, "views": views, "batch": batch,
                     "numpy_ms": 1e3 * _time(lambda: vde_scores(gray, ne), repeat),
                     "opencl_ms": 1e3 * _time(lambda: cl_stats.scores(gray, ne), repeat),
                     "m_h": float(ref.m_h[0]), "max_abs_diff": diff,
                     "device": cl_stats.ctx.device.name.strip()})
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--views", type=int, default=6)
    ap.add_argument("--sizes", default="64,128,256")
    args = ap.parse_args()
    print(json.dumps(run(args.batch, args.views, tuple(int(s) for s in args.sizes.split(","))), indent=1))


if __name__ == "__main__":
    main()
