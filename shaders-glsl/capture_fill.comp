#version 450
#extension GL_GOOGLE_include_directive : require
// Capture stage, step 4: one face of the environment cube's level 0 (push-pull fill). Seen texels
// take their accumulated radiance; unseen ones take the finest coverage level at their direction
// where at least 1/8 was seen, as rgb / alpha (the coverage cube's colour is premultiplied, see
// capture_cover.comp). A texel no level reaches takes the estimate of its hemisphere (above or
// below the horizon, world +Y up): the mean radiance seen there, or, when that hemisphere was
// not seen at all, the other's through a Lambertian ground of albedo GROUND_ALBEDO (the ground's
// radiance is albedo x sky irradiance / pi, so the sky's mean radiance is the ground's / albedo,
// and back). No direction is black once anything was seen; real texels replace the estimate as
// they arrive. Black only while nothing at all was seen. Sampling the coverage cube
// crosses face edges seamlessly, so a fill never stops at a face boundary.
#include "cube.glsl"
#include "half.glsl"
#include "config.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 0, rgba32f) uniform readonly image2DArray accum;
layout(set = 0, binding = 1) uniform samplerCube coverage;
layout(set = 0, binding = 2, rgba16f) uniform writeonly image2DArray dst; // this face only
layout(push_constant) uniform Push { uint face; uint size; uint levels; } pc;

// Seen radiance (premultiplied) and seen share of the upper and lower hemispheres, from the
// 2² level of each face: every texel of it lies on one side of the horizon (side faces: top row
// above, bottom row below). Cutting each texel's mean to 2x the median of its hemisphere first,
// against spreading a seen sun, changed the courtyard scan's worst error from 137% to 124% and
// made the still pose worse (52% to 56%): not kept.
void hemispheres(out vec4 upper, out vec4 lower) {
    upper = vec4(0.0);
    lower = vec4(0.0);
    float level = float(pc.levels - 2u);
    for (uint f = 0u; f < 6u; ++f) {
        for (uint k = 0u; k < 4u; ++k) {
            vec3 d = cube_texel_dir(f, uvec2(k & 1u, k >> 1u), 2u);
            vec4 c = textureLod(coverage, d, level);
            if (d.y > 0.0) upper += c; else lower += c;
        }
    }
}

vec3 unseen_estimate(vec3 dir) {
    vec4 upper, lower;
    hemispheres(upper, lower);
    if (upper.a + lower.a <= 0.0) return vec3(0.0);
    vec3 up = upper.a > 0.0 ? upper.rgb / upper.a : lower.rgb / lower.a / GROUND_ALBEDO;
    // Below the horizon the unseen part is mostly the ground: once sky was seen, no brighter
    // than the Lambertian ground it lights (the seen lower band may be walls near the horizon).
    vec3 down = upper.a > 0.0 ? upper.rgb / upper.a * GROUND_ALBEDO : vec3(0.0);
    if (lower.a > 0.0) {
        vec3 seen = lower.rgb / lower.a;
        down = upper.a > 0.0 && dot(down, vec3(1.0)) < dot(seen, vec3(1.0)) ? down : seen;
    }
    // Over +-10 degrees of elevation, so the estimate has no edge at the horizon.
    return mix(down, up, smoothstep(-0.17, 0.17, dir.y));
}

void main() {
    uvec2 t = gl_GlobalInvocationID.xy;
    if (t.x >= pc.size || t.y >= pc.size) return;
    vec4 a = imageLoad(accum, ivec3(t, pc.face));
    vec3 value = a.rgb;
    if (a.w == 0.0) {
        vec3 dir = cube_texel_dir(pc.face, t, pc.size);
        value = vec3(0.0);
        bool filled = false;
        for (uint level = 1u; level < pc.levels && !filled; ++level) {
            vec4 c = textureLod(coverage, dir, float(level));
            if (c.a >= 0.125) {
                value = c.rgb / c.a;
                filled = true;
            }
        }
        if (!filled) value = unseen_estimate(dir);
    }
    imageStore(dst, ivec3(t, 0), nearest_half(vec4(value, 1.0)));
}
