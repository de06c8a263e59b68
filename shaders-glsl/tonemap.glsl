// Khronos PBR Neutral tone mapping (Khronos 3D Commerce, 2024): hue-preserving, identity-like below
// the compression start, so base colours under neutral light come out as authored.
// renderer/src/convolve/reference.rs holds the float64 twin.
#ifndef TONEMAP_GLSL
#define TONEMAP_GLSL

vec3 pbr_neutral(vec3 color) {
    const float start_compression = 0.8 - 0.04;
    const float desaturation = 0.15;
    float x = min(color.r, min(color.g, color.b));
    float offset = x < 0.08 ? x - 6.25 * x * x : 0.04;
    color -= offset;
    float peak = max(color.r, max(color.g, color.b));
    if (peak < start_compression) return color;
    const float d = 1.0 - start_compression;
    float new_peak = 1.0 - d * d / (peak + d - start_compression);
    color *= new_peak / peak;
    float g = 1.0 - 1.0 / (desaturation * (peak - new_peak) + 1.0);
    return mix(color, vec3(new_peak), g);
}

#endif
