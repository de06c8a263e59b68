#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, glossy: every fitted index's exact sum over the residual at
// LIGHT_RESIDUAL_SIZE², in one loop, stored at GLOSSY_SUMS_SIZE² (cube i - 1 of the array) for
// glossy_taps.comp to read bilinearly:
// - the sharper lobes, indices 1 .. GLOSSY_FIRST_SUM - 1: their tail. A GGX lobe puts a fifth of its
//   weight beyond 4 alpha; there the lobe is smooth and so is what it gathers, so the lobe beyond
//   the level's radius R (smooth over +-edge) is summed here and the taps cover the core within R.
// - the widest lobes, from GLOSSY_FIRST_SUM on: the residual's lobe-weighted mean (exact for a
//   constant; no bright source is left in the residual to need a finer level).
// One loop for all of them: the source texel's fetch and its direction's dot are shared and only
// D(h) differs per index, D read from n.l alone (n.h² = (1 + n.l) / 2 for unit n and l: no half
// vector), the angle taken only in the tails' band, the face behind n skipped. lavapipe, 16²
// residual: the eleven sums took 190 ms as one dispatch per index; in one loop with a half vector
// and an angle per texel, 15-24 ms (40 ms as two loops, the tails' and the wide indices': the
// shared part is most of the cost); so, 9-10 ms in the same runs (the same sums to float
// rounding: eval ibl's errors the same to three digits). Tried and left out: the residual staged
// in shared memory (no change: the fetch is not what costs), each row's loop cut to the texels in
// front of n (5%, within the noise).
#include "config.glsl"
#include "cube.glsl"
#include "half.glsl"

const uint LEVELS = GLOSSY_STEPS + 1u; // indices 1 ..= GLOSSY_STEPS + 1
const uint TAILS = GLOSSY_FIRST_SUM - 1u;

layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform sampler2DArray coarse;
layout(std430, set = 0, binding = 1) readonly buffer Table { vec4 texel[]; } table;
layout(std430, set = 0, binding = 2) readonly buffer Taps { vec4 taps[]; };
layout(set = 0, binding = 3, rgba16f) uniform writeonly image2DArray dst;
// first..end-1: this dispatch's slice of the texels of one GLOSSY_SUMS_SIZE² cube (0..6 n²: all).
layout(push_constant) uniform Push { uint coarse_size; uint table_offset; uint first; uint end; } pc;

void main() {
    const uint n = GLOSSY_SUMS_SIZE;
    uint id = pc.first + gl_GlobalInvocationID.x;
    if (id >= min(pc.end, 6u * n * n)) return;
    uint face = id / (n * n);
    uvec2 t = uvec2(id % n, (id / n) % n);
    vec3 dir = cube_texel_dir(face, t, n);
    // Per index (i - 1): alpha² - 1, and the tail's smooth edge (below GLOSSY_FIRST_SUM only). Every
    // sum is a ratio (sum / wsum), so D(h)'s constant factor a² / pi cancels and is left out.
    float a2m1[LEVELS];
    vec2 edge[TAILS];
    vec3 sum[LEVELS];
    float wsum[LEVELS];
    for (uint i = 0u; i < LEVELS; ++i) {
        float alpha = taps[i * (GLOSSY_TAPS + 2u)].x;
        a2m1[i] = alpha * alpha - 1.0;
        sum[i] = vec3(0.0);
        wsum[i] = 0.0;
    }
    // The tails' band: at an angle below every edge's start each tail weighs 0, past every
    // edge's end 1; only inside it does a texel need its angle (a tenth of the hemisphere).
    float band_lo = 4.0, band_hi = 0.0;
    for (uint i = 0u; i < TAILS; ++i) {
        vec4 tail = taps[i * (GLOSSY_TAPS + 2u) + 1u];
        edge[i] = vec2(tail.x - tail.y, tail.x + tail.y);
        band_lo = min(band_lo, edge[i].x);
        band_hi = max(band_hi, edge[i].y);
    }
    float cos_lo = cos(max(band_lo, 0.0)), cos_hi = cos(min(band_hi, 3.14159265));
    uint c = pc.coarse_size;
    uint k = pc.table_offset;
    for (uint f = 0u; f < 6u; ++f) {
        // A face wholly behind dir adds nothing: n.l is linear over the face's square, so its
        // largest value is at a corner.
        float reach = -1.0;
        for (uint q = 0u; q < 4u; ++q) {
            reach = max(reach, dot(dir, cube_dir_unnormalised(f, vec2(q & 1u, q >> 1u))));
        }
        if (reach <= 0.0) {
            k += c * c;
            continue;
        }
        for (uint y = 0u; y < c; ++y) {
            for (uint x = 0u; x < c; ++x, ++k) {
                vec4 d = table.texel[k];
                float nl = dot(dir, d.xyz);
                if (nl <= 0.0) continue;
                // n.h² for h = normalize(n + l), both unit: (1 + n.l) / 2.
                float nh2 = 0.5 + 0.5 * nl;
                float wl = nl * d.w;
                vec3 l = texelFetch(coarse, ivec3(x, y, f), 0).rgb;
                float theta = nl < cos_lo && nl > cos_hi ? acos(min(nl, 1.0)) : 0.0;
                for (uint i = 0u; i < LEVELS; ++i) {
                    float g = nh2 * a2m1[i] + 1.0;
                    float w = wl / (g * g);
                    if (i < TAILS) {
                        w *= nl >= cos_lo ? 0.0
                           : nl <= cos_hi ? 1.0
                           : smoothstep(edge[i].x, edge[i].y, theta);
                    }
                    sum[i] += w * l;
                    wsum[i] += w;
                }
            }
        }
    }
    for (uint i = 0u; i < LEVELS; ++i) {
        // A tail holds the share of the lobe the taps leave (1 - the header's core share).
        float share = i < TAILS ? 1.0 - taps[i * (GLOSSY_TAPS + 2u)].w : 1.0;
        vec3 v = share * sum[i] / max(wsum[i], 1e-30);
        imageStore(dst, ivec3(t, i * 6u + face), nearest_half(vec4(v, 1.0)));
    }
}
