// Full-screen triangle: every fragment of the viewport becomes one primary ray (thesis 2.4).
#version 430 core
out vec2 v_ndc;
void main() {
    // Three vertices cover [-1,1]^2 without a vertex buffer.
    vec2 p = vec2((gl_VertexID << 1) & 2, gl_VertexID & 2) * 2.0 - 1.0;
    v_ndc = p;
    gl_Position = vec4(p, 0.0, 1.0);
}
