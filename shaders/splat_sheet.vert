// The proxy polygon of one sheet or layer for its compositing pass (thesis 2.5.4): the plane u_plane cut from the grown box, a fan of up to 6 corners.
#version 430 core
//
// Contract (render/renderers/splat_passes.py): the plane {p : dot(u_plane.xyz, p) = u_plane.w}
// (world, unit normal) intersected with [u_proxy_lo, u_proxy_hi] (the cropped volume box grown
// so every ray whose part of the sheet's slab lies in the box gets a fragment). As slicing.vert,
// with the plane given instead of a depth along the view.

uniform vec3 u_eye;
uniform vec3 u_fwd;
uniform vec3 u_right;
uniform vec3 u_upv;
uniform int u_ortho;
uniform vec3 u_proxy_lo;
uniform vec3 u_proxy_hi;
uniform vec4 u_plane;

const ivec2 EDGES[12] = ivec2[12](ivec2(0, 1), ivec2(2, 3), ivec2(4, 5), ivec2(6, 7),
                                  ivec2(0, 2), ivec2(1, 3), ivec2(4, 6), ivec2(5, 7),
                                  ivec2(0, 4), ivec2(1, 5), ivec2(2, 6), ivec2(3, 7));

vec3 corner(int i) {
    return mix(u_proxy_lo, u_proxy_hi, vec3(float(i & 1), float((i >> 1) & 1), float((i >> 2) & 1)));
}

void main() {
    vec3 pts[6];
    int n = 0;
    for (int e = 0; e < 12; ++e) {
        vec3 a = corner(EDGES[e].x), b = corner(EDGES[e].y);
        float da = dot(a, u_plane.xyz) - u_plane.w, db = dot(b, u_plane.xyz) - u_plane.w;
        if ((da <= 0.0) != (db <= 0.0) && n < 6) {
            pts[n] = mix(a, b, da / (da - db));
            n++;
        }
    }
    if (n < 3) { gl_Position = vec4(2.0, 2.0, 2.0, 1.0); return; }
    vec3 c = vec3(0.0);
    for (int i = 0; i < n; ++i) c += pts[i];
    c /= float(n);
    // Order the corners by angle about the centroid, in the plane's own frame (a sheet may be
    // oblique to the view, so the camera's right/up could be nearly parallel to it).
    vec3 ax = abs(u_plane.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
    vec3 rx = normalize(cross(u_plane.xyz, ax)), ry = cross(u_plane.xyz, rx);
    float ang[6];
    for (int i = 0; i < n; ++i) ang[i] = atan(dot(pts[i] - c, ry), dot(pts[i] - c, rx));
    for (int i = 0; i < n - 1; ++i) {
        for (int j = i + 1; j < n; ++j) {
            if (ang[j] < ang[i]) {
                float ta = ang[i]; ang[i] = ang[j]; ang[j] = ta;
                vec3 tp = pts[i]; pts[i] = pts[j]; pts[j] = tp;
            }
        }
    }
    int tri = gl_VertexID / 3, k = gl_VertexID % 3;
    int idx = min(k == 0 ? 0 : tri + k, n - 1);
    vec3 v = pts[idx] - u_eye;
    vec2 xy = vec2(dot(v, u_right) / dot(u_right, u_right), dot(v, u_upv) / dot(u_upv, u_upv));
    gl_Position = u_ortho == 1 ? vec4(xy, 0.0, 1.0) : vec4(xy, 0.0, dot(v, u_fwd));
}
