// Constants that GLSL and Rust share, defined once: renderer/build.rs turns each
// `#define NAME VALUE // doc` line into `renderer::shaders::config::NAME`.
#ifndef CONFIG_GLSL
#define CONFIG_GLSL
#define SH_GROUPS 48u // workgroups of the SH9 projection's first pass (sh_project.comp, mode 0)
#define MAX_LIGHTS 8u // dominant lights one update extracts at most (lights.glsl)
#define MAX_LIGHT_PIECES 256u // the lights' blocks the glossy levels add one by one (lights.glsl; 8 lights of up to 32 blocks)
#define LIGHT_SH 18 // SH coefficients of the lights' residual (lights.glsl: bands 0-2 and 4), a vec4 each in LIGHTS_BLOCK
#define LIGHT_RESIDUAL_SIZE 16u // face size of the lights' residual (dominant_lights.comp's blocks)
#define LIGHT_SOURCE_SIZE 256u // the largest level the lights are extracted from
#define BRIGHT_CUT 8.0 // capture fill: a seen texel brighter than this x its hemisphere's geometric mean is a light, not spread (4/8/16 measured, docs/CAPTURE_FILL.md)
#define GROUND_ALBEDO 0.3 // capture fill: the ground of a hemisphere not yet seen (0.2/0.3/0.4 measured: 0.3 best on 6 maps)
#define CAPTURE_LEVEL_PIXELS 4.0 // capture: a texel samples the frame reduced 2x / 4x from 8 / 16 pixels across it (capture_project.comp)
#define CAPTURE_RESPONSE_TABLE 1024u // capture: entries of an EMoR response's inverse table, in sqrt of the encoded value (capture/response.rs)
#define GLOSSY_TAPS 32u // taps per texel of the fitted glossy filter (glossy_taps.comp)
#define GLOSSY_STEPS 10u // fitted glossy levels after the first, up to roughness 1 (glossy.glsl)
#define GLOSSY_FIRST_ROUGHNESS 0.2 // roughness of the first fitted glossy level after the mirror
#define GLOSSY_NARROW 6u // glossy indices 0..5 in two interleaved cubes of 3 MIP levels (64², 32², 16²), the rest 24² each
#define GLOSSY_NARROW_LEVELS 3u // MIP levels of the two narrow glossy cubes
#define GLOSSY_WIDE_SIZE 24u // face size of the wide glossy levels (indices GLOSSY_NARROW on)
#define GLOSSY_SUMS_SIZE 16u // face size of the glossy sums (glossy_sums.comp): the narrow tails, the wide levels' residual
#define GLOSSY_FIRST_SUM 6u // from this index (roughness 0.447) the glossy levels sum the 16² residual
#define GLOSSY_CAP_RHO 17u // a glossy level's cap table: cap radius 0..8 median angles in steps of half of one
#define GLOSSY_CAP_D 33u // and the cap's distance from n, 0..16 median angles
#define SPECULAR_CHAIN 0u // specular layout: one cube, level m holds roughness m / max_lod
#define SPECULAR_FITTED 1u // specular layout: the fitted levels (glossy.glsl)
#define EQUIRECT_RGBE 0u // equirect texels on the GPU: one RGBE word each, when that holds them exactly (.hdr maps)
#define EQUIRECT_RGB32F 1u // equirect texels on the GPU: three floats each
#endif
