// Per-frame data of the forward pass (set 0), shared by its vertex and fragment stages.
#ifndef FRAME_GLSL
#define FRAME_GLSL
#include "tonemap.glsl"

layout(std140, set = 0, binding = 0) uniform Frame {
    mat4 view_proj;
    mat4 inv_view_proj;
    vec4 camera_pos;   // xyz
    vec4 params;       // x exposure, y specular max lod, z 1 = tone map (sRGB target) / 0 = linear HDR target,
                       // w 1 = unlit (base colour only: the benchmarks' baseline)
    vec4 diffuse;      // x 0 = irradiance cube / 1 = McGuire et al. 2013 (environment's lowest level), y its LOD
    vec4 background;   // x 0 = the environment cube / 1 = the camera frame (binding 5)
} frame;

// Output of every fragment of the pass: exposure, then tone mapping when the target is 8-bit sRGB
// (the attachment's sRGB format does the encoding, the MSAA resolve then averages display values).
vec4 finish(vec3 radiance, float alpha) {
    vec3 c = radiance * frame.params.x;
    if (frame.params.z > 0.5) c = pbr_neutral(c);
    return vec4(c, alpha);
}
#endif
