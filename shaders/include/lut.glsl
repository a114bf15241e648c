// The TF table of render/transfer.py: texel value s -> (straight rgb, tau*D0), the classification of thesis Eq. 2.19's C and tau.
//
// Contract (render/renderers/common.py: classification): entry i of n holds the TF at data
// value lo + i (hi - lo)/(n - 1) as (r, g, b, alpha of one reference step D0); entries lie in
// rows of u_lut_size.x texels that overlap by one entry, so linear filtering inside a row is
// exact however long the table is.
// @defines: PREINTEGRATED

uniform sampler2D u_lut;
uniform float u_lut_lo;         // texel value of entry 0
uniform float u_lut_scale;      // entries per texel unit
uniform float u_lut_last;       // n - 1
uniform vec2 u_lut_size;        // (texels per row, rows)

vec4 lut(float s) {
    // (s - s_lo) * scale, not s * scale + offset: for a narrow domain far from zero the
    // product and the offset are large and cancel in float32.
    float u = clamp((s - u_lut_lo) * u_lut_scale, 0.0, u_lut_last);
    float w1 = u_lut_size.x - 1.0;
    float r = min(floor(u / w1), u_lut_size.y - 1.0);
    vec4 c = texture(u_lut, vec2((u - r * w1 + 0.5) / u_lut_size.x, (r + 0.5) / u_lut_size.y));
    return vec4(c.rgb, -log(1.0 - c.a));
}

#ifdef PREINTEGRATED
// Pre-integrated classification (render/preintegration.py): the n x n table over (front, back)
// values of a segment holds its tau-weighted mean colour and mean tau*D0.
uniform sampler2D u_preint;
uniform float u_pre_lo;         // texel value of entry 0
uniform float u_pre_scale;      // entries per texel unit
uniform float u_pre_n;          // entries per axis

vec4 preint(float s_front, float s_back) {
    vec2 u = clamp((vec2(s_front, s_back) - u_pre_lo) * u_pre_scale, 0.0, u_pre_n - 1.0);
    return texture(u_preint, (u + 0.5) / u_pre_n);
}
#endif
