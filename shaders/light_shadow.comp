// Soft shadows (thesis Eq. 4.7, Fig. 4.6): the optical depth towards a light through a cone of cuboids, each cuboid its mean tau (eight SAT lookups) times its length along the cone's axis.
#version 430 core
//
// Contract (light/shadows.py, whose cone_oracle is this loop in float64): point c (a cell corner)
// at world x looks towards the light along l (unit), up to D = the light's distance or the box
// exit, whichever is nearer. The path t in [0, D] is cut into pieces [t0, t1], the first u_dt0
// long, each next (1 + u_growth) times longer. Piece j is the cuboid spanning, on the primary axis
// a (the axis of l's largest component), the cells between x_a + t0 l_a and x_a + t1 l_a (rounded
// to cell faces; at least the cell holding the middle) and, on each secondary axis, the cone's
// cross-section at the middle, radius t_mid tan(cone) (at least one cell, and at least half the
// axis's drift over the piece), around the axis point. It adds mean(tau) (t1 - t0) / D0: the cone's
// cross-section is normalised away (thesis: w_L = 1/W_q), so a homogeneous medium gives
// exactly tau D for every cone that stays inside it. Cells outside the volume are empty.
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;
#include "include/light_sat.glsl"
uniform usampler3D u_sat;
layout(r32f, binding = 0) uniform writeonly image3D u_out;
uniform vec3 u_lo;              // the box's low corner, world (volume frame)
uniform vec3 u_cell;            // cell size, world
uniform vec4 u_light;           // xyz: unit vector towards a directional light (w = 0), or a position (w = 1)
uniform float u_tan_cone;       // tan(cone half aperture)
uniform float u_area_radius;    // an area light's circumradius (0: none): the cone widens to cover it
uniform float u_dt0;            // first piece, world
uniform float u_growth;
uniform float u_inv_d0;         // 1 / D0
uniform int u_max_cuboids;
#include "include/light_cut.glsl"

float exit_distance(vec3 x, vec3 l) {
    vec3 inv = 1.0 / mix(l, vec3(1e-30), lessThan(abs(l), vec3(1e-30)));
    vec3 t = max((u_lo - x) * inv, (u_lo + u_cell * vec3(u_cells) - x) * inv);
    return max(0.0, min(t.x, min(t.y, t.z)));
}

void main() {
    ivec3 c = ivec3(gl_GlobalInvocationID);
    if (any(greaterThan(c, u_cells))) return;
    vec3 x = u_lo + vec3(c) * u_cell;
    vec3 l;
    float D, tan_cone = u_tan_cone;
    if (u_light.w < 0.5) {
        l = u_light.xyz;
        D = exit_distance(x, l);
    } else {
        vec3 v = u_light.xyz - x;
        float dist = length(v);
        if (dist <= 1e-6 * length(u_cell)) { imageStore(u_out, c, vec4(0.0)); return; }  // at the light
        l = v / dist;
        D = min(dist, exit_distance(x, l));
        tan_cone = max(tan_cone, u_area_radius / dist);
    }
    vec3 al = abs(l);
    int a = al.x >= al.y && al.x >= al.z ? 0 : (al.y >= al.z ? 1 : 2);
    int b = a == 0 ? 1 : 0, e = a == 2 ? 1 : 2;
    vec3 uc = vec3(c), lc = l / u_cell;     // cell coordinates; path in cells per world unit
    float t0 = 0.0, dt = u_dt0, depth = 0.0;
#ifdef CUT
    // Only the axis's part in the kept region: a piece straddling a cut face would be snapped to
    // whole cells on either side of it (the box faces need no such care: the path ends there).
    vec2 kept = kept_interval(x, l, D);
    t0 = kept.x;
    D = max(kept.x, kept.y);
#endif
    for (int k = 0; k < u_max_cuboids && t0 < D; ++k) {
        float t1 = min(t0 + dt, D), tm = 0.5 * (t0 + t1);
        float s0 = uc[a] + t0 * lc[a], s1 = uc[a] + t1 * lc[a];
        ivec3 lo, hi;
        lo[a] = int(floor(min(s0, s1) + 0.5));
        hi[a] = int(floor(max(s0, s1) + 0.5));
        if (hi[a] <= lo[a]) { lo[a] = int(floor(0.5 * (s0 + s1))); hi[a] = lo[a] + 1; }
        for (int q = 0; q < 2; ++q) {
            int j = q == 0 ? b : e;
            float centre = uc[j] + tm * lc[j];
            float hw = max(max(tm * tan_cone / u_cell[j], 0.5 * abs((t1 - t0) * lc[j])), 1.0);
            lo[j] = int(floor(centre - hw + 0.5));
            hi[j] = int(floor(centre + hw + 0.5));
        }
        ivec3 n = hi - lo;
        float count = float(n.x) * float(n.y) * float(n.z);
        depth += fixed_to_float(box_sum(u_sat, lo, hi)) / count * (t1 - t0);
        t0 = t1;
        dt *= 1.0 + u_growth;
    }
    imageStore(u_out, c, vec4(depth * u_inv_d0));
}
