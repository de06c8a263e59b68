#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage: brute-force convolution of a cube map level with a lobe around each output
// texel's direction n, summed over EVERY texel t of a reduced source level, all six faces:
//   mode 0, diffuse irradiance:  E(n)/pi = (1/pi) sum_t L_t max(0, n.w_t) Omega_t
//   mode 1, GGX prefilter (Karis 2013, n = v = r):
//            P(n) = sum_t L_t D(n.h_t) max(0, n.w_t) Omega_t / sum_t D(n.h_t) max(0, n.w_t) Omega_t,
//            h_t = normalize(n + w_t)
// with the exact texel solid angles Omega_t computed on the CPU in float64 (convolve/reference.rs). Sources
// are solid-angle-weighted MIP levels, so sum_t L_t Omega_t equals that of the full map. Tiles of 64
// source texels are staged in shared memory: each is read once per workgroup, not once per output.
#include "cube.glsl"
#include "ggx.glsl"
#include "half.glsl"

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
layout(set = 0, binding = 0) uniform sampler2DArray src; // one level, read with texelFetch
layout(std430, set = 0, binding = 1) readonly buffer Table { vec4 dir_solid_angle[]; } table;
layout(set = 0, binding = 2, rgba16f) uniform writeonly image2DArray dst;
// face_base: the dispatch's first face (z is the face from it; the lights' residual sum is split
// over two frames by faces, every other caller dispatches all six).
layout(push_constant) uniform Push { uint src_size; uint dst_size; uint table_offset; uint mode; float alpha; uint face_base; } pc;

shared vec4 tile_dir[64];
shared vec3 tile_radiance[64];

void main() {
    uvec3 id = gl_GlobalInvocationID + uvec3(0u, 0u, pc.face_base);
    uint local = gl_LocalInvocationIndex;
    // Invocations past the face edge still help stage tiles (the barriers need every invocation).
    uvec2 texel = min(id.xy, uvec2(pc.dst_size - 1u));
    vec3 n = cube_texel_dir(id.z, texel, pc.dst_size);
    uint per_face = pc.src_size * pc.src_size;
    uint total = 6u * per_face;
    vec3 sum = vec3(0.0);
    float wsum = 0.0;
    for (uint base = 0u; base < total; base += 64u) {
        uint t = base + local;
        if (t < total) {
            uint face = t / per_face;
            uint r = t - face * per_face;
            tile_dir[local] = table.dir_solid_angle[pc.table_offset + t];
            tile_radiance[local] = texelFetch(src, ivec3(r % pc.src_size, r / pc.src_size, face), 0).rgb;
        } else {
            tile_dir[local] = vec4(0.0);
            tile_radiance[local] = vec3(0.0);
        }
        barrier();
        if (pc.mode == 0u) {
            for (uint k = 0u; k < 64u; ++k) {
                vec4 w = tile_dir[k];
                sum += tile_radiance[k] * (max(dot(n, w.xyz), 0.0) * w.w);
            }
        } else {
            for (uint k = 0u; k < 64u; ++k) {
                vec4 w = tile_dir[k];
                float n_dot_l = dot(n, w.xyz);
                if (n_dot_l > 0.0) {
                    // n.h = sqrt((1 + n.l) / 2) for h = normalize(n + l).
                    float weight = ggx_d(sqrt(0.5 + 0.5 * n_dot_l), pc.alpha) * n_dot_l * w.w;
                    sum += tile_radiance[k] * weight;
                    wsum += weight;
                }
            }
        }
        barrier();
    }
    vec3 result = pc.mode == 0u ? sum * (1.0 / 3.14159265358979323846) : sum / max(wsum, 1e-30);
    if (id.x < pc.dst_size && id.y < pc.dst_size) {
        imageStore(dst, ivec3(id), nearest_half(vec4(result, 1.0)));
    }
}
