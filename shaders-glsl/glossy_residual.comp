#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, glossy: the environment less its dominant lights, at the lights' extraction
// level. A texel brighter than tau in a block that a light took is cut to tau, hue kept: exactly
// what dominant_lights.comp took out of that block into the light; every other texel stays as it
// is (the excess no light took stays in the residual there too). glossy_taps.comp filters this
// residual and adds each light's cap exactly.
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
    uint id = gl_GlobalInvocationID.x;
    uint size = pc.size;
    if (id >= 6u * size * size) return;
    uint face = id / (size * size), r = id - face * size * size;
    uvec2 t = uvec2(r % size, r / size);
    vec3 l = texelFetch(src, ivec3(t, face), 0).rgb;
    float tau = uintBitsToFloat(lights.count.y);
    uint n = size / pc.block;
    uint b = face * n * n + (t.y / pc.block) * n + t.x / pc.block;
    float y = shadow_luminance(l);
    if (blocks.block[b].peak.w > 0.0 && y > tau) l *= tau / y;
    imageStore(dst, ivec3(t, face), nearest_half(vec4(l, 1.0)));
}
