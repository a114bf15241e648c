// Min and max of each B³ brick over voxels [b·B, (b+1)·B] per axis (a one-voxel apron on the high side, clamped to the volume): the values trilinear samples inside the brick can read.
//
// Build define: VALUE_T (uchar, ushort, short, float). One work-item per brick; the input may be a z-slab of the
// volume starting at plane z_in0 (so large volumes can be processed in pieces), output bricks start at brick row bz0.

__kernel void minmax_bricks(__global const VALUE_T *data,
                            const uint nx, const uint ny, const uint nz,  // full volume size
                            const uint z_in0,                             // first z plane held in data
                            const uint brick,
                            const uint nbx, const uint nby, const uint nbz_slab, const uint bz0,
                            __global float2 *out)                         // (nbz_slab, nby, nbx): (min, max)
{
    const uint bx = get_global_id(0), by = get_global_id(1), bzl = get_global_id(2);
    if (bx >= nbx || by >= nby || bzl >= nbz_slab)  // the launch grid is rounded up to whole work-groups
        return;
    const uint x0 = bx * brick, x1 = min(x0 + brick, nx - 1u);
    const uint y0 = by * brick, y1 = min(y0 + brick, ny - 1u);
    const uint z0 = (bz0 + bzl) * brick, z1 = min(z0 + brick, nz - 1u);

    float lo = INFINITY, hi = -INFINITY;
    for (uint z = z0; z <= z1; ++z) {
        for (uint y = y0; y <= y1; ++y) {
            __global const VALUE_T *row = data + ((size_t)(z - z_in0) * ny + y) * nx;
            for (uint x = x0; x <= x1; ++x) {
                const float v = (float)row[x];  // exact for every VALUE_T
                lo = fmin(lo, v);
                hi = fmax(hi, v);
            }
        }
    }
    out[((size_t)bzl * nby + by) * nbx + bx] = (float2)(lo, hi);
}
