#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, diffuse by dominant lights, last step: the irradiance cube as the residual's
// irradiance, its smooth part (SH bands 0-2 and 4) evaluated here and the rest from convolve_cube.comp's coarse sum at
// LIGHT_RESIDUAL_SIZE² (read through the cube's seamless bilinear filter), plus every light's
// exact cap integral (lights.glsl). E(n)/pi, like every irradiance method; never negative.
#include "cube.glsl"
#include "half.glsl"
#include "lights.glsl"

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
layout(set = 0, binding = 0) uniform samplerCube residual_high_irradiance;
layout(std430, set = 0, binding = 1) readonly buffer Lights { LIGHTS_BLOCK } lights;
layout(set = 0, binding = 2, rgba16f) uniform writeonly image2DArray dst;
layout(push_constant) uniform Push { uint dst_size; } pc;

void main() {
    uvec3 id = gl_GlobalInvocationID;
    if (id.x >= pc.dst_size || id.y >= pc.dst_size) return;
    vec3 n = cube_texel_dir(id.z, id.xy, pc.dst_size);
    float y[LIGHT_SH];
    light_sh_basis(n, y);
    vec3 e = textureLod(residual_high_irradiance, n, 0.0).rgb;
    for (int k = 0; k < LIGHT_SH; ++k) e += lights.sh[k].rgb * y[k];
    e = max(e, vec3(0.0));
    uint count = min(lights.count.x, MAX_LIGHTS);
    for (uint k = 0u; k < count; ++k) e += light_irradiance(lights.light[k], n);
    imageStore(dst, ivec3(id), nearest_half(vec4(e, 1.0)));
}
