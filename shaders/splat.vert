// Splat quads (thesis 2.5.4, 5.4): one 4-vertex strip per bucketed voxel in its sheet or layer plane, weighted by a Gaussian kernel slab (Eq. 5.1) or carrying an oriented cubic footprint (Eq. 5.2).
#version 430 core
// @defines: KERNEL_GAUSSIAN KERNEL_CUBIC SHADING GRADIENT_PRECOMPUTED
//
// Contract (render/renderers/splat_passes.py). Index space x: voxel (i, j, k) at x = (i, j, k),
// world p = (x - u_half_n) * u_spacing. The sheet is the plane n.x = u_sheet_c (n = u_sheet_n,
// in-plane unit axes u_sheet_u, u_sheet_v; all index space). Record r = u_instance_first +
// gl_InstanceID of u_splats (RGBA16UI, rows of textureSize.x) is the voxel (x, y, z).
//
// KERNEL_GAUSSIAN (sheet buffers, thesis 2.5.2): the voxel at signed distance t from the plane
// puts the slab [-t - u_slab, -t + u_slab] of its 1D Gaussian on the sheet (weight from the
// cumulative table u_slab_cdf over [-2, 2]) with the in-plane disk footprint of radius 2
// centred on its projection onto the plane. A voxel that misses the slab is a degenerate quad.
// KERNEL_CUBIC (layered, thesis 5.2): the plane is the voxel's own layer (t = 0); the ray
// direction through the voxel in index space gives the shears a = d.u / d.n, b = d.v / d.n,
// clamped to [-1, 1] and rounded to the table grid of u_shear_steps values; the quad spans the
// footprint's support, (1 + |a|) x (1 + |b|) about the voxel.
// The projection is the one primary_ray() of rays.glsl inverts, as in slicing.vert.

uniform usampler2D u_splats;
uniform int u_instance_first;     // set by the frame loop (plan.InstancedSplats)
uniform sampler3D u_volume;
uniform vec3 u_eye;
uniform vec3 u_fwd;
uniform vec3 u_right;
uniform vec3 u_upv;
uniform int u_ortho;
uniform vec3 u_spacing;
uniform vec3 u_half_n;
uniform vec3 u_sheet_n;
uniform vec3 u_sheet_u;
uniform vec3 u_sheet_v;
uniform float u_sheet_c;
#ifdef KERNEL_GAUSSIAN
uniform float u_slab;             // half thickness of the sheet's slab (index units along n)
uniform sampler2D u_slab_cdf;     // GaussianSlabTable, entries over t in [-2, 2]
#endif
#ifdef KERNEL_CUBIC
uniform int u_shear_steps;
#endif
#ifdef SHADING
#ifdef GRADIENT_PRECOMPUTED
uniform sampler3D u_grad;         // GradientField (central differences, Eq. 2.30)
#else
uniform vec3 u_inv_spacing;       // 1 / spacing: central differences in physical units
#endif
#endif

out vec2 v_st;                    // position in the footprint, [-1, 1]^2 over its support
flat out float v_value;           // the voxel's texel value
flat out float v_weight;          // Gaussian: the slab's share of the kernel
flat out int v_layer;             // cubic: the footprint image
flat out vec3 v_grad;

#ifdef KERNEL_GAUSSIAN
float slab_cdf(float t) {
    float n = float(textureSize(u_slab_cdf, 0).x);
    float e = (clamp(t, -2.0, 2.0) + 2.0) * 0.25 * (n - 1.0);
    return texture(u_slab_cdf, vec2((e + 0.5) / n, 0.5)).r;
}
#endif

vec4 project(vec3 p) {
    vec3 v = p - u_eye;
    vec2 xy = vec2(dot(v, u_right) / dot(u_right, u_right), dot(v, u_upv) / dot(u_upv, u_upv));
    return u_ortho == 1 ? vec4(xy, 0.0, 1.0) : vec4(xy, 0.0, dot(v, u_fwd));
}

void main() {
    int r = u_instance_first + gl_InstanceID;
    int row = textureSize(u_splats, 0).x;
    ivec3 vox = ivec3(texelFetch(u_splats, ivec2(r % row, r / row), 0).xyz);
    vec3 x = vec3(vox);
    vec2 corner = vec2(float(gl_VertexID & 1), float(gl_VertexID >> 1)) * 2.0 - 1.0;
    v_st = corner;
    v_value = texelFetch(u_volume, vox, 0).r;
    v_weight = 1.0;
    v_layer = 0;
    v_grad = vec3(0.0);
#ifdef SHADING
#ifdef GRADIENT_PRECOMPUTED
    v_grad = texelFetch(u_grad, vox, 0).xyz;
#else
    // as compute/fields.py gradient_field: central inside, one-sided on the borders
    ivec3 hi = textureSize(u_volume, 0) - 1;
    for (int a = 0; a < 3; ++a) {
        ivec3 e = ivec3(0);
        e[a] = 1;
        ivec3 i1 = min(vox + e, hi), i0 = max(vox - e, ivec3(0));
        float h = float(i1[a] - i0[a]);
        v_grad[a] = h > 0.0 ? (texelFetch(u_volume, i1, 0).r - texelFetch(u_volume, i0, 0).r)
                              * u_inv_spacing[a] / h : 0.0;
    }
#endif
#endif
    float t = dot(u_sheet_n, x) - u_sheet_c;
    vec3 foot = x - t * u_sheet_n;
#ifdef KERNEL_GAUSSIAN
    v_weight = slab_cdf(-t + u_slab) - slab_cdf(-t - u_slab);
    if (v_weight <= 0.0) { gl_Position = vec4(2.0, 2.0, 2.0, 1.0); return; }
    vec2 ext = vec2(2.0);
#else
    vec3 pw = (x - u_half_n) * u_spacing;
    vec3 d = (u_ortho == 1 ? u_fwd : pw - u_eye) / u_spacing;
    float dn = dot(d, u_sheet_n);
    vec2 shear = abs(dn) > 1e-12 ? clamp(vec2(dot(d, u_sheet_u), dot(d, u_sheet_v)) / dn, -1.0, 1.0) : vec2(0.0);
    float s1 = float(u_shear_steps - 1);
    ivec2 ij = ivec2(round((shear + 1.0) * 0.5 * s1));
    v_layer = ij.x * u_shear_steps + ij.y;
    vec2 ext = 1.0 + abs(vec2(ij) * 2.0 / s1 - 1.0);
#endif
    vec3 q = foot + corner.x * ext.x * u_sheet_u + corner.y * ext.y * u_sheet_v;
    gl_Position = project((q - u_half_n) * u_spacing);
}
