// What the scene cuts away (render.crop, render.clip_planes) casts no shadow: the part of a light
// path inside the kept region, for the shadow caches (light/geometry.py Cut, whose interval() is
// this function in float64). The planes keep n·p + d >= 0, as include/rays.glsl clips view rays.
// @defines: CUT N_CLIP_PLANES
#ifdef CUT
uniform vec3 u_cut_lo;
uniform vec3 u_cut_hi;
#if N_CLIP_PLANES > 0
uniform vec4 u_planes[N_CLIP_PLANES];
#endif
// The part [t0, t1] of the ray x + t l, 0 <= t <= D, inside the kept box and on the kept side of
// every clip plane: a convex region, so one interval (empty when t1 <= t0).
vec2 kept_interval(vec3 x, vec3 l, float D) {
    vec3 inv = 1.0 / mix(l, vec3(1e-30), lessThan(abs(l), vec3(1e-30)));
    vec3 a = (u_cut_lo - x) * inv, b = (u_cut_hi - x) * inv;
    vec3 tmin = min(a, b), tmax = max(a, b);
    vec2 t = vec2(max(0.0, max(tmin.x, max(tmin.y, tmin.z))), min(D, min(tmax.x, min(tmax.y, tmax.z))));
#if N_CLIP_PLANES > 0
    for (int i = 0; i < N_CLIP_PLANES; ++i) {
        float nd = dot(u_planes[i].xyz, l);
        float no = dot(u_planes[i].xyz, x) + u_planes[i].w;
        if (abs(nd) < 1e-30) { if (no < 0.0) t.y = -1.0; }
        else if (nd > 0.0) t.x = max(t.x, -no / nd);
        else t.y = min(t.y, -no / nd);
    }
#endif
    return t;
}
#endif
