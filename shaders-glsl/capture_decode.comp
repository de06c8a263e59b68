#version 450
#extension GL_GOOGLE_include_directive : require
// Capture stage, step 1: the camera frame's raw planes (uploaded as they came, no CPU conversion)
// -> exposure-normalised linear radiance, one texel per pixel (yuv.glsl). The projection step then
// samples this image; the forward pass can show it as the AR background.
#define CAPTURE_PARAMS_BINDING 0
#define CAPTURE_FRAME_BINDING 1
#include "camera.glsl"
#include "yuv.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 2, rgba32f) uniform writeonly image2D decoded;

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= capture.size.x || p.y >= capture.size.y) return;
    imageStore(decoded, ivec2(p), decode_pixel(p.x, p.y));
}
