// Ambient occlusion and colour bleeding (thesis Eqs. 4.4, 4.5, 4.8) as optical depths from cube shells of the extinction SAT (Fig. 4.4), one per light-cache point.
#version 430 core
// @defines: N_SHELLS BLEEDING
//
// Contract (light/ambient.py): point c (a cell corner, 0..cells per axis) gets
//   depth = sum_i (S_i - S_{i-1}) u_weight[i],   S_i = tau summed over the cells [c - u_half[i], c + u_half[i])
// (S_{-1} = 0), u_weight[i] = radial thickness of shell i / (D0 x cells in shell i): each shell adds
// its mean tau times its thickness, so a homogeneous medium gives exactly tau x radius and empty
// space exactly 0 (integer sums). Cells outside the volume count as empty (clipped sums over
// unclipped counts). BLEEDING adds, per channel, the depth of tau (1 - C): a medium of colour C
// absorbs 1 - C and scatters C back (light/ambient.py says why this and not tau C).
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;
#include "include/light_sat.glsl"
uniform usampler3D u_sat;
#ifdef BLEEDING
uniform usampler3D u_sat_r;
uniform usampler3D u_sat_g;
uniform usampler3D u_sat_b;
layout(rgba32f, binding = 0) uniform writeonly image3D u_out;
#else
layout(r32f, binding = 0) uniform writeonly image3D u_out;
#endif
uniform ivec3 u_half[N_SHELLS];     // shell half sizes in cells, per axis, increasing
uniform float u_weight[N_SHELLS];

void main() {
    ivec3 c = ivec3(gl_GlobalInvocationID);
    if (any(greaterThan(c, u_cells))) return;
    uvec2 prev = uvec2(0u);
    float depth = 0.0;
#ifdef BLEEDING
    uvec2 prev_r = uvec2(0u), prev_g = uvec2(0u), prev_b = uvec2(0u);
    vec3 absorbed = vec3(0.0);
#endif
    for (int i = 0; i < N_SHELLS; ++i) {
        ivec3 lo = c - u_half[i], hi = c + u_half[i];
        uvec2 s = box_sum(u_sat, lo, hi);
        uvec2 shell = sub64(s, prev);
        depth += fixed_to_float(shell) * u_weight[i];
        prev = s;
#ifdef BLEEDING
        uvec2 r = box_sum(u_sat_r, lo, hi), g = box_sum(u_sat_g, lo, hi), b = box_sum(u_sat_b, lo, hi);
        absorbed += vec3(fixed_to_float(sub64(shell, sub64(r, prev_r))),
                         fixed_to_float(sub64(shell, sub64(g, prev_g))),
                         fixed_to_float(sub64(shell, sub64(b, prev_b)))) * u_weight[i];
        prev_r = r; prev_g = g; prev_b = b;
#endif
    }
#ifdef BLEEDING
    imageStore(u_out, c, vec4(depth, absorbed));
#else
    imageStore(u_out, c, vec4(depth));
#endif
}
