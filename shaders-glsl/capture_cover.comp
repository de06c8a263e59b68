#version 450
#extension GL_GOOGLE_include_directive : require
// Capture stage, step 3: one face of the coverage cube's level 0 from the accumulation cube,
// premultiplied: (L, 1) where a texel was seen, (0, 0) where not. Its MIP chain
// (cube_downsample.comp averages alpha too) is the pull pyramid of the push-pull fill: level k
// holds the fraction of its footprint seen (alpha) times the mean radiance seen there (rgb).
#include "half.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 0, rgba32f) uniform readonly image2DArray accum;
layout(set = 0, binding = 1, rgba16f) uniform writeonly image2DArray dst; // this face only
layout(push_constant) uniform Push { uint face; uint size; } pc;

void main() {
    uvec2 t = gl_GlobalInvocationID.xy;
    if (t.x >= pc.size || t.y >= pc.size) return;
    vec4 a = imageLoad(accum, ivec3(t, pc.face));
    imageStore(dst, ivec3(t, 0), a.w != 0.0 ? nearest_half(vec4(a.rgb, 1.0)) : vec4(0.0));
}
