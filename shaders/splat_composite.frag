// Composites one sheet or layer front to back (thesis 2.5.3 post-classification, 5.2 kappa correction, 5.3 exponential extinction Eq. 5.4, or alpha Eq. 5.3): value = sum(w s) / sum(w), classified, shaded, blended under.
#version 430 core
// @defines: LAYERED SHADING COMPOSITING_EXTINCTION COMPOSITING_ALPHA COMPOSITING_ALPHA_CORRECTED COMPOSITING_ALPHA_FIRST_ORDER N_CLIP_PLANES
//
// Contract (render/renderers/splat_passes.py): the sheet stands for the slab
// |n.x - u_sheet_c| <= u_slab of index space (n = u_sheet_n); on this pixel's ray that is a
// segment, clipped to the ray's interval in the cropped box and the clip planes, and the
// sheet's normalised sum is the medium's value on it (the segment midpoint carries the
// shading). LAYERED: the layer's sums are kappa-combined with its neighbours' (u_kappa =
// kappa of L_{i-1}, L_i, L_{i+1}): the footprints of adjacent layers' voxels supply the parts
// of their kernels inside this layer (thesis 5.2). The fragment is premultiplied (a C, a)
// with a = 1 - exp(-tau len) (extinction; opacity-corrected alpha is the same number) or
// a = min(tau len, 1) (first-order alpha), blended "under" into the accumulator. Shading goes
// through shading.glsl's shade_gradient, so render.illumination's light cache (include/light.glsl)
// lights splats as it lights the ray caster's samples.

#ifndef N_CLIP_PLANES
#define N_CLIP_PLANES 0
#endif
// The gradient comes from the sheets, so shading.glsl's own gradient lookup stays unused.
#define GRADIENT_PRECOMPUTED

out vec4 frag;

uniform sampler2D u_sheet;        // (sum w s, sum w)
#ifdef SHADING
uniform sampler2D u_sheet_grad;   // sum w g
#endif
#ifdef LAYERED
uniform sampler2D u_prev;
uniform sampler2D u_next;
#ifdef SHADING
uniform sampler2D u_prev_grad;
uniform sampler2D u_next_grad;
#endif
uniform vec3 u_kappa;
#endif
uniform vec3 u_box_lo;
uniform vec3 u_box_hi;
uniform float u_inv_ref_step;
uniform vec3 u_inv_spacing;
uniform vec3 u_half_n;
uniform vec3 u_sheet_n;
uniform float u_sheet_c;
uniform float u_slab;

#include "include/rays.glsl"
#include "include/lut.glsl"
#ifdef SHADING
#include "include/shading.glsl"
#endif
#ifdef LIGHT_OUTPUT   // render.output shadow / ao: one lighting term instead of the colour
#include "include/light.glsl"
#endif

void main() {
    vec3 o, d;
    primary_ray(o, d);
    vec2 t = box_interval(o, safe_inverse(d), u_box_lo, u_box_hi);
    t.x = max(t.x, u_t_eye);
#if N_CLIP_PLANES > 0
    t = clip_interval(o, d, t);
#endif
    float s0 = dot(u_sheet_n, o * u_inv_spacing + u_half_n), s1 = dot(u_sheet_n, d * u_inv_spacing);
    if (abs(s1) < 1e-12) discard;
    float ta = (u_sheet_c - u_slab - s0) / s1, tb = (u_sheet_c + u_slab - s0) / s1;
    float seg0 = max(min(ta, tb), t.x), seg1 = min(max(ta, tb), t.y);
    float len = seg1 - seg0;
    if (len <= 0.0) discard;
    ivec2 px = ivec2(gl_FragCoord.xy);
    vec2 sums = texelFetch(u_sheet, px, 0).xy;
#ifdef LAYERED
    sums = u_kappa.y * sums + u_kappa.x * texelFetch(u_prev, px, 0).xy + u_kappa.z * texelFetch(u_next, px, 0).xy;
#endif
    if (sums.y <= 0.0) discard;   // no splat reached this pixel (transparent there, or culled)
    vec4 c = lut(sums.x / sums.y);
    float tau_len = c.a * u_inv_ref_step * len;
    if (tau_len <= 0.0) discard;
    vec3 rgb = c.rgb;
#ifdef SHADING
    vec3 g = texelFetch(u_sheet_grad, px, 0).xyz;
#ifdef LAYERED
    g = u_kappa.y * g + u_kappa.x * texelFetch(u_prev_grad, px, 0).xyz + u_kappa.z * texelFetch(u_next_grad, px, 0).xyz;
#endif
    rgb = shade_gradient(rgb, o + 0.5 * (seg0 + seg1) * d, g / sums.y, d);
#endif
#ifdef LIGHT_OUTPUT
    rgb = vec3(light_output(o + 0.5 * (seg0 + seg1) * d));
#endif
#if defined(COMPOSITING_ALPHA) || defined(COMPOSITING_ALPHA_FIRST_ORDER)
    float a = min(tau_len, 1.0);
#else
    float a = 1.0 - exp(-tau_len);
#endif
    frag = vec4(rgb * a, a);
}
