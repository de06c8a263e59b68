#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, diffuse by dominant lights: the bright compact part of the environment taken
// out as at most MAX_LIGHTS lights (lights.glsl), and what is left, the residual, written at
// LIGHT_RESIDUAL_SIZE² for a coarse brute-force sum (convolve_cube.comp). Two modes; the float64
// twin is renderer/src/convolve/dominant_lights.rs (extract_blocks), which follows these steps exactly.
//  0: one invocation per block, the src texels under one residual texel (block x block of them; a
//     loop, not a workgroup reduction: on lavapipe a workgroup's barriers cost more than the
//     reads, 20 of the path's 35 ms). A texel is bright above tau = threshold x the map's mean luminance (from the 1x1 level: the
//     MIP chain is solid-angle weighted, so its six texels are the faces' mean radiance). A bright
//     texel is cut down to tau, hue kept; the block records its flux so clamped, the flux of the
//     excess, the excess's luminance-weighted direction sum and its brightest texel.
//  1: one workgroup groups the blocks into lights, brightest first: the untaken block with the
//     brightest texel seeds a light, every untaken block with excess whose mean direction lies
//     within cluster radius of that texel joins it (flux: their excess; direction: the mean of
//     their moments; solid angle: the cap whose mean cosine matches, 4 pi (1 - |mean|)), until
//     MAX_LIGHTS, no excess left, or a light under min_share of the map's flux. Then the residual:
//     each block's clamped flux, plus its excess where no light took it, over its solid angle;
//     its projection on SH bands 0-2 and 4, whose irradiance lights_compose.comp evaluates
//     exactly; and the rest. And the lights' pieces for the glossy levels (lights.glsl).
#include "config.glsl"
#include "cube.glsl"
#include "half.glsl"
#include "lights.glsl"

layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform sampler2DArray src; // the extraction level, texelFetch
layout(set = 0, binding = 1) uniform sampler2DArray top; // the 1x1 level
layout(std430, set = 0, binding = 2) readonly buffer SolidAngles { float solid_angle[]; } table;
layout(std430, set = 0, binding = 3) buffer Blocks { Block block[]; } blocks;
layout(std430, set = 0, binding = 4) buffer Lights { LIGHTS_BLOCK } lights;
// RGBA16F like the cube it comes from: a block's mean is at most its brightest texel.
layout(set = 0, binding = 5, rgba16f) uniform writeonly image2DArray residual;
// The residual less its smooth part (SH bands 0-2 and 4), which convolve_cube.comp sums.
layout(set = 0, binding = 6, rgba16f) uniform writeonly image2DArray residual_high;
layout(push_constant) uniform Push {
    uint mode; uint src_size; uint block; uint table_offset;
    float threshold; float cos_radius; float min_share; uint max_lights;
} pc;

shared vec4 s_a[64];
shared vec4 s_b[64];
shared vec4 s_c[64];
shared uint s_owner[6u * LIGHT_RESIDUAL_SIZE * LIGHT_RESIDUAL_SIZE];

// Luminance x 4 pi of the whole map.
float total_flux() {
    float y = 0.0;
    for (int f = 0; f < 6; ++f) y += shadow_luminance(texelFetch(top, ivec3(0, 0, f), 0).rgb);
    return y * (4.0 * 3.14159265358979323846 / 6.0);
}

// Adds s_a, s_b, s_c over the workgroup into element 0 (every invocation must call it).
void reduce_sums(uint local) {
    barrier();
    for (uint s = 32u; s > 0u; s >>= 1u) {
        if (local < s) {
            s_a[local] += s_a[local + s];
            s_b[local] += s_b[local + s];
            s_c[local] += s_c[local + s];
        }
        barrier();
    }
}

