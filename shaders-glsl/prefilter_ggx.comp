#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, glossy, for the low-roughness levels of the GGX-prefiltered specular cube (Karis
// 2013 split sum, n = v = r), where a brute-force sum would need a fine source level: GGX
// importance sampling, each sample read from the environment MIP level whose texel solid angle
// matches the sample's share of the lobe (Krivanek & Colbert 2008, "filtered importance sampling").
// Their +1 LOD bias blurs narrow lobes (measured against float64 on the courtyard map: 14-43%
// error at roughness 0.2 in dark regions next to the sky); with -1 it is 0.5-6%. Rougher levels come
// from convolve_cube.comp instead.
#include "half.glsl"
#include "cube.glsl"
#include "ggx.glsl"


layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
layout(set = 0, binding = 0) uniform samplerCube env;
layout(set = 0, binding = 1, rgba16f) uniform writeonly image2DArray dst;
layout(push_constant) uniform Push {
    uint dst_size; uint samples; float roughness; float env_size; float env_max_lod;
} pc;

void main() {
    uvec3 id = gl_GlobalInvocationID;
    if (id.x >= pc.dst_size || id.y >= pc.dst_size) return;
    vec3 n = cube_texel_dir(id.z, id.xy, pc.dst_size);
    if (pc.roughness <= 0.0) {
        // Mirror level: the environment itself, from the level matching this texel size.
        float lod = log2(pc.env_size / float(pc.dst_size));
        imageStore(dst, ivec3(id), nearest_half(vec4(textureLod(env, n, lod).rgb, 1.0)));
        return;
    }
    float alpha = pc.roughness * pc.roughness;
    mat3 frame = basis_around(n);
    float texel_solid_angle = 4.0 * 3.14159265358979323846 / (6.0 * pc.env_size * pc.env_size);
    vec3 sum = vec3(0.0);
    float wsum = 0.0;
    for (uint i = 0u; i < pc.samples; ++i) {
        vec3 h = frame * ggx_sample_h(hammersley(i, pc.samples), alpha);
        float n_dot_h = dot(n, h);
        vec3 l = 2.0 * n_dot_h * h - n; // reflect v = n about h
        float n_dot_l = dot(n, l);
        if (n_dot_l <= 0.0) continue;
        // pdf(l) = D (n.h) / (4 v.h), and v.h = n.h here, so pdf(l) = D / 4.
        float pdf = ggx_d(n_dot_h, alpha) * 0.25;
        float sample_solid_angle = 1.0 / (float(pc.samples) * pdf);
        float lod = clamp(0.5 * log2(sample_solid_angle / texel_solid_angle) - 1.0, 0.0, pc.env_max_lod);
        sum += textureLod(env, l, lod).rgb * n_dot_l;
        wsum += n_dot_l;
    }
    imageStore(dst, ivec3(id), nearest_half(vec4(sum / max(wsum, 1e-20), 1.0)));
}
