// Slice renderer: the volume's value on a plane (nearest or trilinear), or a slab along its normal reduced by MIP/MinIP/average, mapped by window/level and a colormap, or classified by the TF (thesis Eq. 2.19's colour and opacity at one sample).
#version 430 core
// @defines: NEAREST CLASSIFY_TF SLAB COMPOSITING_MIP COMPOSITING_MINIP COMPOSITING_AVERAGE N_CLIP_PLANES
//
// Contract (render/renderers/slice.py): camera, box and clip planes as in raycast.frag, all in
// the volume frame; the plane is u_plane_point + span{normal}^perp, u_plane_normal a unit vector.
// Each pixel's primary ray meets the plane at p; outside the (cropped) box or a clip plane the
// pixel is background. The box reaches half a voxel beyond the outer voxel centres (edge voxels
// show whole), except at crop faces. SLAB: u_slab_samples samples at the midpoints of equal parts of
// p + [-u_slab_half, u_slab_half] * normal, those inside the box reduced by the compositing form.
// NEAREST snaps the texture coordinate to its texel's centre, so the linear filter returns
// that voxel exactly. The value (texel units) becomes display grey by include/window.glsl and
// colour by the colormap texture u_cmap (256 sRGB entries, entry i at position i/255), turned
// into linear light (display_linear), or with
// CLASSIFY_TF (r, g, b, 1 - exp(-tau D0)) from the scene's TF (include/lut.glsl). Opaque
// inside the box: premultiplied, composited over u_background.

#ifndef N_CLIP_PLANES
#define N_CLIP_PLANES 0
#endif

in vec2 v_ndc;
out vec4 frag;

uniform sampler3D u_volume;
uniform vec3 u_inv_extent;      // 1 / (dims * spacing)
uniform vec3 u_dims;            // voxels per axis (NEAREST)
uniform vec3 u_box_lo;          // volume box intersected with the crop box (volume frame)
uniform vec3 u_box_hi;
uniform vec3 u_plane_point;     // a point of the plane (volume frame)
uniform vec3 u_plane_normal;    // unit normal (volume frame)
uniform float u_box_eps;        // tolerance of the inside test (world units)
uniform float u_inv_ref_step;   // set by the TF classification (unused here: one sample, no segment)
uniform vec4 u_background;      // premultiplied
#ifdef SLAB
uniform float u_slab_half;      // half the slab's thickness
uniform int u_slab_samples;
#endif

#include "include/rays.glsl"
#include "include/window.glsl"
#ifdef CLASSIFY_TF
#include "include/lut.glsl"
#else
uniform sampler2D u_cmap;       // 256 x 1 RGBA
#endif

float sample_at(vec3 p) {
    vec3 tc = p * u_inv_extent + 0.5;
#ifdef NEAREST
    tc = (floor(tc * u_dims) + 0.5) / u_dims;
#endif
    return texture(u_volume, tc).r;
}

bool inside(vec3 p) {
    if (any(lessThan(p, u_box_lo - u_box_eps)) || any(greaterThan(p, u_box_hi + u_box_eps))) return false;
#if N_CLIP_PLANES > 0
    for (int i = 0; i < N_CLIP_PLANES; ++i) {
        if (dot(u_planes[i].xyz, p) + u_planes[i].w < 0.0) return false;
    }
#endif
    return true;
}

void main() {
    vec3 o, d;
    primary_ray(o, d);
    float dn = dot(d, u_plane_normal);
    if (abs(dn) < 1e-12) { frag = u_background; return; }
    float t = dot(u_plane_point - o, u_plane_normal) / dn;
    vec3 p = o + t * d;
    if (t < u_t_eye || !inside(p)) { frag = u_background; return; }
#ifdef SLAB
    float vmax = -1e30, vmin = 1e30, vsum = 0.0;
    int count = 0;
    for (int k = 0; k < u_slab_samples; ++k) {
        float off = u_slab_half * (2.0 * (float(k) + 0.5) / float(u_slab_samples) - 1.0);
        vec3 q = p + off * u_plane_normal;
        if (!inside(q)) continue;
        float s = sample_at(q);
        vmax = max(vmax, s); vmin = min(vmin, s); vsum += s; count++;
    }
#if defined(COMPOSITING_MIP)
    float s = vmax;
#elif defined(COMPOSITING_MINIP)
    float s = vmin;
#else
    float s = vsum / float(max(count, 1));
#endif
#else
    float s = sample_at(p);
#endif
#ifdef CLASSIFY_TF
    vec4 c = lut(s);
    float a = 1.0 - exp(-c.a);
    vec4 res = vec4(c.rgb * a, a);
#else
    float g = window_grey(s);
    vec4 res = vec4(display_linear(texture(u_cmap, vec2((g * 255.0 + 0.5) / 256.0, 0.5)).rgb), 1.0);
#endif
    frag = res + (1.0 - res.a) * u_background;
}