void blocks_pass(float tau) {
    uint n = pc.src_size / pc.block;
    uint index = gl_GlobalInvocationID.x;
    if (index >= 6u * n * n) return;
    uint face = index / (n * n), r = index - face * n * n;
    uvec2 corner = uvec2(r % n, r / n) * pc.block;
    vec3 clamped = vec3(0.0), excess = vec3(0.0), moment = vec3(0.0), centroid_sum = vec3(0.0);
    float omega_sum = 0.0, weight = 0.0, peak = 0.0;
    vec3 peak_dir = vec3(0.0);
    for (uint t = 0u; t < pc.block * pc.block; ++t) {
        uvec2 texel = corner + uvec2(t % pc.block, t / pc.block);
        vec3 l = texelFetch(src, ivec3(texel, face), 0).rgb;
        float omega = table.solid_angle[pc.table_offset + texel.y * pc.src_size + texel.x];
        float y = shadow_luminance(l);
        omega_sum += omega;
        vec3 d = cube_texel_dir(face, texel, pc.src_size);
        centroid_sum += d * (min(y, tau) * omega);
        if (y > tau) {
            vec3 cut = l * (tau / y);
            clamped += cut * omega;
            excess += (l - cut) * omega;
            float w = (y - tau) * omega;
            moment += d * w;
            weight += w;
            if (y > peak) { peak = y; peak_dir = d; }
        } else {
            clamped += l * omega;
        }
    }
    Block b;
    b.clamped = vec4(clamped, omega_sum);
    b.excess = vec4(excess, peak);
    b.moment = vec4(moment, weight);
    b.peak = vec4(peak_dir, 0.0);
    b.mean_dir = vec4(centroid_sum, 0.0);
    blocks.block[index] = b;
}

bool joins(uint i, vec3 centre, uint seed) {
    Block b = blocks.block[i];
    if (s_owner[i] != 0u || b.excess.w <= 0.0) return false;
    return i == seed || dot(normalize(b.moment.xyz), centre) >= pc.cos_radius;
}

