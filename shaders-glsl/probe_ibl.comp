#version 450
#extension GL_GOOGLE_include_directive : require
// Test harness: evaluates the forward pass's IBL lookups (ibl.glsl) at arbitrary directions, so the
// irradiance and prefiltered cubes are checked through the same code the pass runs, against float64.
#include "ibl.glsl"

layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform samplerCube irradiance_cube;
layout(set = 0, binding = 1) uniform samplerCubeArray specular_cube;
layout(set = 0, binding = 2) uniform sampler2D dfg_table;
struct Probe { vec4 n_roughness; vec4 v_metallic; vec4 base_color; };
struct Result { vec4 irradiance; vec4 prefiltered; vec4 dfg; vec4 shaded; vec4 mcguire_diffuse; vec4 mcguire_glossy; vec4 specular; };
layout(set = 0, binding = 3) uniform samplerCube environment;
layout(set = 0, binding = 4) uniform samplerCubeArray specular_wide;
layout(set = 0, binding = 5) uniform sampler2D split_weight_table;
layout(std430, set = 0, binding = 6) readonly buffer Probes { Probe probes[]; };
layout(std430, set = 0, binding = 7) writeonly buffer Results { Result results[]; };
layout(push_constant) uniform Push { SpecularLookup lookup; uint count; float env_size; float env_max_lod; } pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= pc.count) return;
    Probe p = probes[i];
    vec3 n = normalize(p.n_roughness.xyz);
    vec3 v = normalize(p.v_metallic.xyz);
    float rough = p.n_roughness.w;
    vec3 e = ibl_irradiance(irradiance_cube, n);
    results[i].irradiance = vec4(e, 0.0);
    results[i].prefiltered = vec4(ibl_prefiltered(specular_cube, specular_wide, n, rough, pc.lookup), 0.0);
    vec4 dfg = ibl_dfg(dfg_table, clamp(dot(n, v), 1e-4, 1.0), rough);
    results[i].dfg = dfg;
    // The radiance the split sum multiplies by F0 A + B (the lookup mixed with the irradiance), and
    // the weight it mixed with.
    float w = ibl_split_weight(split_weight_table, clamp(dot(n, v), 1e-4, 1.0), rough);
    results[i].specular = vec4(ibl_split_sum_radiance(specular_cube, specular_wide, dfg, w, e, pc.lookup, n, v, rough), w);
    // McGuire et al. 2013 on the environment's box MIP chain: diffuse from the lowest level in the
    // normal's direction; glossy from level log2(w sqrt 3) - log2(s + 1) / 2 for the Blinn-Phong
    // exponent s matching GGX alpha (s = 2 / alpha^2 - 2, Walter et al. 2007).
    results[i].mcguire_diffuse = vec4(textureLod(environment, n, pc.env_max_lod).rgb, 0.0);
    float alpha = max(rough * rough, 1e-3);
    float s = max(2.0 / (alpha * alpha) - 2.0, 0.0);
    float level = log2(pc.env_size * sqrt(3.0)) - 0.5 * log2(s + 1.0);
    results[i].mcguire_glossy = vec4(textureLod(environment, n, clamp(level, 0.0, pc.env_max_lod)).rgb, 0.0);
    results[i].shaded = vec4(ibl_shade(e, e, specular_cube, specular_wide, dfg_table, split_weight_table, pc.lookup, n,
                                       v, p.base_color.rgb, p.v_metallic.w, rough, 1.0), 0.0);
}
