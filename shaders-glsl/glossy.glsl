// Convolve stage, glossy: where each roughness lives in the specular cube array and how a lookup
// blends the levels. renderer/src/convolve/glossy.rs holds the host twins (SpecularLookup,
// glossy_index, level_weights).
// - SPECULAR_CHAIN (the brute-force baseline): one cube, level m holds roughness m / max_lod, read
//   trilinearly.
// - SPECULAR_FITTED: index 0 is the mirror, index i >= 1 holds roughness
//   GLOSSY_FIRST_ROUGHNESS^(1 - (i - 1) / GLOSSY_STEPS): the GGX alpha grows by the same factor
//   (25^(1/10) = 1.38) from one index to the next. A blend between two GGX lobes stands in for the
//   lobe between them; with alpha 4x apart (the chain's 0.2 -> 0.4) that costs 14-57% RMS on the
//   real maps even with exact levels, 1.4x apart 1-2.8% (measured in float64, `arlight fit glossy`),
//   so from roughness 0.447 on the fit blends three (ibl_prefiltered, below).
//   Indices below GLOSSY_NARROW sit in cube i % 2 of `specular` at MIP level i / 2 (64², 32²,
//   16²), so each level's texel stays ~0.3-0.5 alpha wide while the lobe doubles every two
//   indices; the wide lobes from GLOSSY_NARROW on (roughness 0.447) each have a
//   GLOSSY_WIDE_SIZE² cube of `specular_wide`. What sets that size is the bilinear filter between
//   texels across a light's horizon: at 4²-8² a bright light's lobe was 11% RMS off on night; at
//   16², sunrise at roughness 1 was 2.07% off, at 24² 1.00% (`arlight eval ibl`). Indices 4 and 5
//   at 24² too blended worse at 0.38-0.45 (the fit's worst map 1.32-2.29% against 1.28-1.93%).
#ifndef GLOSSY_GLSL
#define GLOSSY_GLSL
#include "config.glsl"

// std140 twin: renderer::convolve::SpecularLookup.
struct SpecularLookup {
    uint mode;      // SPECULAR_CHAIN or SPECULAR_FITTED
    float max_lod;  // SPECULAR_CHAIN: the last level (roughness 1)
    float blend;    // SPECULAR_FITTED: the between-level weight is t^blend (fitted with the taps)
    uint quadratic; // SPECULAR_FITTED: bit i, the step from index i to i + 1 is quadratic (below)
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
    if (i > 0u && (lookup.quadratic & (1u << i)) != 0u) {
        // Through the three levels around the step, quadratic in the index: it meets the lobe
        // between them where two levels' blend cannot (float64, the lobes alone: 0.16-0.64% L1
        // off the GGX lobe between levels against 1.5-3.8% for t^1.35, test glossy_fit::
        // quadratic_blend_meets_the_lobe_between_levels). Its weights' magnitudes sum to up to
        // 1.25, so it passes on more of the levels' own errors: the fit takes it only on the
        // steps where the maps measure it better. Through the levels i - 1, i, i + 1 (the
        // first step through 1, 2, 3); i, i + 1, i + 2 measured no better on any step.
        uint m = clamp(i, 2u, GLOSSY_STEPS);
        float u = clamp(x - float(m), -1.0, 1.0);
        vec3 a = glossy_level(specular, wide, dir, m - 1u);
        vec3 b = glossy_level(specular, wide, dir, m);
        vec3 c = glossy_level(specular, wide, dir, m + 1u);
        return max(0.5 * u * (u - 1.0) * a + (1.0 - u * u) * b + 0.5 * u * (u + 1.0) * c, 0.0);
    }
    float t = pow(clamp(x - float(i), 0.0, 1.0), lookup.blend);
    return mix(glossy_level(specular, wide, dir, i), glossy_level(specular, wide, dir, i + 1u), t);
}

#endif
