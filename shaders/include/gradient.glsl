// The volume gradient at a sample by central differences (thesis Eq. 2.30), on the fly or from the GradientField.
// @defines: GRADIENT_PRECOMPUTED
//
// Contract (render/renderers/common.py: gradient_source): on the fly, gradient_at(tc) is
// (s(tc + e_i) - s(tc - e_i)) / (2 spacing_i) of the texel values s, one voxel either side per
// axis; GRADIENT_PRECOMPUTED reads the GradientField node instead (voxel central differences,
// scaled into [-1, 1] by render/nodes.py: gradient_field_scale). Both point the same way;
// u_grad_mag (set with GRADIENT_OPACITY) turns either's length into data units per world length.
// Shared by shading.glsl and gradient_opacity.glsl: included once (guard).
#ifndef GRADIENT_GLSL
#define GRADIENT_GLSL

uniform vec3 u_texel;          // one voxel in texture coordinates, per axis
uniform vec3 u_inv_2spacing;   // 1 / (2 * spacing): central differences in physical units
#ifdef GRADIENT_PRECOMPUTED
uniform sampler3D u_grad;      // GradientField resource (data units per physical length, scaled)
#endif

vec3 gradient_at(vec3 tc) {
#ifdef GRADIENT_PRECOMPUTED
    return texture(u_grad, tc).xyz;
#else
    vec3 g;
    g.x = texture(u_volume, tc + vec3(u_texel.x, 0, 0)).r - texture(u_volume, tc - vec3(u_texel.x, 0, 0)).r;
    g.y = texture(u_volume, tc + vec3(0, u_texel.y, 0)).r - texture(u_volume, tc - vec3(0, u_texel.y, 0)).r;
    g.z = texture(u_volume, tc + vec3(0, 0, u_texel.z)).r - texture(u_volume, tc - vec3(0, 0, u_texel.z)).r;
    return g * u_inv_2spacing;
#endif
}
#endif
