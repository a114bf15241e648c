// Primary rays, ray/box slabs and clip planes, identical to render/camera.py and render/reference.py.

uniform vec3 u_eye;        // ray origin (world): the camera, or for orthographic views its projection
                           // onto the plane through the volume's centre (render/renderers/common.py: camera)
uniform float u_t_eye;     // ray parameter of the camera itself (0, or <= 0 for a moved orthographic origin)
uniform vec3 u_fwd;        // unit view direction
uniform vec3 u_right;      // right, scaled by tan(fov/2)*aspect (perspective) or half width (ortho)
uniform vec3 u_upv;        // up, scaled by tan(fov/2) or half height
uniform int u_ortho;
uniform ivec2 u_size;      // image size in pixels
uniform vec2 u_origin;     // lower-left pixel of the pass's viewport in its target (Pass.viewport); 0 otherwise

void primary_ray(out vec3 o, out vec3 d) {
    vec2 ndc = 2.0 * (gl_FragCoord.xy - u_origin) / vec2(u_size) - 1.0;
    vec3 off = ndc.x * u_right + ndc.y * u_upv;
    if (u_ortho == 1) { o = u_eye + off; d = u_fwd; }
    else { o = u_eye; d = normalize(u_fwd + off); }
}

vec3 safe_inverse(vec3 d) {
    // Axis-parallel rays: 1/0 would give inf*0 = NaN in the slab test.
    return 1.0 / mix(d, vec3(1e-30), lessThan(abs(d), vec3(1e-30)));
}

// Slab test: the ray's parameter interval inside [lo, hi].
vec2 box_interval(vec3 o, vec3 invd, vec3 lo, vec3 hi) {
    vec3 ta = (lo - o) * invd, tb = (hi - o) * invd;
    vec3 tn = min(ta, tb), tf = max(ta, tb);
    return vec2(max(max(tn.x, tn.y), tn.z), min(min(tf.x, tf.y), tf.z));
}

#if N_CLIP_PLANES > 0
uniform vec4 u_planes[N_CLIP_PLANES];   // keep n.p + d >= 0
vec2 clip_interval(vec3 o, vec3 d, vec2 t) {
    for (int i = 0; i < N_CLIP_PLANES; ++i) {
        float nd = dot(u_planes[i].xyz, d);
        float no = dot(u_planes[i].xyz, o) + u_planes[i].w;
        if (abs(nd) < 1e-30) { if (no < 0.0) t.y = -1e30; }
        else if (nd > 0.0) t.x = max(t.x, -no / nd);
        else t.y = min(t.y, -no / nd);
    }
    return t;
}
#endif

// PCG hash (Jarzynski & Olano 2020): a seeded, reproducible per-pixel ray start offset.
uint pcg_hash(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}
