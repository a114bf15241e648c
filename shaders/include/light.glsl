// Light-cache lookups of the extinction-based illumination (thesis Eq. 4.8; Algorithm 4 line 32: one lookup per sample and term): ambient occlusion / colour bleeding, each light's shadow, spot and area light factors.
// @defines: LIGHT_FACTOR LIGHT_AO_SLOT LIGHT_BLEEDING LIGHT_MEDIUM N_PACKS LIGHT_OUTPUT
//
// Contract (light/plan.py): the caches hold optical depths at the light-cache points (one per
// cell corner, so the box faces are cache points), sampled with linear filtering at
// cache_tc(p) = p * u_cache_scale + u_cache_offset; a term is exp(-depth). The terms come packed
// four to an RGBA texture (u_light0, u_light1, u_light2: light/nodes.py LightCache), read once
// per shaded sample by load_light_terms() (shading.glsl calls it): AO and three lights' shadows
// cost one lookup. g_terms[k] is term k: LIGHT_AO_SLOT names the AO's, u_light_slot[i] light i's
// shadow (-1: none). LIGHT_FACTOR (with N_LIGHTS, u_light_vec from shading.glsl): light i's
// radiance is scaled by its spot beam (smoothstep from cos(outer) to cos(inner)), its area
// emitter cosine |n_area . L| and its shadow. LIGHT_BLEEDING: the ambient term is scaled per
// channel by the bleeding factors of u_ao (its own RGBA cache: AO depth, then tau (1 - C) per
// channel). LIGHT_MEDIUM: where the field has no gradient the extinction model lights the
// medium isotropically (no normal: k = 1, no highlight), as thesis Figs. 4.8/4.9d light smoke
// and wax. LIGHT_OUTPUT 1: a sample's colour is light 0's shadow factor (term 0, or 1 without
// one); 2: the AO factor.

#ifndef LIGHT_GLSL
#define LIGHT_GLSL
#ifndef N_PACKS
#define N_PACKS 0
#endif

#if N_PACKS > 0 || defined(LIGHT_BLEEDING)
uniform vec3 u_cache_scale;
uniform vec3 u_cache_offset;
vec3 cache_tc(vec3 p) { return p * u_cache_scale + u_cache_offset; }
#endif
#ifdef LIGHT_BLEEDING
uniform sampler3D u_ao;         // r: AO depth (Eq. 4.4); gba: depth of tau (1 - C) per channel (Eq. 4.5)
#endif
#if N_PACKS > 0
uniform sampler3D u_light0;
float g_terms[4 * N_PACKS];     // this sample's terms (optical depths), set by load_light_terms
#endif
#if N_PACKS > 1
uniform sampler3D u_light1;
#endif
#if N_PACKS > 2
uniform sampler3D u_light2;
#endif

// One lookup per pack for the sample at p (one in all for AO and up to three shadows).
void load_light_terms(vec3 p) {
#if N_PACKS > 0
    vec3 tc = cache_tc(p);
    vec4 a = texture(u_light0, tc);
    g_terms[0] = a.x; g_terms[1] = a.y; g_terms[2] = a.z; g_terms[3] = a.w;
#endif
#if N_PACKS > 1
    vec4 b = texture(u_light1, tc);
    g_terms[4] = b.x; g_terms[5] = b.y; g_terms[6] = b.z; g_terms[7] = b.w;
#endif
#if N_PACKS > 2
    vec4 e = texture(u_light2, tc);
    g_terms[8] = e.x; g_terms[9] = e.y; g_terms[10] = e.z; g_terms[11] = e.w;
#endif
}

// Term `slot` as a factor (after load_light_terms); 1 for slot -1.
float shadow_factor(int slot) {
#if N_PACKS > 0
    return slot >= 0 ? exp(-g_terms[slot]) : 1.0;
#else
    return 1.0;
#endif
}

float ao_factor(vec3 p) {
#if defined(LIGHT_BLEEDING)
    return exp(-texture(u_ao, cache_tc(p)).r);
#elif defined(LIGHT_AO_SLOT)
    return shadow_factor(LIGHT_AO_SLOT);
#else
    return 1.0;
#endif
}

// The factor of the ambient term k_a: AO, or per channel the bleeding factors.
vec3 ambient_light(vec3 p) {
#if defined(LIGHT_BLEEDING)
    return exp(-texture(u_ao, cache_tc(p)).gba);
#else
    return vec3(ao_factor(p));
#endif
}

#ifdef LIGHT_FACTOR
uniform int u_light_slot[N_LIGHTS];     // term of light i's shadow, -1: none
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
    return f * shadow_factor(u_light_slot[i]);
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
    load_light_terms(p);
#if LIGHT_OUTPUT == 1
    return shadow_factor(N_PACKS > 0 ? 0 : -1);
#else
    return ao_factor(p);
#endif
}
#endif
#endif
