#version 450
#extension GL_GOOGLE_include_directive : require
// Capture stage, step 2: every cube texel of one face's rectangle (the CPU bounds it to the part of
// the face inside the frame's frustum) is projected into the decoded frame (camera.glsl), sampled
// at n x n positions across the texel (bilinear each; n from the CPU, about half the number of frame
// pixels across a texel: each bilinear sample spans two, so the texel averages its whole footprint
// instead of aliasing), and blended into the accumulation cube:
//   W' = min(W + w, max_weight),  L' = L + (w / W') (sample - L),
// a running weighted mean that turns into an exponential moving average once W reaches
// max_weight (the temporal factor: a lighting change is followed within ~max_weight / w frames).
// w is the confidence: a smoothstep falloff over `border` towards the frame's edges, so frames
// blend without seams. Unusable pixels (non-finite) drop out of the bilinear sum; a sample with a
// saturated tap is only a lower bound ("at least this bright"), so it may raise a texel but never
// lower it, and an unsaturated sample replaces what only saturated samples said.
// Where it changes the accumulation it also writes the texel's radiance into the environment cube's
// level 0 (what the fill would write there: capture/fill.rs leaves seen texels to this pass) and
// into the coverage cube's level 0, premultiplied: (L, 1) for a texel seen (whose MIP chain,
// cube_downsample.comp averaging alpha too, is the pull pyramid of the push-pull fill: level k holds
// the fraction of its footprint seen times the mean radiance seen there); texels never seen keep
// the (0, 0) of the cleared cube.
#define CAPTURE_PARAMS_BINDING 0
#include "camera.glsl"
#include "cube.glsl"
#include "half.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 1, rgba32f) uniform readonly image2D decoded;
layout(set = 0, binding = 2, rgba32f) uniform image2DArray accum;
// Per face: texels seen for the first time, and their solid angle in units of 1e-8 sr.
layout(std430, set = 0, binding = 3) buffer Counters { uint newly_seen[6]; uint newly_seen_sr[6]; } counters;
layout(std430, set = 0, binding = 4) readonly buffer SolidAngles { float solid_angle[]; } table;
layout(set = 0, binding = 5, rgba16f) uniform writeonly image2DArray coverage; // this face only
layout(set = 0, binding = 6, rgba16f) uniform writeonly image2DArray env; // this face only

// The accumulation's new value, and the environment's and the coverage's from it.
void store(ivec3 at, vec4 value) {
    imageStore(accum, at, value);
    vec4 seen = nearest_half(vec4(value.rgb, 1.0));
    imageStore(coverage, ivec3(at.xy, 0), seen);
    imageStore(env, ivec3(at.xy, 0), seen);
}
layout(push_constant) uniform Push { uint face; uint x0; uint y0; uint x1; uint y1; uint size; uint taps; } pc;

// Bilinear sample of the decoded frame at continuous pixel position `pos` (centres at +0.5):
// rgb, the weight of the usable taps (w), and whether a usable tap is saturated (returned).
vec4 sample_frame(vec2 pos, out bool saturated) {
    vec2 f = pos - 0.5;
    ivec2 i0 = ivec2(floor(f));
    vec2 t = f - vec2(i0);
    ivec2 size = ivec2(capture.size.xy);
    vec3 sum = vec3(0.0);
    float wsum = 0.0;
    saturated = false;
    for (int k = 0; k < 4; ++k) {
        ivec2 o = ivec2(k & 1, k >> 1);
        ivec2 p = clamp(i0 + o, ivec2(0), size - 1);
        float w = (o.x == 1 ? t.x : 1.0 - t.x) * (o.y == 1 ? t.y : 1.0 - t.y);
        vec4 texel = imageLoad(decoded, p);
        if (texel.w == 0.0 || w == 0.0) continue;
        saturated = saturated || texel.w > 1.5;
        sum += w * texel.rgb;
        wsum += w;
    }
    return vec4(wsum > 0.0 ? sum / wsum : vec3(0.0), wsum);
}

void main() {
    uvec2 texel = gl_GlobalInvocationID.xy + uvec2(pc.x0, pc.y0);
    if (texel.x >= pc.x1 || texel.y >= pc.y1) return;
    vec2 size = vec2(capture.size.xy);
    float border = capture.blend.x * min(size.x, size.y);
    vec3 sum = vec3(0.0);
    float conf = 0.0;
    bool any_saturated = false;
    uint n = max(pc.taps, 1u);
    // Only a texel seen whole counts: the mean of part of a texel is not the texel's mean (at a
    // frame's edge, or next to unusable pixels), and frames overlap, so the next one sees it whole.
    // So the first sub-sample outside the frame or on an unusable pixel ends the texel: the face
    // rectangles are conservative, and most texels outside the frame stop at their first.
    for (uint k = 0u; k < n * n; ++k) {
        vec2 sub = (vec2(float(k % n), float(k / n)) + 0.5) / float(n);
        vec2 st = (vec2(texel) + sub) / float(pc.size);
        vec2 pixel;
        if (!camera_project(cube_dir(pc.face, st), pixel)) return;
        if (any(lessThan(pixel, vec2(0.0))) || any(greaterThanEqual(pixel, size))) return;
        // Distance to the nearest frame edge -> confidence in [0, 1].
        float edge = min(min(pixel.x, size.x - pixel.x), min(pixel.y, size.y - pixel.y));
        float c = border > 0.0 ? smoothstep(0.0, border, edge) : 1.0;
        bool sat;
        vec4 s = sample_frame(pixel, sat);
        if (s.w < 0.999 || c <= 0.0) return; // every bilinear tap usable
        any_saturated = any_saturated || sat;
        sum += c * s.rgb;
        conf += c;
    }
    vec3 value = sum / conf;
    float w = conf / float(n * n); // confidence of the texel's samples
    ivec3 at = ivec3(texel, pc.face);
    vec4 old = imageLoad(accum, at);
    if (old.w == 0.0) {
        atomicAdd(counters.newly_seen[pc.face], 1u);
        atomicAdd(counters.newly_seen_sr[pc.face],
                  uint(table.solid_angle[texel.y * pc.size + texel.x] * 1e8 + 0.5));
    }
    // W < 0 marks a texel known only from saturated samples: a lower bound, max-combined, that
    // the first unsaturated sample replaces. A saturated sample never lowers a texel.
    if (any_saturated) {
        if (old.w <= 0.0) {
            store(at, vec4(max(old.rgb, value), -1.0));
        } else if (dot(value - old.rgb, vec3(0.2126, 0.7152, 0.0722)) > 0.0) {
            store(at, vec4(value, old.w));
        }
        return;
    }
    if (old.w <= 0.0) {
        store(at, vec4(value, min(w, capture.blend.y)));
        return;
    }
    float nw = min(old.w + w, capture.blend.y);
    store(at, vec4(old.rgb + (w / nw) * (value - old.rgb), nw));
}
