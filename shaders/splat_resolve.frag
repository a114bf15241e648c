// The splatted image over the background (the I0 term of thesis Eq. 2.24), from the accumulator into the frame.
#version 430 core
uniform sampler2D u_accum;        // premultiplied, composited front to back
uniform vec4 u_background;        // premultiplied
out vec4 frag;
void main() {
    vec4 c = texelFetch(u_accum, ivec2(gl_FragCoord.xy), 0);
    frag = c + (1.0 - c.a) * u_background;
}
