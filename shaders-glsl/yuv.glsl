// Camera frame decoding: the bytes of a frame's planes (RGBA8, YUV 4:2:0 with any row and pixel
// strides, or RGBA32F) -> exposure-normalised linear radiance. Shared by capture_decode.comp and
// the capture tests; the CPU reference is renderer/src/capture.rs `decode_pixel`.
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

// The encoded R'G'B' (0..1) of pixel (x, y), before the inverse response.
vec3 frame_encoded(uint x, uint y, out bool is_float) {
    uint layout_kind = capture.size.z;
    is_float = layout_kind == 2u;
    if (layout_kind == 0u) {
        uint o = capture.plane_offset.x + y * capture.row_stride.x + x * 4u;
        return vec3(frame_byte(o), frame_byte(o + 1u), frame_byte(o + 2u)) / 255.0;
    }
    if (layout_kind == 2u) {
        uint o = (capture.plane_offset.x + y * capture.row_stride.x + x * 16u) >> 2;
        return vec3(uintBitsToFloat(frame_bytes.words[o]), uintBitsToFloat(frame_bytes.words[o + 1u]),
                    uintBitsToFloat(frame_bytes.words[o + 2u]));
    }
    float yy = float(frame_byte(capture.plane_offset.x + y * capture.row_stride.x + x * capture.pixel_stride.x));
    uint cx = x >> 1, cy = y >> 1;
    float u = float(frame_byte(capture.plane_offset.y + cy * capture.row_stride.y + cx * capture.pixel_stride.y));
    float v = float(frame_byte(capture.plane_offset.z + cy * capture.row_stride.z + cx * capture.pixel_stride.z));
    return clamp(yuv_to_rgb(yy, u, v, capture.size.w == 1u), 0.0, 1.0);
}

// Pixel (x, y) as radiance (rgb) and a state (w): 1 valid, 2 saturated (a lower bound of the
// truth), 0 unusable (non-finite).
vec4 decode_pixel(uint x, uint y) {
    bool is_float;
    vec3 e = frame_encoded(x, y, is_float);
    if (any(isnan(e)) || any(isinf(e))) return vec4(0.0);
    vec3 lin;
    if (is_float) {
        lin = max(e, vec3(0.0));
    } else if (capture.blend.z == 0.0) {
        lin = vec3(srgb_to_linear(e.r), srgb_to_linear(e.g), srgb_to_linear(e.b));
    } else if (capture.blend.z == 1.0) {
        lin = e;
    } else {
        lin = pow(e, vec3(capture.blend.w));
    }
    // 1e-6: the threshold's own f32 rounding must not decide a pixel exactly at it.
    bool saturated = !is_float && max(e.r, max(e.g, e.b)) >= capture.gain.w - 1e-6;
    return vec4(lin * capture.gain.rgb, saturated ? 2.0 : 1.0);
}

#endif
