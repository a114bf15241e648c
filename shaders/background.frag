// The background behind everything composited so far: Porter-Duff "under" by the blend stage, the I0 term of thesis Eq. 2.24.
#version 430 core
uniform vec4 u_background;      // premultiplied
out vec4 frag;
void main() { frag = u_background; }
