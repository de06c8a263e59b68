// Per-frame data of the forward pass (set 0), shared by its vertex and fragment stages.
#ifndef FRAME_GLSL
#define FRAME_GLSL
#include "tonemap.glsl"
#include "glossy.glsl"

layout(std140, set = 0, binding = 0) uniform Frame {
    mat4 view_proj;
    mat4 inv_view_proj;
    vec4 camera_pos;          // xyz
    SpecularLookup specular;  // how the specular cube array is read (glossy.glsl)
    float exposure;
    uint tone_map;            // 1: tone map (sRGB target), 0: linear HDR target
    uint unlit;               // 1: base colour only (the benchmarks' baseline)
    uint mcguire_diffuse;     // 1: McGuire et al. 2013's diffuse (the environment's lowest level)
    float mcguire_lod;        // that level
    uint camera_background;   // 1: the camera frame (binding 5) behind the object, 0: the environment
    uint pad0;
    uint pad1;
    // Rows of the affine map from the target's uv to the camera frame's uv (background.glsl):
    // the identity on the desktop, the sensor's image turned and cropped to the display on a phone.
    vec4 camera_uv[2];
} frame;

// Output of every fragment of the pass: exposure, then tone mapping when the target is 8-bit sRGB
// (the attachment's sRGB format does the encoding, the MSAA resolve then averages display values).
vec4 finish(vec3 radiance, float alpha) {
    vec3 c = radiance * frame.exposure;
    if (frame.tone_map != 0u) c = pbr_neutral(c);
    return vec4(c, alpha);
}
#endif
