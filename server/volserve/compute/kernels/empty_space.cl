// Empty-space map: 1 where the TF opacity is zero over a brick's whole [min, max] (conservative LUT indices, O(1) per brick through a prefix sum of alpha > 0).
//
// Build defines: REAL (float or double: the arithmetic of the LUT index, mirrored by compute/oracles.py),
// USE_FP64 when REAL is double. LUT entry i holds the TF at lo + i·(hi - lo)/(n - 1), and the renderer filters
// linearly between entries, so a value range [vmin, vmax] touches entries floor(u(vmin)) .. ceil(u(vmax)) with
// u(v) = (v - lo)·scale, scale = (n - 1)/(hi - lo); indices are clamped because the LUT texture clamps to edge.
#ifdef USE_FP64
#pragma OPENCL EXTENSION cl_khr_fp64 : enable
#endif

__kernel void empty_space(__global const float2 *bricks, const uint count,
                          const REAL lo, const REAL scale, const uint n,
                          __global const uint *prefix,   // n + 1 entries: prefix[i] = #(alpha[j] > 0, j < i)
                          __global uchar *out)
{
    const size_t i = get_global_id(0);
    if (i >= count)
        return;
    const float2 mm = bricks[i];
    if (!(mm.x <= mm.y)) {  // NaN (or a malformed brick): never skip what we cannot reason about
        out[i] = 0;
        return;
    }
    const REAL last = (REAL)(n - 1u);
    // Clamp in REAL before converting: values far outside the domain would overflow an int.
    const uint ilo = (uint)clamp(floor(((REAL)mm.x - lo) * scale), (REAL)0, last);
    const uint ihi = (uint)clamp(ceil(((REAL)mm.y - lo) * scale), (REAL)0, last);
    out[i] = (prefix[ihi + 1u] - prefix[ilo]) == 0u ? 1 : 0;
}
