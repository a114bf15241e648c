// Gradient of a scalar volume by central differences (thesis Eq. 2.30) divided by 2·spacing, one-sided at the borders: data value units per physical length.
//
// Build define: VALUE_T (uchar, ushort, short, float). One work-item per output voxel. The input is a z-slab
// starting at plane z_in0 that includes the neighbours (one plane of halo) of the output planes z_out0...;
// output is (planes, ny, nx, 3) float32 with components (d/dx, d/dy, d/dz).

inline float voxel(__global const VALUE_T *data, uint nx, uint ny, uint x, uint y, uint z)
{
    return (float)data[((size_t)z * ny + y) * nx + x];
}

// (v[p] - v[m]) / ((p - m)·s): p - m is 2 inside, 1 at a border (one-sided difference), 0 for a single plane.
inline float difference(float vp, float vm, uint p, uint m, float inv_spacing)
{
    if (p == m)
        return 0.0f;
    // Multiplying by 0.5 is exact, and a reciprocal avoids OpenCL's 2.5-ulp single-precision division.
    return (vp - vm) * inv_spacing * (p - m == 2u ? 0.5f : 1.0f);
}

__kernel void gradient(__global const VALUE_T *data,
                       const uint nx, const uint ny, const uint nz,   // full volume size
                       const uint z_in0, const uint z_out0, const uint planes,
                       const float inv_sx, const float inv_sy, const float inv_sz,
                       __global float *out)
{
    if (get_global_id(0) >= nx || get_global_id(1) >= ny || get_global_id(2) >= planes)
        return;  // the launch grid is rounded up to whole work-groups
    const uint x = get_global_id(0), y = get_global_id(1), z = z_out0 + get_global_id(2);
    const uint xm = x > 0u ? x - 1u : x, xp = x + 1u < nx ? x + 1u : x;
    const uint ym = y > 0u ? y - 1u : y, yp = y + 1u < ny ? y + 1u : y;
    const uint zm = z > 0u ? z - 1u : z, zp = z + 1u < nz ? z + 1u : z;
    const uint zl = z - z_in0;  // z in the slab held by data

    const float gx = difference(voxel(data, nx, ny, xp, y, zl), voxel(data, nx, ny, xm, y, zl), xp, xm, inv_sx);
    const float gy = difference(voxel(data, nx, ny, x, yp, zl), voxel(data, nx, ny, x, ym, zl), yp, ym, inv_sy);
    const float gz = difference(voxel(data, nx, ny, x, y, zp - z_in0), voxel(data, nx, ny, x, y, zm - z_in0),
                                zp, zm, inv_sz);

    const size_t o = 3 * (((size_t)get_global_id(2) * ny + y) * nx + x);
    out[o] = gx;
    out[o + 1] = gy;
    out[o + 2] = gz;
}
