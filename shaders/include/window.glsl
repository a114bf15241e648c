// Window/level (render/window.py): a texel value s -> display grey y = clamp((s - s_c) k + 0.5, 0, 1), the linear VOI map of a data window (center c, width w), then display -> linear light.
// @defines: WINDOW WINDOW_AUTO
//
// Contract (render/renderers/slice.py, raycast.py): WINDOW_AUTO binds u_window, a 1x1 RG
// texture holding (s_c, k) that the ProjectionWindow node computed from the voxels; WINDOW
// sets the uniform u_window_k = (s_c, k) of an explicit window (or a slice's value range).
// y and colormap colours are display (sRGB-encoded) values, as a radiology VOI LUT's output is:
// display_linear() turns them into the linear light the frame holds, so the 8-bit sRGB
// encoding of the frame (render/encode.py) shows grey level round(255 y).

vec3 display_linear(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(c / 12.92, pow((c + 0.055) / 1.055, vec3(2.4)), greaterThan(c, vec3(0.04045)));
}

#if defined(WINDOW_AUTO)
uniform sampler2D u_window;
vec2 window_k() { return texelFetch(u_window, ivec2(0, 0), 0).rg; }
#elif defined(WINDOW)
uniform vec2 u_window_k;
vec2 window_k() { return u_window_k; }
#endif

#if defined(WINDOW_AUTO) || defined(WINDOW)
float window_grey(float s) {
    vec2 w = window_k();
    return clamp((s - w.x) * w.y + 0.5, 0.0, 1.0);
}
#endif
