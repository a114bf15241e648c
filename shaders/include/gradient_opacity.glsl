// Gradient opacity (vtkVolumeProperty::SetGradientOpacity): a factor f(|grad v|) in [0, 1] on the extinction coefficient tau of thesis Eq. 2.28.
// @defines: GRADIENT_OPACITY
//
// Contract (render/renderers/common.py: gradient_opacity; tf/model.py: GradientOpacity):
// GRADIENT_OPACITY is the array size (tf/model.py MAX_GRADIENT_POINTS); u_gop[0 .. u_gop_n-1]
// holds the TF's (|grad v|, factor) points sorted by |grad v|, piecewise linear, constant beyond
// the ends, right-continuous at a step (the same evaluation as GradientOpacity.factor). |grad v|
// is length(gradient_at(tc)) * u_grad_mag: data units per world length unit.
// Composition with Eq. 2.28: the factor scales tau, not the slab's alpha, so a segment of
// length dt has optical depth f tau dt and opacity 1 - exp(-f tau dt) -- step-size independent,
// as the extinction model requires (scaling alpha instead would change with the step).
#include "include/gradient.glsl"

uniform vec2 u_gop[GRADIENT_OPACITY];
uniform int u_gop_n;
uniform float u_grad_mag;      // length(gradient_at) -> data units per world length

float gradient_opacity(float g) {
    for (int i = 0; i < u_gop_n; ++i) {
        if (g < u_gop[i].x) {
            if (i == 0) return u_gop[0].y;
            vec2 a = u_gop[i - 1], b = u_gop[i];
            return mix(a.y, b.y, (g - a.x) / (b.x - a.x));
        }
    }
    return u_gop[u_gop_n - 1].y;
}

// The factor at texture coordinate tc and the gradient it used (shading reuses it).
float gradient_factor(vec3 tc, out vec3 g) {
    g = gradient_at(tc);
    return gradient_opacity(length(g) * u_grad_mag);
}
