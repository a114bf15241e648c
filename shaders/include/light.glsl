// Light-cache lookups of the extinction-based illumination (thesis Eq. 4.8; Algorithm 4 line 32: one lookup per sample and term): ambient occlusion / colour bleeding, each light's shadow, spot and area light factors.
// @defines: LIGHT_FACTOR LIGHT_AO LIGHT_BLEEDING LIGHT_MEDIUM N_SHADOWS LIGHT_OUTPUT
//
// Contract (light/plan.py): the caches hold optical depths at the light-cache points (one per
// cell corner, so the box faces are cache points), sampled with linear filtering at
// cache_tc(p) = p * u_cache_scale + u_cache_offset; a term is exp(-depth). LIGHT_FACTOR (with
// N_LIGHTS, u_light_vec from shading.glsl): light i's radiance is scaled by its spot beam
// (smoothstep from cos(outer) to cos(inner)), its area emitter cosine |n_area . L| and its shadow
// (u_light_slot[i] >= 0: cache u_shadow<slot>). LIGHT_AO: the ambient term is scaled by the AO
// factor, or per channel by the bleeding factors with LIGHT_BLEEDING. LIGHT_MEDIUM: where the
// field has no gradient the extinction model lights the medium isotropically (no normal: k = 1,
// no highlight), as thesis Figs. 4.8/4.9d light smoke and wax. LIGHT_OUTPUT 1: a sample's colour
// is light 0's shadow factor (cache u_shadow0, or 1 without one); 2: the AO factor.

#ifndef LIGHT_GLSL
#define LIGHT_GLSL
#ifndef N_SHADOWS
#define N_SHADOWS 0
#endif

#if N_SHADOWS > 0 || defined(LIGHT_AO)
uniform vec3 u_cache_scale;
uniform vec3 u_cache_offset;
vec3 cache_tc(vec3 p) { return p * u_cache_scale + u_cache_offset; }
#endif
#ifdef LIGHT_AO
uniform sampler3D u_ao;         // r: AO depth (Eq. 4.4); gba: depth of tau (1 - C) per channel (Eq. 4.5)
#endif
#if N_SHADOWS > 0
uniform sampler3D u_shadow0;
#endif
#if N_SHADOWS > 1
uniform sampler3D u_shadow1;
#endif
#if N_SHADOWS > 2
uniform sampler3D u_shadow2;
#endif
#if N_SHADOWS > 3
uniform sampler3D u_shadow3;
#endif
#if N_SHADOWS > 4
uniform sampler3D u_shadow4;
#endif
#if N_SHADOWS > 5
uniform sampler3D u_shadow5;
#endif
#if N_SHADOWS > 6
uniform sampler3D u_shadow6;
#endif
#if N_SHADOWS > 7
uniform sampler3D u_shadow7;
#endif

float shadow_factor(int slot, vec3 p) {
#if N_SHADOWS > 0
    vec3 tc = cache_tc(p);
    float d = 0.0;
    switch (slot) {
    case 0: d = texture(u_shadow0, tc).r; break;
#if N_SHADOWS > 1
    case 1: d = texture(u_shadow1, tc).r; break;
#endif
#if N_SHADOWS > 2
    case 2: d = texture(u_shadow2, tc).r; break;
#endif
#if N_SHADOWS > 3
    case 3: d = texture(u_shadow3, tc).r; break;
#endif
#if N_SHADOWS > 4
    case 4: d = texture(u_shadow4, tc).r; break;
#endif
#if N_SHADOWS > 5
    case 5: d = texture(u_shadow5, tc).r; break;
#endif
#if N_SHADOWS > 6
    case 6: d = texture(u_shadow6, tc).r; break;
#endif
#if N_SHADOWS > 7
    case 7: d = texture(u_shadow7, tc).r; break;
#endif
    default: return 1.0;
    }
    return exp(-d);
#else
    return 1.0;
#endif
}

float ao_factor(vec3 p) {
#ifdef LIGHT_AO
    return exp(-texture(u_ao, cache_tc(p)).r);
#else
    return 1.0;
#endif
}

// The factor of the ambient term k_a: AO, or per channel the bleeding factors.
vec3 ambient_light(vec3 p) {
#if defined(LIGHT_AO) && defined(LIGHT_BLEEDING)
    return exp(-texture(u_ao, cache_tc(p)).gba);
#else
    return vec3(ao_factor(p));
#endif
}

#ifdef LIGHT_FACTOR
uniform int u_light_slot[N_LIGHTS];     // shadow cache of light i, -1: none
uniform vec4 u_light_beam[N_LIGHTS];    // spot: unit direction the light travels, w = cos(outer); else w = -2
uniform float u_light_inner[N_LIGHTS];  // spot: cos(inner) > cos(outer)
uniform vec4 u_light_area[N_LIGHTS];    // area: unit normal, w = 1; else w = 0

// L: unit vector from p towards light i.
float light_factor(int i, vec3 p, vec3 L) {
    float f = 1.0;
    vec4 beam = u_light_beam[i];
    if (beam.w > -1.5) f *= smoothstep(beam.w, u_light_inner[i], dot(-L, beam.xyz));
    vec4 area = u_light_area[i];
    if (area.w > 0.5) f *= abs(dot(area.xyz, L));
    int slot = u_light_slot[i];
    if (slot >= 0) f *= shadow_factor(slot, p);
    return f;
}
#endif

#ifdef LIGHT_MEDIUM
vec3 medium_light(vec3 color, vec3 p) {
    vec3 diff = vec3(0.0);
#if N_LIGHTS > 0
    for (int i = 0; i < N_LIGHTS; ++i) {
        vec4 lv = u_light_vec[i];
        vec3 L = lv.w > 0.5 ? normalize(lv.xyz - p) : lv.xyz;
        vec3 c = u_light_color[i];
#ifdef LIGHT_FACTOR
        c *= light_factor(i, p, L);
#endif
        diff += c;
    }
#endif
    return color * (u_material.x * ambient_light(p) + u_material.y * diff);
}
#endif

#ifdef LIGHT_OUTPUT
float light_output(vec3 p) {
#if LIGHT_OUTPUT == 1
    return shadow_factor(0, p);
#else
    return ao_factor(p);
#endif
}
#endif
#endif
