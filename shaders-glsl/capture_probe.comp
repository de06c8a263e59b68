#version 450
#extension GL_GOOGLE_include_directive : require
// Test harness: camera.glsl's projection (what capture_project.comp uses) at arbitrary world
// directions, against the float64 FrameCamera::project in tests/tests/capture.rs.
#define CAPTURE_PARAMS_BINDING 0
#include "camera.glsl"

layout(local_size_x = 64) in;
layout(std430, set = 0, binding = 1) readonly buffer Queries { vec4 queries[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Results { vec4 results[]; };
layout(push_constant) uniform Push { uint count; } pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.count) return;
    vec2 pixel;
    bool ok = camera_project(normalize(queries[i].xyz), pixel);
    results[i] = vec4(pixel, ok ? 1.0 : 0.0, 0.0);
}
