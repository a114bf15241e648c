// Exact box sums of the fixed-point extinction SAT (light/sat.py; thesis 4.3.1: eight lookups per cuboid) by texelFetch of two 32-bit words and emulated 64-bit wrap-around arithmetic.
//
// A SAT texture is RG32UI with (cells + 1) texels per axis, zero on index 0 of every axis: texel
// (x, y, z) holds the sum over the cells [0, x) x [0, y) x [0, z) in units of 2^-32, low word in r,
// high word in g. Never filtered: every lookup is a texelFetch of an exact integer. A box [lo, hi)
// of cells is clipped to the grid (cells outside the volume are empty space); its sum is exact
// in the integers, and fixed_to_float rounds it once.

uniform ivec3 u_cells;          // cells per axis (x, y, z)

uvec2 add64(uvec2 a, uvec2 b) { uint c; uint lo = uaddCarry(a.x, b.x, c); return uvec2(lo, a.y + b.y + c); }
uvec2 sub64(uvec2 a, uvec2 b) { uint br; uint lo = usubBorrow(a.x, b.x, br); return uvec2(lo, a.y - b.y - br); }
float fixed_to_float(uvec2 v) { return float(v.y) + float(v.x) * (1.0 / 4294967296.0); }

uvec2 sat_at(usampler3D sat, int x, int y, int z) { return texelFetch(sat, ivec3(x, y, z), 0).xy; }

uvec2 box_sum(usampler3D sat, ivec3 lo, ivec3 hi) {
    lo = clamp(lo, ivec3(0), u_cells);
    hi = clamp(hi, lo, u_cells);
    uvec2 s = sat_at(sat, hi.x, hi.y, hi.z);
    s = sub64(s, sat_at(sat, lo.x, hi.y, hi.z));
    s = sub64(s, sat_at(sat, hi.x, lo.y, hi.z));
    s = sub64(s, sat_at(sat, hi.x, hi.y, lo.z));
    s = add64(s, sat_at(sat, lo.x, lo.y, hi.z));
    s = add64(s, sat_at(sat, lo.x, hi.y, lo.z));
    s = add64(s, sat_at(sat, hi.x, lo.y, lo.z));
    return sub64(s, sat_at(sat, lo.x, lo.y, lo.z));
}
