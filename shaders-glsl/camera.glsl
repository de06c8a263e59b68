// The capture camera: world direction -> photo pixel (pinhole + PanoTools radial distortion), and
// the frame's parameters. Shared by capture_project.comp and its harness capture_probe.comp; the
// float64 twin is renderer/src/capture.rs `FrameCamera::project`.
//
// Camera space: x right, y down, z forward. A direction c (c.z > 0) lands at the ideal pinhole
// position q = (fx c.x/c.z, fy c.y/c.z) from the principal point; PanoTools then finds it in the
// photo at q * (a r^3 + b r^2 + c r + d), d = 1 - a - b - c, r = |q| / unit (unit: half the frame's
// smaller side), and the pixel is that plus (cx, cy) (pixel centres at +0.5).
#ifndef CAMERA_GLSL
#define CAMERA_GLSL
#include "config.glsl"

// std140 twin: capture/frame.rs `CaptureParams`.
layout(std140, set = 0, binding = CAPTURE_PARAMS_BINDING) uniform CaptureParams {
    vec4 rot[3];        // rows of camera_from_world
    vec4 intr;          // fx, fy, cx, cy
    vec4 dist;          // a, b, c, unit
    vec4 gain;          // rgb: white balance x exposure normalisation; w: saturation threshold (0..1)
    vec4 blend;         // x: border width (fraction of the smaller side), y: max weight,
                        // z: response (0 sRGB, 1 linear, 2 power law, 3 table), w: its exponent
    uvec4 size;         // width, height, layout (0 RGBA8, 1 YUV 4:2:0, 2 RGBA32F), range (0 full, 1 limited)
    uvec4 plane_offset; // byte offsets of planes 0..2 in the frame buffer
    uvec4 row_stride;
    uvec4 pixel_stride;
    vec4 vignette;          // Va..Vd: V = Va + Vb r^2 + Vc r^4 + Vd r^6
    vec4 vignette_centre;   // centre (pixels), r^2 per squared pixel, w unused
    // The inverse response f^-1(u^2) at u = j / (CAPTURE_RESPONSE_TABLE - 1), four to a vec4.
    vec4 response_table[CAPTURE_RESPONSE_TABLE / 4u];
} capture;

// World direction -> pixel position; false behind the camera or where the distortion polynomial
// folds back (its derivative in r turns negative, beyond which PanoTools' mapping is not 1:1).
bool camera_project(vec3 world_dir, out vec2 pixel) {
    vec3 c = vec3(dot(capture.rot[0].xyz, world_dir), dot(capture.rot[1].xyz, world_dir),
                  dot(capture.rot[2].xyz, world_dir));
    pixel = vec2(-1.0);
    if (!(c.z > 1e-6 * length(c))) return false;
    vec2 q = vec2(capture.intr.x * c.x / c.z, capture.intr.y * c.y / c.z);
    float r = length(q) / capture.dist.w;
    float a = capture.dist.x, b = capture.dist.y, cc = capture.dist.z;
    float d = 1.0 - a - b - cc;
    float scale = ((a * r + b) * r + cc) * r + d;
    // d/dr (r * scale) = 4 a r^3 + 3 b r^2 + 2 c r + d must stay positive.
    float slope = ((4.0 * a * r + 3.0 * b) * r + 2.0 * cc) * r + d;
    if (!(slope > 0.0)) return false;
    pixel = q * scale + capture.intr.zw;
    return true;
}

#endif
