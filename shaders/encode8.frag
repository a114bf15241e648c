// Display encoding of a finished frame: linear premultiplied RGBA -> 8-bit sRGB (IEC 61966-2-1); JPEG composites over the background, PNG stores straight alpha (no thesis equation: after Eq. 2.24).
#version 430 core
// @defines: STRAIGHT_ALPHA
//
// Contract (render/readback.py): u_frame is the float target the compositing passes drew
// into (row 0 at the bottom, as GL stores it); this pass writes row y of the image (row 0 at
// the top) to GL row y of an RGBA8 target, so reading it back gives rows top to bottom and
// needs no flip. Values match render/encode.py's CPU path within one code value.

uniform sampler2D u_frame;
uniform int u_height;           // rows of u_frame
uniform vec3 u_bg;              // linear background JPEG frames are composited over
out vec4 frag;

float srgb(float x) {
    x = isnan(x) ? 0.0 : clamp(x, 0.0, 1.0);
    float s = x <= 0.0031308 ? 12.92 * x : 1.055 * pow(x, 1.0 / 2.4) - 0.055;
    // Round to the nearest code value here, so the unorm8 store cannot round differently.
    return floor(s * 255.0 + 0.5) / 255.0;
}

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 c = texelFetch(u_frame, ivec2(p.x, u_height - 1 - p.y), 0);
#ifdef STRAIGHT_ALPHA
    float a = isnan(c.a) ? 0.0 : clamp(c.a, 0.0, 1.0);
    vec3 rgb = a > 0.0 ? c.rgb / a : vec3(0.0);
    frag = vec4(srgb(rgb.r), srgb(rgb.g), srgb(rgb.b), floor(a * 255.0 + 0.5) / 255.0);
#else
    vec3 rgb = c.rgb + (1.0 - c.a) * u_bg;
    frag = vec4(srgb(rgb.r), srgb(rgb.g), srgb(rgb.b), 1.0);
#endif
}
