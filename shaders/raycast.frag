// GPU ray casting (thesis 2.4) compositing by exponential extinction (Eq. 2.28), opacity-corrected or first-order alpha blending (Eqs. 2.25-2.26), MIP/MinIP/average.
#version 430 core
// @defines: COMPOSITING_EXTINCTION COMPOSITING_ALPHA_CORRECTED COMPOSITING_ALPHA_FIRST_ORDER COMPOSITING_MIP COMPOSITING_MINIP COMPOSITING_AVERAGE SHADING GRADIENT_PRECOMPUTED SKIP_EMPTY N_CLIP_PLANES FLOOR ADAPTIVE
//
// Contract (render/renderers/raycast.py sets these): the volume texture holds s in [0,1] (or raw floats);
// lut() (include/lut.glsl) gives (r, g, b, tau*D0), the extinction over one reference step D0
// derived from the TF opacity, tau = -ln(1 - alpha)/D0.
// World space is the volume's physical space centred on the volume; tc = p * u_inv_extent + 0.5.
// Samples sit at segment midpoints (second order in the step; jittered rays jitter around
// them), and positions are marched from the box entry point, so a far camera (u_eye far from
// the box) costs no float32 precision in the sample positions. PREINTEGRATED classifies each
// segment by its front and back values (render/preintegration.py); ADAPTIVE takes each
// segment's length from the brick it starts in (render/adaptive.py).

#ifndef N_CLIP_PLANES
#define N_CLIP_PLANES 0
#endif

in vec2 v_ndc;
out vec4 frag;

uniform sampler3D u_volume;
uniform vec3 u_inv_extent;      // 1 / (dims * spacing)
uniform vec3 u_box_lo;          // entry box (volume box intersected with the crop box), world
uniform vec3 u_box_hi;
uniform float u_step;           // sample distance, world units
uniform float u_inv_ref_step;   // 1 / D0 (D0 = one voxel of the smallest spacing)
uniform float u_ert;            // early ray termination: stop when transmittance < u_ert
uniform uint u_seed;
uniform float u_jitter;         // 1: jittered samples, 0: samples at segment midpoints
uniform vec4 u_background;      // premultiplied
uniform int u_max_steps;

#include "include/rays.glsl"
#include "include/lut.glsl"
#include "include/window.glsl"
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
#endif
#if defined(SKIP_EMPTY) || defined(ADAPTIVE)
uniform vec3 u_dims;            // voxels per axis
uniform vec3 u_spacing;
uniform float u_brick;          // voxels per brick edge
uniform ivec3 u_brick_dims;
#endif

#ifdef ADAPTIVE
uniform sampler3D u_brick_step; // BrickSteps: the step each brick allows, voxels of D0
uniform float u_adaptive_max;   // the largest factor over u_step
uniform float u_ref_step;       // D0, world units

// Length of the segment starting at s (from the box entry p0): u_step times the largest power
// of two the brick allows, ending at the brick's far face when coarser than u_step.
float segment_length(vec3 p0, vec3 d, vec3 invd, float s) {
    vec3 cell = u_brick * u_spacing;
    vec3 grid0 = -0.5 * (u_dims - 1.0) * u_spacing;
    ivec3 b = clamp(ivec3(floor((p0 + (s + 1e-3 * u_step) * d - grid0) / cell)), ivec3(0), u_brick_dims - 1);
    float m = exp2(floor(log2(clamp(texelFetch(u_brick_step, b, 0).r * u_ref_step / u_step, 1.0, u_adaptive_max))));
    if (m <= 1.0) return u_step;
    vec3 tf = (grid0 + (vec3(b) + vec3(greaterThan(d, vec3(0.0)))) * cell - p0) * invd;
    tf = mix(tf, vec3(1e30), lessThan(abs(d), vec3(1e-30)));
    return clamp(min(min(tf.x, tf.y), tf.z) - s, u_step, m * u_step);
}
#endif

