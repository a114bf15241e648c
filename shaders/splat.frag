// One splat's footprint added to a sheet or layer (thesis 2.5.3, post-classification): (w s, w) and w times the voxel gradient, summed by the blend stage; w from the Gaussian slab (Eq. 5.1) or the oriented cubic footprint (Eq. 5.2).
#version 430 core
// @defines: KERNEL_GAUSSIAN KERNEL_CUBIC SHADING CULL
//
// Contract (render/renderers/splat_passes.py): blended "add" into a SheetTarget whose
// attachment 0 is RG32F (sum w s, sum w) and, with SHADING, attachment 1 RGBA32F (sum w g).
// CULL: opacity culling of finished pixels (thesis 5.4): a pixel whose accumulated
// transmittance (u_accum, the image composited so far) is below u_ert takes no more splats.

in vec2 v_st;
flat in float v_value;
flat in float v_weight;
flat in int v_layer;
flat in vec3 v_grad;

#ifdef KERNEL_GAUSSIAN
uniform sampler2D u_footprint;          // GaussianFootprint over [-2, 2]^2
#else
uniform sampler2DArray u_footprints;    // CubicFootprints, image v_layer over its support
#endif
#ifdef CULL
uniform sampler2D u_accum;
uniform float u_ert;
#endif

layout(location = 0) out vec4 sums;
#ifdef SHADING
layout(location = 1) out vec4 gsums;
#endif

void main() {
#ifdef CULL
    if (1.0 - texelFetch(u_accum, ivec2(gl_FragCoord.xy), 0).a < u_ert) discard;
#endif
#ifdef KERNEL_GAUSSIAN
    if (dot(v_st, v_st) >= 1.0) discard;
    float w = v_weight * texture(u_footprint, 0.5 * v_st + 0.5).r;
#else
    float w = texture(u_footprints, vec3(0.5 * v_st + 0.5, float(v_layer))).r;
#endif
    if (w <= 0.0) discard;
    sums = vec4(w * v_value, w, 0.0, 0.0);
#ifdef SHADING
    gsums = vec4(w * v_grad, 0.0);
#endif
}
