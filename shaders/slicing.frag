// 3D texture slicing (thesis 1.2): one post-classified sample per view-aligned slice, blended front to back, extinction (Eq. 2.28) or corrected/first-order alpha (Eqs. 2.25-2.26).
#version 430 core
// @defines: COMPOSITING_EXTINCTION COMPOSITING_ALPHA_CORRECTED COMPOSITING_ALPHA_FIRST_ORDER SHADING GRADIENT_PRECOMPUTED SKIP_EMPTY N_CLIP_PLANES
//
// Contract (render/renderers/slicing.py): volume texture, LUT (r, g, b, tau*D0) and box as
// in raycast.frag. Slice k lies at depth z_k = u_slice0 + k * u_slice_spacing along u_fwd
// and stands for the depths [z_k - spacing/2, z_k + spacing/2]: on this pixel's ray the
// segment of those depths divided by dot(d, u_fwd) (perspective rays cross the slices
// obliquely, so off-axis segments are longer), clipped to the ray's interval in the
// cropped box and the clip planes. The blend stage composites "under" into the float
// target, so the fragment is premultiplied (a C, a) with a = 1 - exp(-tau len) (extinction:
// the product of the transmittances is exp of the summed depth, Eq. 2.28; opacity-corrected
// alpha, 1 - (1 - alpha_0)^(len/D0), is the same number) or a = min(tau len, 1) (first order,
// Eq. 2.25/2.26). The sample sits at the clipped segment's midpoint:
// on the slice for whole segments, inside the box for the partial ones at its faces.

#ifndef N_CLIP_PLANES
#define N_CLIP_PLANES 0
#endif

flat in int v_slice;
out vec4 frag;

uniform sampler3D u_volume;
uniform vec3 u_inv_extent;      // 1 / (dims * spacing)
uniform vec3 u_box_lo;          // volume box intersected with the crop box, world
uniform vec3 u_box_hi;
uniform float u_inv_ref_step;   // 1 / D0
uniform float u_slice0;         // depth of slice 0 along u_fwd
uniform float u_slice_spacing;  // world units

#include "include/rays.glsl"
#include "include/lut.glsl"
#ifdef SHADING
#include "include/shading.glsl"
#endif
#ifdef LIGHT_OUTPUT   // render.output shadow / ao: one lighting term instead of the colour
#include "include/light.glsl"
#endif
#ifdef GRADIENT_OPACITY   // the TF's second curve: tau scaled by f(|grad v|) (include/gradient_opacity.glsl)
#include "include/gradient_opacity.glsl"
#endif

#ifdef SKIP_EMPTY
uniform sampler3D u_empty;      // EmptySpaceMap: 1 where the TF is transparent over a brick's value range
uniform vec3 u_dims;
uniform vec3 u_spacing;
uniform float u_brick;
uniform ivec3 u_brick_dims;

// Exact: brick b holds voxels [bB, (b+1)B] inclusive, every voxel a trilinear sample in it reads.
bool in_empty_brick(vec3 p) {
    vec3 grid0 = -0.5 * (u_dims - 1.0) * u_spacing;     // world position of voxel index 0
    ivec3 b = clamp(ivec3(floor((p - grid0) / (u_brick * u_spacing))), ivec3(0), u_brick_dims - 1);
    return texelFetch(u_empty, b, 0).r > 0.5;
}
#endif

void main() {
    vec3 o, d;
    primary_ray(o, d);
    vec2 t = box_interval(o, safe_inverse(d), u_box_lo, u_box_hi);
    t.x = max(t.x, u_t_eye);  // camera inside the volume: start at the eye, as the ray caster does
#if N_CLIP_PLANES > 0
    t = clip_interval(o, d, t);
#endif
    float z = u_slice0 + float(v_slice) * u_slice_spacing;
    // Ray parameter of depth z: z / dot(d, fwd) from the eye (perspective); orthographic rays
    // start in the eye plane with d = fwd, so the same formula holds with dot = 1.
    float c = dot(d, u_fwd);
    float seg0 = max((z - 0.5 * u_slice_spacing) / c, t.x);
    float seg1 = min((z + 0.5 * u_slice_spacing) / c, t.y);
    float len = seg1 - seg0;
    if (len <= 0.0) discard;
    vec3 p = o + 0.5 * (seg0 + seg1) * d;
#ifdef SKIP_EMPTY
    if (in_empty_brick(p)) discard;
#endif
    vec3 tc = p * u_inv_extent + 0.5;
    vec4 s = lut(texture(u_volume, tc).r);
    float tau_len = s.a * u_inv_ref_step * len;
    if (tau_len <= 0.0) discard;
    vec3 rgb = s.rgb;
#ifdef GRADIENT_OPACITY
    vec3 g;
    tau_len *= gradient_factor(tc, g);   // tau scaled by f(|grad v|): opacity 1 - exp(-f tau len)
    if (tau_len <= 0.0) discard;
#endif
#ifdef SHADING
#ifdef GRADIENT_OPACITY
    rgb = shade_gradient(rgb, p, g, d);
#else
    rgb = shade(rgb, p, tc, d);
#endif
#endif
#ifdef LIGHT_OUTPUT
    rgb = vec3(light_output(p));
#endif
#if defined(COMPOSITING_EXTINCTION) || defined(COMPOSITING_ALPHA_CORRECTED)
    float a = 1.0 - exp(-tau_len);
#else
    float a = min(tau_len, 1.0);
#endif
    frag = vec4(rgb * a, a);
}
