#version 450
#extension GL_GOOGLE_include_directive : require
// Forward pass, background: one triangle covering the screen at the far plane, so depth testing
// (LESS_OR_EQUAL against the cleared 1.0) shades only pixels the object left uncovered.
layout(location = 0) out vec2 out_ndc;

void main() {
    vec2 p = vec2(float((gl_VertexIndex << 1) & 2), float(gl_VertexIndex & 2)) * 2.0 - 1.0;
    out_ndc = p;
    gl_Position = vec4(p, 1.0, 1.0);
}
