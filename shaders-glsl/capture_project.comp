#version 450
#extension GL_GOOGLE_include_directive : require
// Capture stage, step 2: every cube texel of one face's rectangle (the CPU bounds it to the part of
// the face inside the frame's frustum) is projected into the decoded frame (camera.glsl), sampled
// at n x n positions across the texel (bilinear each, in the frame or its 2x or 4x reduction: see
// main), and blended into the accumulation cube:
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
#include "config.glsl"

layout(local_size_x = 8, local_size_y = 8) in;
layout(set = 0, binding = 1, rgba32f) uniform readonly image2D decoded;
layout(set = 0, binding = 2, rgba32f) uniform image2DArray accum;
// Per face: texels seen for the first time, and their solid angle in units of 1e-8 sr.
layout(std430, set = 0, binding = 3) buffer Counters { uint newly_seen[6]; uint newly_seen_sr[6]; } counters;
layout(std430, set = 0, binding = 4) readonly buffer SolidAngles { float solid_angle[]; } table;
layout(set = 0, binding = 5, rgba16f) uniform writeonly image2DArray coverage; // this face only
layout(set = 0, binding = 6, rgba16f) uniform writeonly image2DArray env; // this face only
// The decoded frame reduced 2x and 4x (capture_decode.comp), written up to pc.max_level.
layout(set = 0, binding = 7, rgba32f) uniform readonly image2D half_size;
layout(set = 0, binding = 8, rgba32f) uniform readonly image2D quarter_size;

// The accumulation's new value, and the environment's and the coverage's from it.
void store(ivec3 at, vec4 value) {
    imageStore(accum, at, value);
    vec4 seen = nearest_half(vec4(value.rgb, 1.0));
    imageStore(coverage, ivec3(at.xy, 0), seen);
    imageStore(env, ivec3(at.xy, 0), seen);
}
layout(push_constant) uniform Push { uint face; uint x0; uint y0; uint x1; uint y1; uint size; uint max_level; } pc;

// The level of the decoded frame this texel samples (main).
uint level = 0u;

vec4 load_level(ivec2 p) {
    // On pc.max_level first, uniform: lavapipe runs every side of a divergent branch.
    if (pc.max_level == 0u) return imageLoad(decoded, p);
    if (pc.max_level == 1u) return level == 0u ? imageLoad(decoded, p) : imageLoad(half_size, p);
    if (level == 0u) return imageLoad(decoded, p);
    return level == 1u ? imageLoad(half_size, p) : imageLoad(quarter_size, p);
}

// Bilinear sample of the decoded frame's `level` at continuous frame pixel position `pos`
// (centres at +0.5): rgb, the weight of the usable taps (w), and whether a usable tap is saturated
// (returned).
vec4 sample_frame(vec2 pos, out bool saturated) {
    float scale = float(1u << level);
    vec2 f = pos / scale - 0.5;
    ivec2 i0 = ivec2(floor(f));
    vec2 t = f - vec2(i0);
    ivec2 size = ivec2((capture.size.xy + (1u << level) - 1u) >> level);
    vec3 sum = vec3(0.0);
    float wsum = 0.0;
    saturated = false;
    for (int k = 0; k < 4; ++k) {
        ivec2 o = ivec2(k & 1, k >> 1);
        ivec2 p = clamp(i0 + o, ivec2(0), size - 1);
        float w = (o.x == 1 ? t.x : 1.0 - t.x) * (o.y == 1 ? t.y : 1.0 - t.y);
        vec4 texel = load_level(p);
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
    // The texel's footprint in frame pixels, from the projections of its centre and of the
    // midpoints of its edges (central differences): the sub-samples lie on that linearised
    // projection, five projections a texel instead of one per sub-sample (on the sweep below, p90
    // 0.0166 against 0.0165 projecting each; forward differences from the centre and two
    // neighbours' centres: 0.0188). A texel whose centre is outside the frame is not seen whole
    // (below): it ends here.
    float step = 1.0 / float(pc.size);
    vec2 st0 = (vec2(texel) + 0.5) * step;
    vec2 centre, right, below, left, above;
    if (!camera_project(cube_dir(pc.face, st0), centre)) return;
    if (any(lessThan(centre, vec2(0.0))) || any(greaterThanEqual(centre, size))) return;
    if (!camera_project(cube_dir(pc.face, st0 + vec2(0.5 * step, 0.0)), right)) return;
    if (!camera_project(cube_dir(pc.face, st0 + vec2(0.0, 0.5 * step)), below)) return;
    if (!camera_project(cube_dir(pc.face, st0 - vec2(0.5 * step, 0.0)), left)) return;
    if (!camera_project(cube_dir(pc.face, st0 - vec2(0.0, 0.5 * step)), above)) return;
    // The level: the coarsest with at least CAPTURE_LEVEL_PIXELS of its pixels across the texel
    // (at most pc.max_level, the reductions the decode wrote);
    // n: about half that level's pixels across it (1..8). Each sub-sample is bilinear, two pixels
    // wide, so sub-samples two pixels apart leave no pixel of the footprint out. Measured on the
    // 39-frame virtual-phone sweep (tests/tests/capture.rs, 160x120 into 32²: up to 6.9 pixels
    // across a texel), luminance relative RMS / median / p90, on the frame alone with n fixed per
    // frame from a face's centre: sub-samples one pixel apart 0.0258 / 0.0027 / 0.0186, 1.5 apart
    // 0.0252 / 0.0025 / 0.0171, two 0.0245 / 0.0026 / 0.0165, three 0.0282 / 0.0036 / 0.0209. With
    // n per texel: 0.0250 / 0.0025 / 0.0151. The reductions at 2, 3 and 4 pixels across: 0.0439,
    // 0.0308, 0.0242 (a bilinear tap of a reduction reaches a pixel further beyond the texel).
    vec2 dx = right - left, dy = below - above;
    float across = max(length(dx), length(dy));
    level = uint(clamp(floor(log2(across / CAPTURE_LEVEL_PIXELS)), 0.0, float(pc.max_level)));
    uint n = clamp(uint(ceil(across / float(1u << level) / 2.0)), 1u, 8u);
    // Only a texel seen whole counts: the mean of part of a texel is not the texel's mean (at a
    // frame's edge, or next to unusable pixels), and frames overlap, so the next one sees it whole.
    // So the first sub-sample outside the frame or on an unusable pixel ends the texel: the face
    // rectangles are conservative, and most texels outside the frame stop at their first.
    for (uint k = 0u; k < n * n; ++k) {
        vec2 sub = (vec2(float(k % n), float(k / n)) + 0.5) / float(n) - 0.5;
        vec2 pixel = centre + sub.x * dx + sub.y * dy;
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
