// Box sums of a list of cuboids from the fixed-point SAT (thesis 4.3.1): the GL lookup path of include/light_sat.glsl, checked against the float64 oracle (tests, bench).
#version 430 core
layout(local_size_x = 64) in;
#include "include/light_sat.glsl"
uniform usampler3D u_sat;
uniform int u_count;
layout(std430, binding = 0) readonly buffer Boxes { ivec4 boxes[]; };   // lo, hi pairs
layout(std430, binding = 1) writeonly buffer Sums { uvec2 sums[]; };    // exact 64-bit sums

void main() {
    int i = int(gl_GlobalInvocationID.x);
    if (i >= u_count) return;
    sums[i] = box_sum(u_sat, boxes[2 * i].xyz, boxes[2 * i + 1].xyz);
}
