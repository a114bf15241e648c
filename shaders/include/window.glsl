// Window/level (render/window.py): a texel value s -> grey y = clamp((s - s_c) k + 0.5, 0, 1), the linear VOI map of a data window (center c, width w).
// @defines: WINDOW WINDOW_AUTO
//
// Contract (render/renderers/slice.py, raycast.py): WINDOW_AUTO binds u_window, a 1x1 RG
// texture holding (s_c, k) that the ProjectionWindow node computed from the voxels; WINDOW
// sets the uniform u_window_k = (s_c, k) of an explicit window (or a slice's value range).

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
