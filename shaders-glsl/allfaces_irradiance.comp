#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, diffuse, the seed's method (section 2, against McGuire et al. 2013): every face of
// the cube contributes to every normal. The source level's K x K texels per face are patches of
// constant radiance (their solid-angle-weighted means, see cube_downsample.comp), and each patch's
// contribution is its exact clipped form factor (lambert.glsl), so
//     E(n)/pi = sum_patches L_patch * F_patch(n)
// is continuous in n and EXACT for an environment constant on each patch (the six-colour cube at
// K = 1). K is the speed/accuracy knob. Writes either an irradiance cube (mode 0: one invocation per
// output texel) or, through probe directions, the per-pixel cost model (mode 1).
#include "cube.glsl"
#include "half.glsl"
#include "lambert.glsl"

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
layout(set = 0, binding = 0) uniform sampler2DArray src; // the K x K level, read with texelFetch
layout(set = 0, binding = 1, rgba16f) uniform writeonly image2DArray dst;
layout(std430, set = 0, binding = 2) readonly buffer Dirs { vec4 dirs[]; } probes;
layout(std430, set = 0, binding = 3) writeonly buffer Out { vec4 values[]; } results;
layout(push_constant) uniform Push { uint k; uint dst_size; uint mode; uint count; } pc;

vec3 patch_corner(uint face, uint i, uint j) {
    return normalize(cube_dir_unnormalised(face, vec2(i, j) / float(pc.k)));
}

vec3 allfaces(vec3 n) {
    vec3 sum = vec3(0.0);
    for (uint face = 0u; face < 6u; ++face) {
        for (uint j = 0u; j < pc.k; ++j) {
            for (uint i = 0u; i < pc.k; ++i) {
                float f = quad_form_factor(n, patch_corner(face, i, j), patch_corner(face, i + 1u, j),
                                           patch_corner(face, i + 1u, j + 1u), patch_corner(face, i, j + 1u));
                if (f > 0.0) sum += f * texelFetch(src, ivec3(i, j, face), 0).rgb;
            }
        }
    }
    return sum;
}

void main() {
    uvec3 id = gl_GlobalInvocationID;
    if (pc.mode == 0u) {
        if (id.x >= pc.dst_size || id.y >= pc.dst_size) return;
        vec3 e = allfaces(cube_texel_dir(id.z, id.xy, pc.dst_size));
        imageStore(dst, ivec3(id), nearest_half(vec4(e, 1.0)));
    } else {
        uint index = id.y * 8u * gl_NumWorkGroups.x + id.x;
        if (id.z != 0u || index >= pc.count) return;
        results.values[index] = vec4(allfaces(normalize(probes.dirs[index].xyz)), 0.0);
    }
}
