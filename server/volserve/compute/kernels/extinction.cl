// Mean extinction tau (per reference step D0) and mean tau * rgb over each light-cache cell: the extinction volume of thesis 4.3.1 at a resolution of its own (Fig. 4.11).
//
// Build define: VALUE_T (uchar, ushort, short, float). One work-item per cell. Cell (i, j, k) of the
// (cx, cy, cz) grid covers voxel coordinates [i c, (i + 1) c] per axis (voxel centres at integers,
// c = (N - 1) / cells: the cells tile the volume's box). It is sampled at s_x s_y s_z sub-cell
// midpoints, each trilinearly interpolated and classified by the TF table: entry e of n holds
// (r, g, b, alpha per D0) at data value lo + e (hi - lo)/(n - 1), linearly interpolated and clamped
// at the ends, tau = -ln(1 - alpha) (include/lut.glsl does the same per ray sample). The input is
// the z-slab of volume planes [z_in0, z_in0 + planes) that the cells [cz0, cz0 + ncz) read.

inline float voxel(__global const VALUE_T *d, uint nx, uint ny, uint x, uint y, uint z)
{
    return (float)d[((size_t)z * ny + y) * nx + x];
}

inline float trilinear(__global const VALUE_T *d, uint nx, uint ny, uint nz, uint z_in0, float3 p)
{
    const float3 hi = (float3)((float)nx - 1.0f, (float)ny - 1.0f, (float)nz - 1.0f);
    p = clamp(p, (float3)(0.0f), hi);
    const uint x0 = min((uint)floor(p.x), nx - 2u), y0 = min((uint)floor(p.y), ny - 2u);
    const uint z0 = min((uint)floor(p.z), nz - 2u);
    const float fx = p.x - (float)x0, fy = p.y - (float)y0, fz = p.z - (float)z0;
    const uint zl = z0 - z_in0;
    const float c00 = mix(voxel(d, nx, ny, x0, y0, zl), voxel(d, nx, ny, x0 + 1, y0, zl), fx);
    const float c10 = mix(voxel(d, nx, ny, x0, y0 + 1, zl), voxel(d, nx, ny, x0 + 1, y0 + 1, zl), fx);
    const float c01 = mix(voxel(d, nx, ny, x0, y0, zl + 1), voxel(d, nx, ny, x0 + 1, y0, zl + 1), fx);
    const float c11 = mix(voxel(d, nx, ny, x0, y0 + 1, zl + 1), voxel(d, nx, ny, x0 + 1, y0 + 1, zl + 1), fx);
    return mix(mix(c00, c10, fy), mix(c01, c11, fy), fz);
}

__kernel void extinction(__global const VALUE_T *data, const uint nx, const uint ny, const uint nz,
                         const uint z_in0,
                         __global const float4 *table, const uint entries, const float lo, const float scale,
                         const uint cx, const uint cy, const uint cz0, const uint ncz,
                         const float csx, const float csy, const float csz,
                         const uint sx, const uint sy, const uint sz,
                         __global float *tau, __global float *rgb, const uint with_rgb)
{
    const uint i = get_global_id(0), j = get_global_id(1), kl = get_global_id(2);
    if (i >= cx || j >= cy || kl >= ncz)
        return;
    const uint k = cz0 + kl;
    const float last = (float)(entries - 1u);
    float t_sum = 0.0f;
    float3 c_sum = (float3)(0.0f);
    for (uint c = 0; c < sz; ++c) {
        const float z = ((float)k + ((float)c + 0.5f) / (float)sz) * csz;
        for (uint b = 0; b < sy; ++b) {
            const float y = ((float)j + ((float)b + 0.5f) / (float)sy) * csy;
            for (uint a = 0; a < sx; ++a) {
                const float x = ((float)i + ((float)a + 0.5f) / (float)sx) * csx;
                const float v = trilinear(data, nx, ny, nz, z_in0, (float3)(x, y, z));
                const float u = clamp((v - lo) * scale, 0.0f, last);
                const uint e = min((uint)floor(u), entries - 2u);
                const float4 entry = mix(table[e], table[e + 1], u - (float)e);
                const float t = -log1p(-entry.w);
                t_sum += t;
                c_sum += t * entry.xyz;
            }
        }
    }
    const float inv = 1.0f / (float)(sx * sy * sz);
    const size_t o = ((size_t)kl * cy + j) * cx + i;
    tau[o] = t_sum * inv;
    if (with_rgb) {
        rgb[3 * o] = c_sum.x * inv;
        rgb[3 * o + 1] = c_sum.y * inv;
        rgb[3 * o + 2] = c_sum.z * inv;
    }
}
