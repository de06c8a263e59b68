// Convolve stage, glossy: where each roughness lives in the specular cube array and how a lookup
// blends two levels. renderer/src/convolve/glossy.rs holds the host twins (SpecularLookup,
// glossy_index, level_blend).
// - SPECULAR_CHAIN (the brute-force baseline): one cube, level m holds roughness m / max_lod, read
//   trilinearly.
// - SPECULAR_FITTED: index 0 is the mirror, index i >= 1 holds roughness
//   GLOSSY_FIRST_ROUGHNESS^(1 - (i - 1) / GLOSSY_STEPS): the GGX alpha grows by the same factor
//   (25^(1/10) = 1.38) from one index to the next. A blend between two GGX lobes stands in for the
//   lobe between them; with alpha 4x apart (the chain's 0.2 -> 0.4) that costs 14-57% RMS on the
//   real maps even with exact levels, 1.4x apart 1-2.8% (measured in float64, `arlight fit glossy`).
//   Indices below GLOSSY_NARROW sit in cube i % 2 of `specular` at MIP level i / 2, so each
//   level's texel stays ~0.3-0.5 alpha wide while the lobe doubles every two indices; the wide
//   lobes from GLOSSY_NARROW on each have a GLOSSY_WIDE_SIZE² cube of `specular_wide` (at 4²-8²,
//   a bright light's lobe near its horizon was 11% RMS off through the bilinear filter on night).
#ifndef GLOSSY_GLSL
#define GLOSSY_GLSL
#include "config.glsl"

// std140 twin: renderer::convolve::SpecularLookup.
struct SpecularLookup {
    uint mode;      // SPECULAR_CHAIN or SPECULAR_FITTED
    float max_lod;  // SPECULAR_CHAIN: the last level (roughness 1)
    float blend;    // SPECULAR_FITTED: the between-level weight is t^blend (fitted with the taps)
    float pad;
};

// Continuous index of `roughness` in the fitted layout: the mirror at 0, then one step per alpha
// factor of 25^(1/10).
float glossy_index(float roughness) {
    float r = clamp(roughness, 0.0, 1.0);
    if (r < GLOSSY_FIRST_ROUGHNESS) return r / GLOSSY_FIRST_ROUGHNESS;
    return 1.0 + float(GLOSSY_STEPS) * log(r / GLOSSY_FIRST_ROUGHNESS) / log(1.0 / GLOSSY_FIRST_ROUGHNESS);
}

vec3 glossy_level(samplerCubeArray specular, samplerCubeArray wide, vec3 dir, uint i) {
    if (i >= GLOSSY_NARROW) return textureLod(wide, vec4(dir, float(i - GLOSSY_NARROW)), 0.0).rgb;
    return textureLod(specular, vec4(dir, float(i & 1u)), float(i >> 1u)).rgb;
}

// The prefiltered radiance in direction `dir` at `roughness` (`wide`: unused by the chain).
vec3 ibl_prefiltered(samplerCubeArray specular, samplerCubeArray wide, vec3 dir, float roughness,
                     SpecularLookup lookup) {
    if (lookup.mode == SPECULAR_CHAIN) {
        return textureLod(specular, vec4(dir, 0.0), roughness * lookup.max_lod).rgb;
    }
    float x = glossy_index(roughness);
    uint i = min(uint(x), GLOSSY_STEPS);
    float t = pow(clamp(x - float(i), 0.0, 1.0), lookup.blend);
    return mix(glossy_level(specular, wide, dir, i), glossy_level(specular, wide, dir, i + 1u), t);
}

#endif
