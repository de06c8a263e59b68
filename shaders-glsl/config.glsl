// Constants that GLSL and Rust share, defined once: renderer/build.rs turns each
// `#define NAME VALUE // doc` line into `renderer::shaders::config::NAME`.
#ifndef CONFIG_GLSL
#define CONFIG_GLSL
#define SH_GROUPS 48u // workgroups of the SH9 projection's first pass (sh_project.comp, mode 0)
#define MAX_LIGHTS 8u // dominant lights one update extracts at most (lights.glsl)
#define LIGHT_RESIDUAL_SIZE 16u // face size of the lights' residual (dominant_lights.comp's blocks)
#define LIGHT_SOURCE_SIZE 256u // the largest level the lights are extracted from
#define GROUND_ALBEDO 0.3 // capture fill: the ground of a hemisphere not yet seen (0.2/0.3/0.4 measured: 0.3 best on 6 maps)
#endif
