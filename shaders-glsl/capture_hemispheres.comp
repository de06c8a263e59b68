#version 450
#extension GL_GOOGLE_include_directive : require
// Capture stage, step 4a: the estimate capture_fill.comp gives a texel that no coverage level
// reaches, once per frame (it was summed again for every such texel: 24 fetches each, the
// capture pass 5.8x a copy kernel instead of 4.7x at 480p into 256² faces). Each hemisphere
// (above or below the horizon, world +Y up) takes the mean radiance seen there, or, when that
// hemisphere was not seen at all, the other's through a Lambertian ground of albedo GROUND_ALBEDO
// (the ground's radiance is albedo x sky irradiance / pi, so the sky's mean radiance is the
// ground's / albedo, and back). Both are 0 while nothing at all was seen.
#include "cube.glsl"
#include "config.glsl"

layout(local_size_x = 32) in;
layout(set = 0, binding = 0) uniform samplerCube coverage;
// What capture_fill.comp reads: the estimate above (up) and below (down) the horizon.
layout(std430, set = 0, binding = 1) writeonly buffer Estimate { vec4 up; vec4 down; } est;
// capture_fill.comp's push constants: only levels is read.
layout(push_constant) uniform Push { uint face; uint size; uint levels; uint x0; uint y0; uint x1; uint y1; } pc;

shared vec4 texels[24];
shared float above[24];

void main() {
    // Seen radiance (premultiplied) and seen share of the two hemispheres, from the 2² level of
    // each face: every texel of it lies on one side of the horizon (side faces: top row above,
    // bottom row below). Cutting each texel's mean to 2x the median of its hemisphere first,
    // against spreading a seen sun, changed the courtyard scan's worst error from 137% to 124%
    // and made the still pose worse (52% to 56%): not kept.
    uint i = gl_LocalInvocationIndex;
    if (i < 24u) {
        uint f = i / 4u, k = i % 4u;
        vec3 d = cube_texel_dir(f, uvec2(k & 1u, k >> 1u), 2u);
        texels[i] = textureLod(coverage, d, float(pc.levels - 2u));
        above[i] = d.y > 0.0 ? 1.0 : 0.0;
    }
    barrier();
    if (i != 0u) return;
    vec4 upper = vec4(0.0), lower = vec4(0.0);
    for (uint j = 0u; j < 24u; ++j) {
        if (above[j] > 0.0) upper += texels[j]; else lower += texels[j];
    }
    if (upper.a + lower.a <= 0.0) {
        est.up = vec4(0.0);
        est.down = vec4(0.0);
        return;
    }
    vec3 up = upper.a > 0.0 ? upper.rgb / upper.a : lower.rgb / lower.a / GROUND_ALBEDO;
    // Below the horizon the unseen part is mostly the ground: once sky was seen, no brighter
    // than the Lambertian ground it lights (the seen lower band may be walls near the horizon).
    vec3 down = upper.a > 0.0 ? upper.rgb / upper.a * GROUND_ALBEDO : vec3(0.0);
    if (lower.a > 0.0) {
        vec3 seen = lower.rgb / lower.a;
        down = upper.a > 0.0 && dot(down, vec3(1.0)) < dot(seen, vec3(1.0)) ? down : seen;
    }
    est.up = vec4(up, 1.0);
    est.down = vec4(down, 1.0);
}
