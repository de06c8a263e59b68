// Image-based lighting of a metallic-roughness surface, shared by the forward pass and the
// probe_ibl.comp test harness.
// - Diffuse: the irradiance cube (E(n)/pi per texel, see irradiance.comp).
// - Specular: the split-sum approximation (Karis 2013): the GGX-prefiltered cube, times the
//   environment BRDF (A, B) from the DFG table, read at the view-dependent direction and roughness
//   and mixed with the irradiance by a weight, all three fitted offline against the full GGX lobe
//   (ibl_split_sum_radiance).
// - Energy lost by single-scattering GGX at high roughness is restored with the multiple-scattering
//   term of Fdez-Aguera 2019 ("A Multiple-Scattering Microfacet Model for Real-Time Image-Based
//   Lighting", JCGT 8(1)), so a white furnace returns its albedo for rough metals too.
#ifndef IBL_GLSL
#define IBL_GLSL
#include "glossy.glsl"

vec3 ibl_irradiance(samplerCube irradiance, vec3 n) { return textureLod(irradiance, n, 0.0).rgb; }

// Where to read the prefiltered cube for a view v: the mirror direction pulled towards the normal
// by `f`, where a GGX lobe's energy really lies at oblique views (off-specular peak; Lagarde & de
// Rousiers 2014, "Moving Frostbite to PBR", sec. 4.9.3; Filament uses f = alpha^2).
vec3 ibl_specular_dir(vec3 n, vec3 v, float f) {
    return normalize(mix(reflect(-v, n), n, f));
}

// (A, B) of the split sum and the lookup correction (f, s) at (n.v, roughness). The table's texel i
// holds n.v = (i + 0.5) / size (and likewise roughness along t), so the normalised coordinate is
// the value itself; clamp-to-edge handles the ends.
vec4 ibl_dfg(sampler2D dfg, float n_dot_v, float roughness) {
    return textureLod(dfg, vec2(n_dot_v, roughness), 0.0);
}

// The split sum's lookup of the prefiltered cube for view v (its radiance is this mixed with the
// irradiance, ibl_split_sum_radiance): the cube read in direction mix(r, n, f) at roughness
// min(1, roughness * s), with (f, s) = dfg.zw fitted in float64 against the full GGX lobe per
// (n.v, roughness) (renderer/src/convolve/split_sum.rs; `arlight fit split-sum`): the isotropic
// lobe of the prefilter placed and sized where the view's stretched, horizon-cut lobe gathers the
// light the irradiance does not stand for.
vec3 ibl_specular_lookup(samplerCubeArray specular, samplerCubeArray wide, vec4 dfg,
                         SpecularLookup lookup, vec3 n, vec3 v, float roughness) {
    return ibl_prefiltered(specular, wide, ibl_specular_dir(n, v, dfg.z), min(roughness * dfg.w, 1.0),
                           lookup);
}

// The radiance the split sum multiplies by F0 A + B: the lookup above mixed with the irradiance
// e = E(n)/pi by the weight w fitted beside (f, s) (split_sum.rs). E(n)/pi is the prefilter at
// roughness 1 around n (GGX's D is constant there): the share of a rough, oblique lobe that lies
// around n rather than along the mirror direction, lifted over the horizon. Against the full lobe
// at 30° / 70° views (test specular::split_sum_against_the_full_ggx_lobe, courtyard, roughness
// 0.4-0.8): 5.5% / 17.8% RMS, against 11.7% / 27.3% with the (f, s) lookup alone.
vec3 ibl_split_sum_radiance(samplerCubeArray specular, samplerCubeArray wide, vec4 dfg, float w, vec3 e,
                            SpecularLookup lookup, vec3 n, vec3 v, float roughness) {
    return mix(ibl_specular_lookup(specular, wide, dfg, lookup, n, v, roughness), e, w);
}

// The irradiance weight w of the split sum at (n.v, roughness), from its own table (same texel
// layout as the DFG table).
float ibl_split_weight(sampler2D split_weight, float n_dot_v, float roughness) {
    return textureLod(split_weight, vec2(n_dot_v, roughness), 0.0).r;
}

// `e`: the irradiance at n (E(n)/pi) the diffuse term uses, from whichever diffuse method the
// caller chose; `e_split`: the one the split sum mixes in (the irradiance cube's, as fitted).
vec3 ibl_shade(vec3 e, vec3 e_split, samplerCubeArray specular, samplerCubeArray wide, sampler2D dfg,
               sampler2D split_weight, SpecularLookup lookup, vec3 n, vec3 v, vec3 base_color, float metallic,
               float roughness, float occlusion) {
    float n_dot_v = clamp(dot(n, v), 1e-4, 1.0);
    vec3 f0 = mix(vec3(0.04), base_color, metallic);
    vec3 diffuse_color = base_color * (1.0 - metallic);
    vec4 t = ibl_dfg(dfg, n_dot_v, roughness);
    vec2 ab = t.xy;
    float w = ibl_split_weight(split_weight, n_dot_v, roughness);
    vec3 prefiltered = ibl_split_sum_radiance(specular, wide, t, w, e_split, lookup, n, v, roughness);
    // Fdez-Aguera 2019, eq. 15-19: roughness-dependent Fresnel, single and multiple scattering.
    vec3 fr = max(vec3(1.0 - roughness), f0) - f0;
    vec3 k_s = f0 + fr * pow(1.0 - n_dot_v, 5.0);
    vec3 fss_ess = k_s * ab.x + ab.y;
    float ess = ab.x + ab.y;
    float ems = 1.0 - ess;
    vec3 f_avg = f0 + (1.0 - f0) / 21.0;
    vec3 fms_ems = ems * fss_ess * f_avg / (1.0 - f_avg * ems);
    vec3 k_d = diffuse_color * (1.0 - fss_ess - fms_ems);
    return occlusion * (fss_ess * prefiltered + (fms_ems + k_d) * e);
}

#endif