#ifdef SKIP_EMPTY
// The part of [t.x, t.y] that crosses bricks the TF does not make transparent: a 3D DDA
// (Amanatides & Woo) over the EmptySpaceMap. Samples outside it have tau = 0 exactly, so
// trimming the march to it leaves the image unchanged. Trimming once per ray, instead of
// testing bricks inside the sample loop, keeps the loop branch-free: on SIMD hardware
// (llvmpipe's 8-wide lanes, GPU warps) a per-sample skip only pays when every lane skips.
vec2 occupied_interval(vec3 o, vec3 d, vec3 invd, vec2 t) {
    vec3 cell = u_brick * u_spacing;                    // brick edge, world units
    vec3 grid0 = -0.5 * (u_dims - 1.0) * u_spacing;     // world position of voxel index 0
    vec3 p = o + t.x * d;
    ivec3 b = clamp(ivec3(floor((p - grid0) / cell)), ivec3(0), u_brick_dims - 1);
    ivec3 stepb = ivec3(sign(d));
    vec3 tmax = (grid0 + (vec3(b) + vec3(greaterThan(d, vec3(0.0)))) * cell - o) * invd;
    tmax = mix(tmax, vec3(1e30), equal(stepb, ivec3(0)));
    vec3 tdelta = abs(cell * invd);
    float t_cur = t.x, first = 1e30, last = -1e30;
    int n = u_brick_dims.x + u_brick_dims.y + u_brick_dims.z + 3;
    for (int i = 0; i < n; ++i) {
        float t_exit = min(min(tmax.x, tmax.y), tmax.z);
        if (texelFetch(u_empty, b, 0).r < 0.5) {
            first = min(first, t_cur);
            last = max(last, min(t_exit, t.y));
        }
        if (t_exit >= t.y) break;
        if (tmax.x <= tmax.y && tmax.x <= tmax.z) { b.x += stepb.x; t_cur = tmax.x; tmax.x += tdelta.x; }
        else if (tmax.y <= tmax.z) { b.y += stepb.y; t_cur = tmax.y; tmax.y += tdelta.y; }
        else { b.z += stepb.z; t_cur = tmax.z; tmax.z += tdelta.z; }
        if (any(lessThan(b, ivec3(0))) || any(greaterThanEqual(b, u_brick_dims))) break;
    }
    return vec2(first, last);
}
#endif

