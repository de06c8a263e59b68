// Constants that GLSL and Rust share, defined once: renderer/build.rs turns each
// `#define NAME VALUE // doc` line into `renderer::shaders::config::NAME`.
#ifndef CONFIG_GLSL
#define CONFIG_GLSL
#define SH_GROUPS 48u // workgroups of the SH9 projection's first pass (sh_project.comp, mode 0)
#endif
