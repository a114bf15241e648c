// 3D summed-area table (Crow 1984; thesis 4.3.1) of a float grid in 32.32 fixed point with wrap-around uint64 sums: every box sum by inclusion-exclusion is exact.
//
// S has (cz + 1, cy + 1, cx + 1) entries, zero on index 0 of every axis (the border that makes index -1
// of the cell grid exist): S[z][y][x] = sum of q(v) over the cells [0, x) x [0, y) x [0, z), with
// q(v) = round_to_nearest_even(v * 2^32). The running sums may wrap past 2^64: unsigned arithmetic is
// arithmetic mod 2^64, so the eight-term inclusion-exclusion of a box returns its true fixed-point sum
// whenever that sum is below 2^64 (light/sat.py bounds the grid so that even the whole grid's is).
// The buffer arrives zeroed; three passes of running sums, one per axis.

__kernel void sat_rows(__global const float *v, const uint cx, const uint cy, const uint cz, __global ulong *s)
{
    const uint y = get_global_id(0), z = get_global_id(1);
    if (y >= cy || z >= cz)
        return;
    const size_t in = ((size_t)z * cy + y) * cx;
    const size_t out = ((size_t)(z + 1) * (cy + 1) + (y + 1)) * (cx + 1) + 1;
    ulong acc = 0;
    for (uint x = 0; x < cx; ++x) {
        // v * 2^32 is exact in float (a power of two); the conversion rounds to the nearest integer.
        acc += (ulong)rint(v[in + x] * 0x1p32f);
        s[out + x] = acc;
    }
}

// Running sums over y for every (x, z) column of the (cz1, cy1, cx1) table, in place.
__kernel void sat_columns(__global ulong *s, const uint cx1, const uint cy1, const uint cz1)
{
    const uint x = get_global_id(0), z = get_global_id(1);
    if (x >= cx1 || z >= cz1)
        return;
    size_t i = (size_t)z * cy1 * cx1 + x;
    ulong acc = 0;
    for (uint y = 0; y < cy1; ++y, i += cx1) {
        acc += s[i];
        s[i] = acc;
    }
}

// Running sums over z for every (x, y), in place.
__kernel void sat_planes(__global ulong *s, const uint cx1, const uint cy1, const uint cz1)
{
    const uint x = get_global_id(0), y = get_global_id(1);
    if (x >= cx1 || y >= cy1)
        return;
    const size_t plane = (size_t)cy1 * cx1;
    size_t i = (size_t)y * cx1 + x;
    ulong acc = 0;
    for (uint z = 0; z < cz1; ++z, i += plane) {
        acc += s[i];
        s[i] = acc;
    }
}
