// The body of capture_decode.comp and capture_decode_photometric.comp (the same with the
// CAPTURE_PHOTOMETRIC model of yuv.glsl).
// Capture stage, step 1: the camera frame's raw planes (uploaded as they came, no CPU conversion)
// -> exposure-normalised linear radiance, one texel per pixel (yuv.glsl). The forward pass can
// show it as the AR background. The same pass writes it reduced 2x (each texel the mean of the
// pixels of its 2x2 inside the frame) and 4x (the mean of the 2x texels of its 2x2 inside the
// frame: at an odd edge not quite the mean of its pixels), for the projection to sample where a
// cube texel covers many pixels (capture_project.comp), as far as a texel can (capture/camera.rs
// `reduction_levels`, pc.levels: 0 the frame alone, 1 with the 2x, 2 with both).
// One invocation decodes a 4x4 block, its four 2x2 quads each with the one chroma sample they
// share: the reductions need no workgroup barrier (a barrier per block made this pass 2x slower on
// lavapipe), and without them a block per invocation still beats a pixel. With the chroma read
// once per quad and the reductions only as far as used, at 640x480 NV21 into 256² faces the
// capture went from 1.53 to 1.36 x the copy kernel (`arlight bench capture`, five alternating
// runs, median), and the decode's census at 640x480 from 32.0 M to 23.2 M ALU operations and
// from 3 to 1.5 plane reads a pixel.
#define CAPTURE_PARAMS_BINDING 0
#define CAPTURE_FRAME_BINDING 1
#include "camera.glsl"
#include "yuv.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 2, rgba32f) uniform writeonly image2D decoded;
layout(set = 0, binding = 3, rgba32f) uniform writeonly image2D half_size;
layout(set = 0, binding = 4, rgba32f) uniform writeonly image2D quarter_size;

// Texels in decode_pixel's states (1 valid, 2 saturated, 0 unusable), summed: their rgb (an
// unusable one, black, makes the whole sum unusable), how many lie inside the frame, and the state
// of the sum (unusable if any is: the projection drops a sample that touches an unusable pixel;
// saturated if any is: a lower bound).
struct Sum { vec3 rgb; float inside; float state; };

void add(inout Sum s, vec4 texel) {
    s.inside += 1.0;
    s.rgb += texel.rgb;
    if (texel.w == 0.0) s.state = 0.0;
    else if (texel.w > 1.5 && s.state != 0.0) s.state = 2.0;
}

vec4 mean(Sum s) {
    return s.state == 0.0 ? vec4(0.0) : vec4(s.rgb / s.inside, s.state);
}

layout(push_constant) uniform Push { uint levels; } pc;

void main() {
    uvec2 block = gl_GlobalInvocationID.xy;
    uvec2 size = capture.size.xy;
    if (block.x * 4u >= size.x || block.y * 4u >= size.y) return;
    Sum quarter = Sum(vec3(0.0), 0.0, 1.0);
    for (uint h = 0u; h < 4u; ++h) {
        uvec2 hp = 2u * block + uvec2(h & 1u, h >> 1u);
        if (hp.x * 2u >= size.x || hp.y * 2u >= size.y) continue;
        vec2 chroma = quad_chroma(hp);
        Sum half_sum = Sum(vec3(0.0), 0.0, 1.0);
        for (uint k = 0u; k < 4u; ++k) {
            uvec2 p = 2u * hp + uvec2(k & 1u, k >> 1u);
            if (p.x >= size.x || p.y >= size.y) continue;
            vec4 value = decode_pixel(p, chroma);
            imageStore(decoded, ivec2(p), value);
            add(half_sum, value);
        }
        if (pc.levels == 0u) continue;
        vec4 m = mean(half_sum);
        imageStore(half_size, ivec2(hp), m);
        add(quarter, m);
    }
    if (pc.levels == 2u) imageStore(quarter_size, ivec2(block), mean(quarter));
}
