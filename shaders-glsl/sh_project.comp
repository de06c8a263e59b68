#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, diffuse, SH9 (Ramamoorthi & Hanrahan 2001), three modes:
//  0: projection, L_lm = sum_t L_t Y_lm(w_t) Omega_t over every texel of a cube level, as a
//     parallel reduction: each workgroup sums its strided share in shared memory and writes one
//     partial per coefficient;
//  1: one workgroup adds the partials in a fixed order (deterministic) and applies the irradiance
//     convolution A_l / pi (A0 = pi, A1 = 2pi/3, A2 = pi/4, eq. 8) times an optional window w_l;
//  2: evaluates E(n)/pi = sum c_lm Y_lm(n) into the irradiance cube, clamped at 0: SH9 of a map
//     with a small bright source rings negative opposite it, and irradiance is never negative.
#include "config.glsl"
#include "cube.glsl"
#include "half.glsl"
#include "sh9.glsl"

layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform sampler2DArray src; // the level, read with texelFetch
layout(std430, set = 0, binding = 1) readonly buffer SolidAngles { float solid_angle[]; } table;
layout(std430, set = 0, binding = 2) buffer Partials { vec4 partial[]; } partials; // [group][9]
layout(std430, set = 0, binding = 3) buffer Coefficients { vec4 c[9]; } coeffs;
layout(set = 0, binding = 4, rgba16f) uniform writeonly image2DArray dst;
layout(push_constant) uniform Push {
    uint mode; uint size; uint dst_size; uint table_offset;
    vec4 window; // xyz: the window's factor for bands 0, 1, 2
} pc;

shared vec3 acc[64][9];

void main() {
    uint local = gl_LocalInvocationIndex;
    if (pc.mode == 0u) {
        vec3 sum[9];
        for (int k = 0; k < 9; ++k) sum[k] = vec3(0.0);
        uint per_face = pc.size * pc.size;
        uint total = 6u * per_face;
        uint stride = SH_GROUPS * 64u;
        for (uint t = gl_WorkGroupID.x * 64u + local; t < total; t += stride) {
            uint face = t / per_face;
            uint r = t - face * per_face;
            uvec2 texel = uvec2(r % pc.size, r / pc.size);
            float y[9];
            sh9_basis(cube_texel_dir(face, texel, pc.size), y);
            vec3 l = texelFetch(src, ivec3(texel, face), 0).rgb * table.solid_angle[pc.table_offset + r];
            for (int k = 0; k < 9; ++k) sum[k] += l * y[k];
        }
        for (int k = 0; k < 9; ++k) acc[local][k] = sum[k];
        barrier();
        for (uint s = 32u; s > 0u; s >>= 1u) {
            if (local < s) {
                for (int k = 0; k < 9; ++k) acc[local][k] += acc[local + s][k];
            }
            barrier();
        }
        if (local < 9u) partials.partial[gl_WorkGroupID.x * 9u + local] = vec4(acc[0][local], 0.0);
    } else if (pc.mode == 1u) {
        if (local >= 9u) return;
        vec3 s = vec3(0.0);
        for (uint g = 0u; g < SH_GROUPS; ++g) s += partials.partial[g * 9u + local].xyz;
        // A_l / pi: 1, 2/3, 1/4 for bands 0, 1, 2.
        uint band = local == 0u ? 0u : (local < 4u ? 1u : 2u);
        float a = band == 0u ? pc.window.x : (band == 1u ? (2.0 / 3.0) * pc.window.y : 0.25 * pc.window.z);
        coeffs.c[local] = vec4(s * a, 0.0);
    } else {
        uint index = gl_GlobalInvocationID.x;
        uint per_face = pc.dst_size * pc.dst_size;
        if (index >= 6u * per_face) return;
        uint face = index / per_face;
        uint r = index - face * per_face;
        uvec2 texel = uvec2(r % pc.dst_size, r / pc.dst_size);
        float y[9];
        sh9_basis(cube_texel_dir(face, texel, pc.dst_size), y);
        vec3 e = vec3(0.0);
        for (int k = 0; k < 9; ++k) e += coeffs.c[k].xyz * y[k];
        imageStore(dst, ivec3(texel, face), nearest_half(vec4(max(e, vec3(0.0)), 1.0)));
    }
}