void cluster_pass(uint local, float total) {
    uint n = pc.src_size / pc.block;
    uint count = 6u * n * n;
    for (uint i = local; i < count; i += 64u) s_owner[i] = 0u;
    uint found = 0u;
    for (uint k = 0u; k < pc.max_lights; ++k) {
        // The seed: the untaken block with the brightest texel (lowest index among equals).
        vec4 best = vec4(0.0, 0.0, 0.0, -1.0);
        barrier();
        for (uint i = local; i < count; i += 64u) {
            float y = blocks.block[i].excess.w;
            if (s_owner[i] == 0u && y > 0.0 && y > best.x) best = vec4(y, float(i), 0.0, 0.0);
        }
        s_a[local] = best;
        barrier();
        for (uint s = 32u; s > 0u; s >>= 1u) {
            if (local < s) {
                vec4 o = s_a[local + s];
                if (o.x > s_a[local].x || (o.x == s_a[local].x && o.x > 0.0 && o.y < s_a[local].y)) {
                    s_a[local] = o;
                }
            }
            barrier();
        }
        if (s_a[0].x <= 0.0) break;
        uint seed = uint(s_a[0].y);
        vec3 centre = blocks.block[seed].peak.xyz;
        vec3 flux = vec3(0.0), moment = vec3(0.0);
        float weight = 0.0;
        for (uint i = local; i < count; i += 64u) {
            if (joins(i, centre, seed)) {
                Block b = blocks.block[i];
                flux += b.excess.rgb;
                moment += b.moment.xyz;
                weight += b.moment.w;
            }
        }
        barrier();
        s_a[local] = vec4(flux, 0.0);
        s_b[local] = vec4(0.0);
        s_c[local] = vec4(moment, weight);
        reduce_sums(local);
        vec3 light_flux = s_a[0].rgb;
        vec4 m = s_c[0];
        if (shadow_luminance(light_flux) < pc.min_share * total) break;
        barrier();
        for (uint i = local; i < count; i += 64u) {
            if (joins(i, centre, seed)) s_owner[i] = k + 1u;
        }
        if (local == 0u) {
            vec3 mean = m.xyz / m.w;
            float solid_angle = clamp(4.0 * 3.14159265358979323846 * (1.0 - length(mean)), 0.0,
                                      2.0 * 3.14159265358979323846);
            lights.light[k].dir_solid_angle = vec4(normalize(mean), solid_angle);
            lights.light[k].flux = vec4(light_flux, 0.0);
        }
        found = k + 1u;
    }
    barrier();
    // The lights' pieces (lights.glsl), light by light in block order: one invocation, so the
    // order, and with it the glossy levels' sums, is the same every run.
    uint pieces = 0u;
    if (local == 0u) {
        for (uint k = 0u; k < found; ++k) {
            uint first = pieces;
            bool fits = true;
            for (uint i = 0u; i < count && fits; ++i) {
                if (s_owner[i] != k + 1u) continue;
                fits = pieces < MAX_LIGHT_PIECES;
                if (fits) {
                    // Only the block's excess: the other invocations write its peak.w below.
                    vec4 moment = blocks.block[i].moment;
                    vec3 excess = blocks.block[i].excess.rgb;
                    vec3 mean = moment.xyz / moment.w;
                    float omega = clamp(4.0 * 3.14159265358979323846 * (1.0 - length(mean)), 0.0,
                                        2.0 * 3.14159265358979323846);
                    lights.piece[pieces].dir_solid_angle = vec4(normalize(mean), omega);
                    lights.piece[pieces].flux = vec4(excess, 0.0);
                    pieces += 1u;
                }
            }
            if (!fits) pieces = first;
            lights.light[k].flux.w = float(pieces - first);
        }
    }
    // count.y: tau, for glossy_residual.comp, which cuts the same texels at full resolution.
    float tau = pc.threshold * total / (4.0 * 3.14159265358979323846);
    if (local == 0u) lights.count = uvec4(found, floatBitsToUint(tau), pieces, 0u);
    // The residual, and its projection on light_sh_basis (each block's flux at its luminance
    // centroid).
    vec3 sh[LIGHT_SH];
    for (int k = 0; k < LIGHT_SH; ++k) sh[k] = vec3(0.0);
    for (uint i = local; i < count; i += 64u) {
        Block b = blocks.block[i];
        // peak.w: 1 + the light that took the block (0: none), for glossy_residual.comp.
        blocks.block[i].peak.w = float(s_owner[i]);
        vec3 flux = b.clamped.rgb + (s_owner[i] == 0u ? b.excess.rgb : vec3(0.0));
        uint face = i / (n * n), r = i - face * n * n;
        uvec2 texel = uvec2(r % n, r / n);
        imageStore(residual, ivec3(texel, face), nearest_half(vec4(flux / b.clamped.w, 1.0)));
        // At the block's luminance centroid rather than its centre (measured: no change at the
        // 0.001% level on the courtyard, where the exact 16² sum is 0.25% off the truth).
        vec3 c = b.mean_dir.xyz + (s_owner[i] == 0u ? b.moment.xyz : vec3(0.0));
        vec3 d = dot(c, c) > 0.0 ? normalize(c) : cube_texel_dir(face, texel, n);
        float y[LIGHT_SH];
        light_sh_basis(d, y);
        for (int k = 0; k < LIGHT_SH; ++k) sh[k] += flux * y[k];
    }
    vec3 projected[LIGHT_SH];
    for (int k = 0; k < LIGHT_SH; k += 3) {
        barrier();
        s_a[local] = vec4(sh[k], 0.0);
        s_b[local] = vec4(sh[k + 1], 0.0);
        s_c[local] = vec4(sh[k + 2], 0.0);
        reduce_sums(local);
        projected[k] = s_a[0].rgb;
        projected[k + 1] = s_b[0].rgb;
        projected[k + 2] = s_c[0].rgb;
    }
    // What the smooth part leaves, for the coarse sum. The smooth part's irradiance (A_l per
    // band, exact) is evaluated at every irradiance texel (lights_compose.comp), so the 16²
    // cube's interpolation only sees the rest, which is small.
    for (uint i = local; i < count; i += 64u) {
        uint face = i / (n * n), r = i - face * n * n;
        uvec2 texel = uvec2(r % n, r / n);
        Block b = blocks.block[i];
        vec3 flux = b.clamped.rgb + (s_owner[i] == 0u ? b.excess.rgb : vec3(0.0));
        float y[LIGHT_SH];
        light_sh_basis(cube_texel_dir(face, texel, n), y);
        vec3 smooth_part = vec3(0.0);
        for (int k = 0; k < LIGHT_SH; ++k) smooth_part += projected[k] * y[k];
        imageStore(residual_high, ivec3(texel, face),
                   nearest_half(vec4(flux / b.clamped.w - smooth_part, 1.0)));
    }
    if (local < uint(LIGHT_SH)) {
        lights.sh[local] = vec4(projected[local] * light_sh_factor(int(local)), 0.0);
    }
}

void main() {
    uint local = gl_LocalInvocationIndex;
    float total = total_flux();
    float tau = pc.threshold * total / (4.0 * 3.14159265358979323846);
    if (pc.mode == 0u) {
        blocks_pass(tau);
    } else {
        cluster_pass(local, total);
    }
}
