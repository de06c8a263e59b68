#version 450
#extension GL_GOOGLE_include_directive : require
// Environment stage: resample an equirectangular HDR map into cube map level 0.
// One invocation per cube texel, averaging ss x ss bilinear taps spread over the texel: a single tap
// at the texel centre misses or doubles small bright sources (1.3% of the total energy of the
// interior and sunrise maps at 256^2 faces), 4x4 taps keep it within 0.13%. The taps are done by
// hand with the exact convention of reference::cube_texel_from_equirect (columns wrap, rows clamp),
// so the float64 test can hold them to fp16 rounding instead of a sampler's 8-bit sub-texel
// precision.
// The map is read as words: one RGBE word per texel (r, g, b, e bytes, low to high: the value is
// (r, g, b) * 2^(e - 136), the .hdr file's own encoding and a quarter of the floats' memory) or three
// floats (environment.rs: upload_equirect picks RGBE whenever it holds every texel exactly).
#include "config.glsl"
#include "half.glsl"
#include "cube.glsl"
#include "equirect.glsl"

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
layout(std430, set = 0, binding = 0) readonly buffer Equirect { uint words[]; } src;
layout(set = 0, binding = 1, rgba16f) uniform writeonly image2DArray dst;
layout(push_constant) uniform Push { uint width; uint height; uint face_size; uint ss; uint encoding; } pc;

vec3 texel(int i) {
    if (pc.encoding == EQUIRECT_RGBE) {
        uint p = src.words[i];
        uint e = p >> 24;
        // 2^(e - 136) written as float bits (biased exponent e - 9): exact, where exp2 is not
        // exact (GLSL 4.50 section 4.7.1) and ldexp is slower. e < 10 (values under 2^-126, zero
        // in any sum here) reads as black, as e = 0 does.
        float scale = e < 10u ? 0.0 : uintBitsToFloat((e - 9u) << 23);
        return vec3(uvec3(p, p >> 8, p >> 16) & 0xffu) * scale;
    }
    return uintBitsToFloat(uvec3(src.words[3 * i], src.words[3 * i + 1], src.words[3 * i + 2]));
}

vec3 fetch(int x, int y) {
    int w = int(pc.width);
    x = ((x % w) + w) % w;
    y = clamp(y, 0, int(pc.height) - 1);
    return texel(y * w + x);
}

void main() {
    uvec3 id = gl_GlobalInvocationID;
    if (id.x >= pc.face_size || id.y >= pc.face_size) return;
    vec3 c = vec3(0.0);
    for (uint sj = 0u; sj < pc.ss; ++sj) {
        for (uint si = 0u; si < pc.ss; ++si) {
            vec2 st = (vec2(id.xy) + (vec2(si, sj) + 0.5) / float(pc.ss)) / float(pc.face_size);
            vec2 uv = equirect_uv(cube_dir(id.z, st));
            vec2 p = uv * vec2(pc.width, pc.height) - 0.5;
            vec2 p0 = floor(p);
            vec2 f = p - p0;
            int x0 = int(p0.x), y0 = int(p0.y);
            c += mix(mix(fetch(x0, y0), fetch(x0 + 1, y0), f.x),
                     mix(fetch(x0, y0 + 1), fetch(x0 + 1, y0 + 1), f.x), f.y);
        }
    }
    c /= float(pc.ss * pc.ss);
    imageStore(dst, ivec3(id), nearest_half(vec4(c, 1.0)));
}
