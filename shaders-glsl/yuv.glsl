// Camera frame decoding: the bytes of a frame's planes (RGBA8, YUV 4:2:0 with any row and pixel
// strides, or RGBA32F) -> exposure-normalised linear radiance. Shared by capture_decode.glsl (both
// decode kernels) and the capture tests; the CPU reference is renderer/src/capture/frame.rs
// `decode_pixel`.
#ifndef YUV_GLSL
#define YUV_GLSL

layout(std430, set = 0, binding = CAPTURE_FRAME_BINDING) readonly buffer FrameBytes {
    uint words[];
} frame_bytes;

uint frame_byte(uint offset) {
    return (frame_bytes.words[offset >> 2] >> ((offset & 3u) * 8u)) & 0xffu;
}

// ITU-R BT.601 Y'CbCr -> R'G'B' (Kr = 0.299, Kb = 0.114). Full range (JFIF, Android's camera):
// Y' = y/255, Cb = (u - 128)/255; limited range: Y' = (y - 16)/219, Cb = (u - 128)/224.
vec3 yuv_to_rgb(float y, float u, float v, bool limited) {
    float yy = limited ? (y - 16.0) / 219.0 : y / 255.0;
    float cb = limited ? (u - 128.0) / 224.0 : (u - 128.0) / 255.0;
    float cr = limited ? (v - 128.0) / 224.0 : (v - 128.0) / 255.0;
    return vec3(yy + 1.402 * cr, yy - (0.114 * 1.772 / 0.587) * cb - (0.299 * 1.402 / 0.587) * cr,
                yy + 1.772 * cb);
}

// sRGB EOTF (IEC 61966-2-1).
float srgb_to_linear(float v) {
    return v <= 0.04045 ? v / 12.92 : pow((v + 0.055) / 1.055, 2.4);
}

// The encoded R'G'B' (0..1, or radiance for RGBA32F) of pixel (x, y) of an RGBA layout.
vec3 rgba_encoded(uint x, uint y) {
    if (capture.size.z == 0u) {
        uint o = capture.plane_offset.x + y * capture.row_stride.x + x * 4u;
        return vec3(frame_byte(o), frame_byte(o + 1u), frame_byte(o + 2u)) / 255.0;
    }
    uint o = (capture.plane_offset.x + y * capture.row_stride.x + x * 16u) >> 2;
    return vec3(uintBitsToFloat(frame_bytes.words[o]), uintBitsToFloat(frame_bytes.words[o + 1u]),
                uintBitsToFloat(frame_bytes.words[o + 2u]));
}

// CAPTURE_PHOTOMETRIC (capture_decode_photometric.comp) adds the table's response (mode 3) and
// the vignetting: a decode of their own, as lavapipe runs every side of a branch.
// The inverse of a tabulated (EMoR) response at encoded v: the table is uniform in sqrt(v), where
// the curve's steep start at black is sampled densely (capture/response.rs `inverse_table`).
float inverse_response(float v) {
    float u = sqrt(clamp(v, 0.0, 1.0)) * float(CAPTURE_RESPONSE_TABLE - 1u);
    uint j = min(uint(u), CAPTURE_RESPONSE_TABLE - 2u);
    float a = capture.response_table[j >> 2][j & 3u];
    float b = capture.response_table[(j + 1u) >> 2][(j + 1u) & 3u];
    return mix(a, b, u - float(j));
}

// Encoded `e` as radiance (rgb) and a state (w): 1 valid, 2 saturated (a lower bound of the
// truth), 0 unusable (non-finite).
vec4 to_radiance(vec3 e, bool is_float) {
    vec3 lin;
    if (is_float) {
        // Only floats can be non-finite: codes are bytes, and clamped after YUV -> RGB.
        if (any(isnan(e)) || any(isinf(e))) return vec4(0.0);
        lin = max(e, vec3(0.0));
    } else if (capture.blend.z == 0.0) {
        lin = vec3(srgb_to_linear(e.r), srgb_to_linear(e.g), srgb_to_linear(e.b));
    } else if (capture.blend.z == 1.0) {
        lin = e;
#ifdef CAPTURE_PHOTOMETRIC
    } else if (capture.blend.z == 3.0) {
        lin = vec3(inverse_response(e.r), inverse_response(e.g), inverse_response(e.b));
#endif
    } else {
        lin = pow(e, vec3(capture.blend.w));
    }
    // 1e-6: the threshold's own f32 rounding must not decide a pixel exactly at it.
    bool saturated = !is_float && max(e.r, max(e.g, e.b)) >= capture.gain.w - 1e-6;
    return vec4(lin * capture.gain.rgb, saturated ? 2.0 : 1.0);
}

// The chroma sample (u, v codes) that 4:2:0 pixels (2 q.x .. 2 q.x + 1, 2 q.y .. 2 q.y + 1) share
// ((0, 0) in the RGBA layouts): read once per such quad, it leaves one plane read per pixel
// instead of three.
vec2 quad_chroma(uvec2 q) {
    if (capture.size.z != 1u) return vec2(0.0);
    uvec2 row = q.y * capture.row_stride.yz, column = q.x * capture.pixel_stride.yz;
    uvec2 at = capture.plane_offset.yz + row + column;
    return vec2(frame_byte(at.x), frame_byte(at.y));
}

// The light pixel p received for each unit at the vignetting centre: Va + Vb r^2 + Vc r^4 + Vd r^6
// (capture/response.rs `Vignetting`; validated positive over the frame).
float vignetting(uvec2 p) {
    vec2 d = vec2(p) + 0.5 - capture.vignette_centre.xy;
    float s = dot(d, d) * capture.vignette_centre.z;
    vec4 v = capture.vignette;
    return ((v.w * s + v.z) * s + v.y) * s + v.x;
}

// Pixel p as radiance and state (to_radiance; with CAPTURE_PHOTOMETRIC the vignetting divided
// out), with its quad's chroma (quad_chroma(p / 2)).
vec4 decode_pixel(uvec2 p, vec2 chroma) {
    uint layout_kind = capture.size.z;
    vec4 value;
    if (layout_kind != 1u) {
        value = to_radiance(rgba_encoded(p.x, p.y), layout_kind == 2u);
    } else {
        uint at = capture.plane_offset.x + p.y * capture.row_stride.x + p.x * capture.pixel_stride.x;
        vec3 rgb = yuv_to_rgb(float(frame_byte(at)), chroma.x, chroma.y, capture.size.w == 1u);
        value = to_radiance(clamp(rgb, 0.0, 1.0), false);
    }
#ifdef CAPTURE_PHOTOMETRIC
    value.rgb /= vignetting(p);
#endif
    return value;
}

#endif
