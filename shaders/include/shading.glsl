// Blinn–Phong shading with central-difference gradients (thesis Eq. 2.30), headlight by default.

uniform vec3 u_light_dir;      // unit vector towards the light (world)
uniform vec4 u_material;       // ambient, diffuse, specular, shininess
uniform vec3 u_texel;          // one voxel in texture coordinates, per axis
uniform vec3 u_inv_2spacing;   // 1 / (2 * spacing): central differences in physical units
#ifdef GRADIENT_PRECOMPUTED
uniform sampler3D u_grad;      // GradientField resource (data units per physical length)
#endif

vec3 gradient_at(vec3 tc) {
#ifdef GRADIENT_PRECOMPUTED
    return texture(u_grad, tc).xyz;
#else
    vec3 g;
    g.x = texture(u_volume, tc + vec3(u_texel.x, 0, 0)).r - texture(u_volume, tc - vec3(u_texel.x, 0, 0)).r;
    g.y = texture(u_volume, tc + vec3(0, u_texel.y, 0)).r - texture(u_volume, tc - vec3(0, u_texel.y, 0)).r;
    g.z = texture(u_volume, tc + vec3(0, 0, u_texel.z)).r - texture(u_volume, tc - vec3(0, 0, u_texel.z)).r;
    return g * u_inv_2spacing;
#endif
}

// Two-sided Blinn–Phong: volume gradients have no inside/outside convention.
vec3 shade(vec3 color, vec3 tc, vec3 view_dir) {
    vec3 g = gradient_at(tc);
    float len = length(g);
    if (len < 1e-8) return color;  // homogeneous region: no surface to light
    vec3 n = -g / len;
    vec3 h = normalize(u_light_dir - view_dir);
    float diff = abs(dot(n, u_light_dir));
    float spec = pow(abs(dot(n, h)), u_material.w);
    return color * (u_material.x + u_material.y * diff) + vec3(u_material.z * spec);
}
