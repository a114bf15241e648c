// Blinn–Phong summed over the scene's lights, with central-difference gradients (thesis Eq. 2.30).
// @defines: N_LIGHTS
//
// C·(k_a + k_d Σ_l I_l c_l |n·L_l|) + k_s Σ_l I_l c_l |n·H_l|^shininess, two-sided (volume
// gradients have no inside/outside convention). Lights arrive in world space
// (render/lighting.py): w = 0 gives the unit vector towards a directional light, w = 1 a
// point light's position, for which L = normalize(p_light - p) with no distance falloff.
// The light count is a compile-time define, so a scene pays only for the lights it has.

#ifndef N_LIGHTS
#define N_LIGHTS 0
#endif

uniform vec4 u_material;       // ambient, diffuse, specular, shininess
#include "include/gradient.glsl"
#if N_LIGHTS > 0
uniform vec4 u_light_vec[N_LIGHTS];    // world: towards the light (w = 0) or its position (w = 1)
uniform vec3 u_light_color[N_LIGHTS];  // colour x intensity
#endif
// light-cache terms, spot/area factors (render.illumination)
#include "include/light.glsl"

// color: classified colour at world point p with gradient g (any positive scale), seen along
// view_dir. Splatting passes the gradient it reconstructed (splat_composite.frag).
vec3 shade_gradient(vec3 color, vec3 p, vec3 g, vec3 view_dir) {
    load_light_terms(p);   // the light cache: one lookup for AO and up to three shadows (light.glsl)
    float len = length(g);
#ifdef LIGHT_MEDIUM
    if (len < 1e-8) return medium_light(color, p);  // extinction model: the medium scatters isotropically
#endif
    if (len < 1e-8) return color;  // homogeneous region: no surface to light
    vec3 n = -g / len;
    vec3 diff = vec3(0.0), spec = vec3(0.0);
#if N_LIGHTS > 0
    for (int i = 0; i < N_LIGHTS; ++i) {
        vec4 lv = u_light_vec[i];
        vec3 L = lv.w > 0.5 ? normalize(lv.xyz - p) : lv.xyz;
        vec3 h = L - view_dir;
        float hl = length(h);
        vec3 c = u_light_color[i];
#ifdef LIGHT_FACTOR
        c *= light_factor(i, p, L);   // spot beam, area cosine, shadow (include/light.glsl)
#endif
        diff += c * abs(dot(n, L));
        // A light straight behind the volume (L = view_dir) has no half vector: no highlight.
        if (hl > 1e-6) spec += c * pow(abs(dot(n, h)) / hl, u_material.w);
    }
#endif
    return color * (u_material.x * ambient_light(p) + u_material.y * diff) + u_material.z * spec;
}

// color: classified colour at world point p (texture coordinate tc), seen along view_dir.
vec3 shade(vec3 color, vec3 p, vec3 tc, vec3 view_dir) { return shade_gradient(color, p, gradient_at(tc), view_dir); }
