// View-aligned proxy polygons for 3D texture slicing (thesis 1.2): slice k of the stack cut from the proxy box, as a fan of up to 6 corners.
#version 430 core
//
// Contract (render/renderers/slicing.py): instance k is the plane of depth
// z_k = u_slice0 + k * u_slice_spacing along u_fwd, intersected with the box
// [u_proxy_lo, u_proxy_hi] (the cropped volume box grown by half a slice along any ray, so
// every ray segment a slice stands for gets its fragment). Vertex i of 12 is corner
// fan[i] of that convex polygon; missing corners repeat the last one (zero-area triangles).
// The projection is the one primary_ray() of rays.glsl inverts, so fragments land on the
// pixels whose rays cross the polygon.

uniform vec3 u_eye;
uniform vec3 u_fwd;
uniform vec3 u_right;      // scaled as in rays.glsl
uniform vec3 u_upv;
uniform int u_ortho;
uniform vec3 u_proxy_lo;
uniform vec3 u_proxy_hi;
uniform float u_slice0;
uniform float u_slice_spacing;

flat out int v_slice;

// The 12 box edges as pairs of corner indices (corner i takes hi on axis a where bit a of i is set).
const ivec2 EDGES[12] = ivec2[12](ivec2(0, 1), ivec2(2, 3), ivec2(4, 5), ivec2(6, 7),
                                  ivec2(0, 2), ivec2(1, 3), ivec2(4, 6), ivec2(5, 7),
                                  ivec2(0, 4), ivec2(1, 5), ivec2(2, 6), ivec2(3, 7));

vec3 corner(int i) {
    return mix(u_proxy_lo, u_proxy_hi, vec3(float(i & 1), float((i >> 1) & 1), float((i >> 2) & 1)));
}

void main() {
    v_slice = gl_InstanceID;
    float z = u_slice0 + float(gl_InstanceID) * u_slice_spacing;
    vec3 pts[6];
    int n = 0;
    for (int e = 0; e < 12; ++e) {
        vec3 a = corner(EDGES[e].x), b = corner(EDGES[e].y);
        float da = dot(a - u_eye, u_fwd) - z, db = dot(b - u_eye, u_fwd) - z;
        // "<= 0" on both ends splits the corners into two classes, as a plane shifted by an
        // epsilon would: a corner on the plane is counted once, never thrice.
        if ((da <= 0.0) != (db <= 0.0) && n < 6) {
            pts[n] = mix(a, b, da / (da - db));
            n++;
        }
    }
    if (n < 3) { gl_Position = vec4(2.0, 2.0, 0.0, 1.0); return; }  // the plane misses the box
    // A plane section of a box is convex: order its corners by angle about their centroid.
    vec3 c = vec3(0.0);
    for (int i = 0; i < n; ++i) c += pts[i];
    c /= float(n);
    vec3 rx = normalize(u_right), ry = normalize(u_upv);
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
    int idx = min(k == 0 ? 0 : tri + k, n - 1);   // fan (0,1,2) (0,2,3) (0,3,4) (0,4,5)
    vec3 v = pts[idx] - u_eye;
    vec2 xy = vec2(dot(v, u_right) / dot(u_right, u_right), dot(v, u_upv) / dot(u_upv, u_upv));
    gl_Position = u_ortho == 1 ? vec4(xy, 0.0, 1.0) : vec4(xy, 0.0, dot(v, u_fwd));
}