void main() {
    vec3 o, d;
    primary_ray(o, d);
    vec3 invd = safe_inverse(d);
    vec2 t = box_interval(o, invd, u_box_lo, u_box_hi);
    t.x = max(t.x, u_t_eye);  // camera inside the volume: start at the eye
#if N_CLIP_PLANES > 0
    t = clip_interval(o, d, t);
#endif
    if (t.y <= t.x) { frag = u_background; return; }

    uvec2 px = uvec2(gl_FragCoord.xy - u_origin);   // pixel of this view (u_origin: rays.glsl)
    uint row = uint(u_size.y) - 1u - px.y;  // row 0 at the top, as in the reference
    float h = float(pcg_hash(px.x + row * uint(u_size.x) + pcg_hash(u_seed))) * (1.0 / 4294967296.0);
    float j = 0.5 + u_jitter * (h - 0.5);   // sample position inside its segment
    vec3 p0 = o + t.x * d;                  // box entry: samples are p0 + s d, s from 0 to L
    float L = t.y - t.x;

#if defined(FLOOR)
    // Cost floor: the same loop doing only the texture fetches.
    float acc = 0.0;
    for (int k = 0; k < u_max_steps; ++k) {
        float seg0 = float(k) * u_step;
        if (seg0 >= L) break;
        float ts = seg0 + j * (min(seg0 + u_step, L) - seg0);
        acc += texture(u_volume, (p0 + ts * d) * u_inv_extent + 0.5).r;
    }
    frag = vec4(acc * 1e-30);
#elif defined(COMPOSITING_MIP) || defined(COMPOSITING_MINIP) || defined(COMPOSITING_AVERAGE)
    float vmax = -1e30, vmin = 1e30, vsum = 0.0, lsum = 0.0;
    for (int k = 0; k < u_max_steps; ++k) {
        float seg0 = float(k) * u_step;
        if (seg0 >= L) break;
        float seg1 = min(seg0 + u_step, L);
        float ts = seg0 + j * (seg1 - seg0);
        float s = texture(u_volume, (p0 + ts * d) * u_inv_extent + 0.5).r;
        vmax = max(vmax, s); vmin = min(vmin, s);
        vsum += s * (seg1 - seg0); lsum += seg1 - seg0;
    }
#if defined(COMPOSITING_MIP)
    float v = vmax;
#elif defined(COMPOSITING_MINIP)
    float v = vmin;
#else
    float v = vsum / max(lsum, 1e-30);
#endif
#if defined(WINDOW) || defined(WINDOW_AUTO)
    float g = window_grey(v);   // render.window: the projection windowed to grey (render/window.py)
    vec4 res = vec4(display_linear(vec3(g)), 1.0);
#else
    vec4 c = lut(v);
    float a = 1.0 - exp(-c.a);  // back to the TF opacity of one reference step
    vec4 res = vec4(c.rgb * a, a);
#endif
    frag = res + (1.0 - res.a) * u_background;
#else
    vec3 color = vec3(0.0);
    float T = 1.0;        // transmittance to the eye
#ifdef COMPOSITING_EXTINCTION
    float depth = 0.0;    // optical depth: the order-independent sum of Eq. 2.28
#endif
    int k = 0;
    float s_last = L;
    float s_cur = 0.0;    // PREINTEGRATED / ADAPTIVE: start of the next segment
#ifdef SKIP_EMPTY
    vec2 occ = occupied_interval(o, d, invd, t);
    if (occ.x > occ.y) { frag = u_background; return; }   // only transparent bricks on this ray
    // Start one sample early and stop one segment late: occ comes from brick faces whose
    // t differs from the box's by rounding, and an extra sample in an empty brick adds 0.
    k = max(0, int(floor((occ.x - t.x) / u_step - j)) - 1);  // same sample grid as the full ray
    s_last = occ.y - t.x;
    s_cur = max(0.0, occ.x - t.x - u_step);
#endif
#ifdef PREINTEGRATED
    float s_front = texture(u_volume, (p0 + s_cur * d) * u_inv_extent + 0.5).r;
#endif
    for (int it = 0; it < u_max_steps; ++it) {
#if defined(PREINTEGRATED) || defined(ADAPTIVE)
        float seg0 = s_cur;
        if (seg0 >= L || T < u_ert || seg0 > s_last) break;
#ifdef ADAPTIVE
        float seg1 = min(seg0 + segment_length(p0, d, invd, seg0), L);
#else
        float seg1 = min(seg0 + u_step, L);
#endif
        s_cur = seg1;
#else
        float seg0 = float(k) * u_step;
        if (seg0 >= L || T < u_ert) break;
        if (seg0 > s_last) break;
        float seg1 = min(seg0 + u_step, L);
#endif
        float len = seg1 - seg0;
        vec3 p = p0 + (seg0 + j * len) * d;
        vec3 tc = p * u_inv_extent + 0.5;
#ifdef PREINTEGRATED
        // The segment's integral of the TF between its front and back values (value linear in between).
        float s_back = texture(u_volume, (p0 + seg1 * d) * u_inv_extent + 0.5).r;
        vec4 c = preint(s_front, s_back);
        s_front = s_back;
#else
        vec4 c = lut(texture(u_volume, tc).r);
#endif
        float tau_len = c.a * u_inv_ref_step * len;      // tau(t_i) * dt
        if (tau_len > 0.0) {
            vec3 rgb = c.rgb;
#ifdef GRADIENT_OPACITY
            // Eq. 2.28 with tau scaled by f(|grad v|): this segment's opacity is 1 - exp(-f tau dt).
            vec3 g;
            tau_len *= gradient_factor(tc, g);
#endif
#ifdef SHADING
#ifdef GRADIENT_OPACITY
            rgb = shade_gradient(rgb, p, g, d);   // the gradient just fetched: shading.glsl's shade() would fetch it again
#else
            rgb = shade(rgb, p, tc, d);
#endif
#endif
#ifdef LIGHT_OUTPUT
            rgb = vec3(light_output(p));
#endif
#if defined(COMPOSITING_EXTINCTION)
            // Segment of constant tau and C: emission (1 - e^{-tau dt}) C, seen through e^{-depth}.
            color += T * (1.0 - exp(-tau_len)) * rgb;
            depth += tau_len;
            T = exp(-depth);
#elif defined(COMPOSITING_ALPHA_CORRECTED)
            // Opacity corrected for the step, alpha = 1 - (1 - alpha_0)^(dt/D0) = 1 - e^{-tau dt}
            // (what VTK composites): the same integral as extinction, by the over operator.
            float a = 1.0 - exp(-tau_len);
            color += T * a * rgb;
            T *= 1.0 - a;
#else
            // First-order Taylor, alpha_i = tau_i dt (Eq. 2.25), front-to-back over operator.
            float a = min(tau_len, 1.0);
            color += T * a * rgb;
            T *= 1.0 - a;
#endif
        }
        k++;
    }
    frag = vec4(color, 1.0 - T) + T * u_background;
#endif
}
