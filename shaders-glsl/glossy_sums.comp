#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, glossy: every fitted index's exact sum over the residual at
// LIGHT_RESIDUAL_SIZE², in one loop, stored at GLOSSY_WIDE_SIZE² (cube i - 1 of the array) for
// glossy_taps.comp to read:
// - the narrow indices 1 .. GLOSSY_FIRST_SUM - 1: their tail. A GGX lobe puts a fifth of its
//   weight beyond 4 alpha; there the lobe is smooth and so is what it gathers, so the lobe beyond
//   the level's radius R (smooth over +-edge) is summed here and the taps cover the core within R.
// - the wide indices from GLOSSY_FIRST_SUM on: the residual's lobe-weighted mean (exact for a
//   constant; no bright source is left in the residual to need a finer level).
// One loop for all of them: the source texel's fetch, its direction's dot, angle and half vector
// are shared and only D(h) differs per index. lavapipe, courtyard, 16² residual: the eleven sums
// took 190 ms as one dispatch per index; in one loop, 15-24 ms (and 40 ms as two loops, the tails'
// and the wide indices': the shared part is most of the cost), the same sums (a wide index's now
// rounded to fp16 here and again with its lights added, a half-ulp more).
#include "config.glsl"
#include "cube.glsl"
#include "ggx.glsl"
#include "half.glsl"

const uint LEVELS = GLOSSY_STEPS + 1u; // indices 1 ..= GLOSSY_STEPS + 1
const uint TAILS = GLOSSY_FIRST_SUM - 1u;

layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform sampler2DArray coarse;
layout(std430, set = 0, binding = 1) readonly buffer Table { vec4 texel[]; } table;
layout(std430, set = 0, binding = 2) readonly buffer Taps { vec4 taps[]; };
layout(set = 0, binding = 3, rgba16f) uniform writeonly image2DArray dst;
// first..end-1: this dispatch's slice of the texels of one GLOSSY_WIDE_SIZE² cube (0..6 n²: all).
layout(push_constant) uniform Push { uint coarse_size; uint table_offset; uint first; uint end; } pc;

void main() {
    const uint n = GLOSSY_WIDE_SIZE;
    uint id = pc.first + gl_GlobalInvocationID.x;
    if (id >= min(pc.end, 6u * n * n)) return;
    uint face = id / (n * n);
    uvec2 t = uvec2(id % n, (id / n) % n);
    vec3 dir = cube_texel_dir(face, t, n);
    // Per index (i - 1): alpha, and the tail's smooth edge (a narrow index's only).
    float alpha[LEVELS];
    vec2 edge[TAILS];
    vec3 sum[LEVELS];
    float wsum[LEVELS];
    for (uint i = 0u; i < LEVELS; ++i) {
        alpha[i] = taps[i * (GLOSSY_TAPS + 2u)].x;
        sum[i] = vec3(0.0);
        wsum[i] = 0.0;
    }
    for (uint i = 0u; i < TAILS; ++i) {
        vec4 tail = taps[i * (GLOSSY_TAPS + 2u) + 1u];
        edge[i] = vec2(tail.x - tail.y, tail.x + tail.y);
    }
    uint c = pc.coarse_size;
    for (uint k = 0u; k < 6u * c * c; ++k) {
        vec4 d = table.texel[pc.table_offset + k];
        float nl = dot(dir, d.xyz);
        if (nl <= 0.0) continue;
        float theta = acos(min(nl, 1.0));
        float nh = dot(dir, normalize(dir + d.xyz));
        vec3 l = texelFetch(coarse, ivec3(k % c, (k / c) % c, k / (c * c)), 0).rgb;
        for (uint i = 0u; i < LEVELS; ++i) {
            float w = ggx_d(nh, alpha[i]) * nl * d.w;
            if (i < TAILS) w *= smoothstep(edge[i].x, edge[i].y, theta);
            sum[i] += w * l;
            wsum[i] += w;
        }
    }
    for (uint i = 0u; i < LEVELS; ++i) {
        // A tail holds the share of the lobe the taps leave (1 - the header's core share).
        float share = i < TAILS ? 1.0 - taps[i * (GLOSSY_TAPS + 2u)].w : 1.0;
        vec3 v = share * sum[i] / max(wsum[i], 1e-30);
        imageStore(dst, ivec3(t, i * 6u + face), nearest_half(vec4(v, 1.0)));
    }
}
