// Classic shadow rays (thesis 4.2.2; the single shadow ray of Table 4.3): the optical depth from each light-cache point to a light by midpoint samples of the classified volume.
#version 430 core
// @defines: N_TARGETS
//
// Contract (light/shadows.py): point c (a cell corner) at world x marches towards each target
// (a light's position, the four stratum centres of an area light, or a directional light's
// direction) up to the light or the box exit, in segments of at most u_ds with one sample at each
// segment's midpoint, classified like the ray caster's samples (include/lut.glsl). An area
// light's depth is -ln of the mean transmittance of its four rays. With CUT, each ray marches only
// its part inside the scene's crop box and on the kept side (n·p + d >= 0) of every clip plane:
// what is cut away casts no shadow.
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;
uniform sampler3D u_volume;
#include "include/lut.glsl"
uniform ivec3 u_cells;
uniform vec3 u_lo;
uniform vec3 u_cell;
uniform vec3 u_inv_extent;      // volume texture coordinate = p * u_inv_extent + 0.5
uniform float u_inv_ref_step;
uniform int u_directional;      // 1: u_targets[0] is the unit vector towards the light
uniform vec3 u_targets[N_TARGETS];
uniform float u_ds;             // longest segment, world
uniform int u_max_samples;
layout(r32f, binding = 0) uniform writeonly image3D u_out;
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
    float transmit = 0.0;
    for (int r = 0; r < N_TARGETS; ++r) {
        vec3 l;
        float D;
        if (u_directional == 1) { l = u_targets[r]; D = exit_distance(x, l); }
        else {
            vec3 v = u_targets[r] - x;
            float dist = length(v);
            l = dist > 0.0 ? v / dist : vec3(0.0, 0.0, 1.0);
            D = dist > 0.0 ? min(dist, exit_distance(x, l)) : 0.0;
        }
        float t0 = 0.0, t1 = D;
#ifdef CUT
        vec2 kept = kept_interval(x, l, D);
        t0 = kept.x;
        t1 = max(kept.x, kept.y);
#endif
        int n = min(int(ceil((t1 - t0) / u_ds)), u_max_samples);
        float len = n > 0 ? (t1 - t0) / float(n) : 0.0, depth = 0.0;
        for (int k = 0; k < n; ++k) {
            vec3 p = x + (t0 + (float(k) + 0.5) * len) * l;
            depth += lut(texture(u_volume, p * u_inv_extent + 0.5).r).a;
        }
#if N_TARGETS == 1
        transmit = depth * len * u_inv_ref_step;     // one ray: its depth itself (no exp/log round trip)
#else
        transmit += exp(-depth * len * u_inv_ref_step);
#endif
    }
#if N_TARGETS == 1
    imageStore(u_out, c, vec4(transmit));
#else
    imageStore(u_out, c, vec4(-log(max(transmit / float(N_TARGETS), 1e-30))));
#endif
}
