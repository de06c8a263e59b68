#version 450
#extension GL_GOOGLE_include_directive : require
// Forward pass, background: the environment as the camera sees it (stands in for the camera frame).
#include "frame.glsl"

layout(set = 0, binding = 1) uniform samplerCube environment;
layout(set = 0, binding = 5) uniform sampler2D camera_frame;
#include "background.glsl"
layout(location = 0) in vec2 in_ndc;
layout(location = 0) out vec4 out_color;

void main() {
    vec4 far = frame.inv_view_proj * vec4(in_ndc, 1.0, 1.0);
    vec3 dir = normalize(far.xyz / far.w - frame.camera_pos.xyz);
    out_color = finish(background_radiance(environment, camera_frame, dir), 1.0);
}
