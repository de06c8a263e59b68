#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, glossy: the environment less its dominant lights, at the lights' extraction
// level. A texel brighter than tau in a block that a light took is cut to tau, hue kept: exactly
// what dominant_lights.comp took out of that block into the light; every other texel stays as it
// is (the excess no light took stays in the residual there too). glossy_taps.comp filters this
// residual and adds each light's cap exactly.
// The level was copied from the source before (glossy.rs): only the cut texels are written, one
// workgroup per block and nothing for a block no light took. lavapipe, 256² faces: the whole
// level through a kernel took 4.7 ms, the copy and the cut about 1.
#include "config.glsl"
#include "half.glsl"
#include "shadow.glsl"
#include "lights.glsl"

layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform sampler2DArray src; // the extraction level, texelFetch
layout(std430, set = 0, binding = 1) readonly buffer Blocks { Block block[]; } blocks;
layout(std430, set = 0, binding = 2) readonly buffer Lights { LIGHTS_BLOCK } lights;
layout(set = 0, binding = 3, rgba16f) uniform writeonly image2DArray dst;
layout(push_constant) uniform Push { uint size; uint block; } pc;

void main() {
    // Workgroup b is block b (face-major, row-major, as dominant_lights.comp numbers them).
    uint b = gl_WorkGroupID.x;
    uint n = pc.size / pc.block;
    if (b >= 6u * n * n || blocks.block[b].peak.w <= 0.0) return;
    uint face = b / (n * n), r = b - face * n * n;
    uvec2 corner = pc.block * uvec2(r % n, r / n);
    float tau = uintBitsToFloat(lights.count.y);
    for (uint k = gl_LocalInvocationID.x; k < pc.block * pc.block; k += 64u) {
        uvec2 t = corner + uvec2(k % pc.block, k / pc.block);
        vec3 l = texelFetch(src, ivec3(t, face), 0).rgb;
        float y = shadow_luminance(l);
        if (y > tau) imageStore(dst, ivec3(t, face), vec4(nearest_half(l * (tau / y)), 1.0));
    }
}
