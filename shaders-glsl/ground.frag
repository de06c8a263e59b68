#version 450
#extension GL_GOOGLE_include_directive : require
// Forward pass, shadow catcher: the real ground keeps its camera colour, darkened by the sphere
// shadow factor F (seed eq. 4, shadow_scene.glsl). Drawn after the object (depth-tested against
// it) and before the background, which then fills only what neither covered.
#include "frame.glsl"
#define SHADOW_SET 2
#define SHADOW_SPHERES_BINDING 0
#define SHADOW_CELLS_BINDING 1
#include "shadow_scene.glsl"

layout(set = 0, binding = 1) uniform samplerCube environment;
layout(set = 0, binding = 5) uniform sampler2D camera_frame;
#include "background.glsl"
layout(set = 0, binding = 2) uniform samplerCube irradiance_cube;
layout(location = 0) in vec3 in_position;
layout(location = 0) out vec4 out_color;

void main() {
    float l_hemi = shadow_luminance(textureLod(irradiance_cube, vec3(0.0, 1.0, 0.0), 0.0).rgb);
    // Interpolation leaves the plane's height a few ulps off: project back onto it.
    vec3 p = vec3(in_position.x, shadow_data.params.x, in_position.z);
    float f = ground_shadow(p, environment, l_hemi);
    vec3 dir = normalize(in_position - frame.camera_pos.xyz);
    out_color = finish(background_radiance(environment, camera_frame, dir) * f, 1.0);
}
