// Packs up to four light-cache terms (optical depths per cache point) into one RGBA texture, so the renderers read AO and three lights' shadows with one lookup per sample (thesis 4.4; Algorithm 4, line 32).
#version 430 core
// @defines: N_TERMS
layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;
uniform ivec3 u_points;         // cache points per axis
uniform sampler3D u_term0;      // R32F term textures, read with texelFetch (same grid as the output)
uniform sampler3D u_term1;
uniform sampler3D u_term2;
uniform sampler3D u_term3;
layout(rgba32f, binding = 0) uniform writeonly image3D u_out;

void main() {
    ivec3 c = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(c, u_points))) return;
    vec4 v = vec4(0.0);
    v.x = texelFetch(u_term0, c, 0).r;
#if N_TERMS > 1
    v.y = texelFetch(u_term1, c, 0).r;
#endif
#if N_TERMS > 2
    v.z = texelFetch(u_term2, c, 0).r;
#endif
#if N_TERMS > 3
    v.w = texelFetch(u_term3, c, 0).r;
#endif
    imageStore(u_out, c, v);
}
