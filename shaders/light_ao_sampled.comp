// Ambient occlusion by explicit neighbourhood sampling (thesis Eq. 4.4, the "sampled" column of Table 4.2): every cell within the radius, weighted by its solid angle, the baseline the SAT shells replace.
#version 430 core
//
// Contract (light/ambient.py): depth(c) = sum over cells k with |x_k - x_c| <= R of
// tau_k V_cell / (4 pi |x_k - x_c|^2 D0), x_c the cache point (a cell corner), x_k the cell centres
// (never closer than half a cell diagonal: no singularity); cells outside the volume are empty.
// The Riemann sum of the normalised Eq. 4.4 (mean optical depth over directions out to R).
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;
uniform sampler3D u_tau;        // tau per cell, R32F, read with texelFetch
uniform ivec3 u_cells;
uniform vec3 u_cell;            // cell size, world
uniform ivec3 u_reach;          // cells to look at per axis: ceil(R / cell)
uniform float u_radius;         // R, world
uniform float u_weight;         // V_cell / (4 pi D0)
layout(r32f, binding = 0) uniform writeonly image3D u_out;

void main() {
    ivec3 c = ivec3(gl_GlobalInvocationID);
    if (any(greaterThan(c, u_cells))) return;
    ivec3 lo = max(c - u_reach, ivec3(0)), hi = min(c + u_reach, u_cells);
    float depth = 0.0;
    for (int z = lo.z; z < hi.z; ++z)
        for (int y = lo.y; y < hi.y; ++y)
            for (int x = lo.x; x < hi.x; ++x) {
                vec3 d = (vec3(x, y, z) + 0.5 - vec3(c)) * u_cell;
                float r2 = dot(d, d);
                if (r2 <= u_radius * u_radius) depth += texelFetch(u_tau, ivec3(x, y, z), 0).r / r2;
            }
    imageStore(u_out, c, vec4(depth * u_weight));
}
