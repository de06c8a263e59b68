#version 450
#extension GL_GOOGLE_include_directive : require
// Convolve stage, glossy: every level of the fitted layout (glossy.glsl) in one dispatch, one
// invocation per output texel. Index 0 is the mirror (the environment at the texel's footprint);
// index i >= 1 sums GLOSSY_TAPS taps of the environment's box MIP chain from a table fitted
// offline against the float64 GGX lobe (`arlight fit glossy`, renderer/assets/glossy_taps.json):
// tap k lies at (x, y, sqrt(1 - x² - y²)) in the frame around the texel's direction n (= v = r,
// Karis 2013), is read bilinearly at the MIP level nearest the one whose texel has the tap's
// solid angle there (glossy.rs: the taps' sampler), and weighs w.
// Every tap crosses faces through the cube sampler, so all six faces contribute without seams.
// The taps read `env` less the dominant lights (glossy_residual.comp; the environment itself when
// the diffuse method extracts none), and each light is added as its pieces (lights.glsl: each
// block it took, a cap of its own), each cap's integral of the lobe from the level's table. In
// float64, with the residual filtered exactly, one cap per light is 4.1% off the lobe on the
// studio at roughness 0.2 (its softboxes are rectangles) and one cap per piece 1.0%.
#include "half.glsl"
#include "cube.glsl"
#include "ggx.glsl"
#include "config.glsl"
#include "lights.glsl"

layout(local_size_x = 64) in;
layout(set = 0, binding = 0) uniform samplerCube env;
// The narrow cubes: one 2D-array view (both cubes: layers 6 c + face) per MIP level; the wide
// cubes' one level (layers 6 (i - GLOSSY_NARROW) + face).
layout(set = 0, binding = 1, rgba16f) uniform writeonly image2DArray dst0;
layout(set = 0, binding = 2, rgba16f) uniform writeonly image2DArray dst1;
layout(set = 0, binding = 3, rgba16f) uniform writeonly image2DArray dst2;
layout(set = 0, binding = 4, rgba16f) uniform writeonly image2DArray dst_wide;
// Per index i >= 1: a header (alpha, 1 / the lobe's integral, the lobe's median angle, the taps'
// share of the lobe), (tail radius, its edge, 0, 0), then GLOSSY_TAPS taps: (x, y, lod at a face
// centre of a 1² level, weight).
layout(std430, set = 0, binding = 5) readonly buffer Taps { vec4 taps[]; };
layout(std430, set = 0, binding = 6) readonly buffer Lights { LIGHTS_BLOCK } lights;
// The environment itself, for the mirror (index 0); `env` is it less the lights.
layout(set = 0, binding = 7) uniform samplerCube mirror_env;
// Cube i - 1 per index i >= 1 (glossy_sums.comp, GLOSSY_SUMS_SIZE², read bilinearly): the tail
// of an index below GLOSSY_FIRST_SUM, and from there on the exact sum over the residual.
layout(set = 0, binding = 8) uniform samplerCubeArray sums;
// Per index i >= 1, GLOSSY_CAP_RHO x GLOSSY_CAP_D shares of the lobe a cap holds (glossy_fit.rs).
layout(std430, set = 0, binding = 9) readonly buffer Caps { float cap[]; } caps;
layout(push_constant) uniform Push {
    uint base_size; uint total; float env_size; float env_max_lod; float mirror_size;
    uint first; uint end; // this dispatch's slice of the flattened texels: ids first..end-1
} pc;

// Where index i lives (glossy.glsl): its face size, and its store.
uint index_size(uint i) { return i < GLOSSY_NARROW ? pc.base_size >> (i >> 1u) : GLOSSY_WIDE_SIZE; }

void store(uint i, uvec2 texel, uint face, vec4 v) {
    // Constant indices only: arrays of storage images indexed at run time need a device feature.
    ivec3 at = ivec3(texel, int((i & 1u) * 6u + face));
    if (i >= GLOSSY_NARROW) {
        imageStore(dst_wide, ivec3(texel, int((i - GLOSSY_NARROW) * 6u + face)), v);
    } else if (i < 2u) {
        imageStore(dst0, at, v);
    } else if (i < 4u) {
        imageStore(dst1, at, v);
    } else {
        imageStore(dst2, at, v);
    }
}

// w(l) = D(h) (n.l), h = normalize(n + l): the prefilter's lobe around n = v. For unit n and l,
// n.h = sqrt((1 + n.l) / 2): no half vector to normalise.
float lobe(vec3 n, vec3 l, float alpha) {
    float nl = dot(n, l);
    return nl > 0.0 ? ggx_d(sqrt(0.5 + 0.5 * nl), alpha) * nl : 0.0;
}

// The mean of index i's lobe over a cap of radius rho_m at distance d_m from n (both in median
// angles), per steradian and over the lobe's integral, bilinear in the level's table. A cap
// past the table's radius has an edge straight at the lobe's scale: what counts is its distance
// from n (its mean then scales as the table's cap over this one).
float cap_mean(uint i, float rho_m, float d_m, float median) {
    const float last = 0.5 * float(GLOSSY_CAP_RHO - 1u);
    float scale = 1.0;
    if (rho_m > last) {
        d_m -= rho_m - last;
        scale = (1.0 - cos(last * median)) / (1.0 - cos(rho_m * median));
        rho_m = last;
    }
    float x = 2.0 * rho_m, y = clamp(2.0 * max(d_m, 0.0), 0.0, float(GLOSSY_CAP_D - 1u));
    uint x0 = min(uint(x), GLOSSY_CAP_RHO - 2u), y0 = min(uint(y), GLOSSY_CAP_D - 2u);
    float fx = x - float(x0), fy = y - float(y0);
    uint b = (i - 1u) * GLOSSY_CAP_RHO * GLOSSY_CAP_D + x0 * GLOSSY_CAP_D + y0;
    float a = mix(caps.cap[b], caps.cap[b + 1u], fy);
    float c = mix(caps.cap[b + GLOSSY_CAP_D], caps.cap[b + GLOSSY_CAP_D + 1u], fy);
    return scale * mix(a, c, fx);
}

// Radon's 7-point rule for the lobe's mean over a cap of radius rho around c (exact for cubics
// on a disc).
float cap_radon(vec3 n, vec3 c, float rho, float alpha) {
    mat3 cf = basis_around(c);
    float r = sqrt(2.0 / 3.0) * rho;
    float s = 0.25 * lobe(n, c, alpha);
    for (int k = 0; k < 6; ++k) {
        float phi = 1.04719755119659775 * float(k);
        vec3 l = cf * vec3(sin(r) * cos(phi), sin(r) * sin(phi), cos(r));
        s += 0.125 * lobe(n, l, alpha);
    }
    return s;
}

// A light's share of the prefiltered radiance at n: its radiance times the integral of the
// lobe over its cap, over the lobe's whole integral: flux x the lobe's mean over the cap.
// - A cap whose near edge is within a median angle of n, from the level's cap table
//   (integrated in float64; bilinear in the cap's radius and distance, in steps of half a median).
// - Farther out, where the lobe falls as a power of the angle and the table's bilinear steps
//   overshoot (roughness 0.2, studio, every cap past the table's reach at its centre: 2.54% RMS
//   off the lobe with the table out to 16 median angles, 2.35% out to 4, 1.96% out to 1; 1.92%
//   with the wide caps by Radon's rule): a cap under a fifth of its distance at its centre, a
//   wider one by Radon's 7-point rule.
// - A cap under half a median angle (near n too): Radon's rule, finer than the table there.
// The tests on distance are on cosines, so a far cap (most of a light's pieces) costs no acos.
vec3 light_lobe(Light light, vec3 n, vec4 header, uint i) {
    vec3 c = light.dir_solid_angle.xyz;
    float omega = light.dir_solid_angle.w;
    float alpha = header.x, inv_norm = header.y, median = header.z;
    float cd = dot(n, c);
    if (omega <= 1e-10) return light.flux.rgb * lobe(n, c, alpha) * inv_norm;
    float cos_rho = 1.0 - omega / 6.28318530717958648;
    float sin_rho = sqrt(max(1.0 - cos_rho * cos_rho, 0.0));
    // A cap wholly below n's horizon (d - rho >= pi/2: cos d <= -sin rho): the lobe is 0 on it.
    if (cd <= -sin_rho) return vec3(0.0);
    float rho = acos(clamp(cos_rho, -1.0, 1.0));
    // Near: d < rho + a median angle, on cosines (no such cap where that passes pi).
    float near = rho + median;
    if (near < 3.14159265358979324 && cd < cos(near)) {
        // Far: d > 5 rho (cos d < cos 5 rho, where 5 rho < pi) at the centre.
        bool small = 5.0 * rho < 3.14159265358979324 && cd < cos(5.0 * rho);
        float mean = small ? lobe(n, c, alpha) : cap_radon(n, c, rho, alpha);
        return light.flux.rgb * mean * inv_norm;
    }
    if (rho < 0.5 * median) return light.flux.rgb * cap_radon(n, c, rho, alpha) * inv_norm;
    float d = acos(clamp(cd, -1.0, 1.0));
    return light.flux.rgb * cap_mean(i, rho / median, d / median, median);
}

void main() {
    uint id = pc.first + gl_GlobalInvocationID.x;
    if (id >= min(pc.end, pc.total)) return;
    // Which index, face and texel: indices back to back, each 6 faces of (base_size >> i/2)².
    uint i = 0u, start = 0u, size = pc.base_size;
    for (; i < GLOSSY_STEPS + 1u; ++i) {
        size = index_size(i);
        if (id < start + 6u * size * size) break;
        start += 6u * size * size;
    }
    size = index_size(i);
    uint local = id - start;
    uint face = local / (size * size);
    uvec2 texel = uvec2(local % size, (local / size) % size);
    vec3 n = cube_texel_dir(face, texel, size);
    if (i == 0u) {
        float lod = max(log2(pc.mirror_size / float(size)), 0.0);
        store(0u, texel, face, nearest_half(vec4(textureLod(mirror_env, n, lod).rgb, 1.0)));
        return;
    }
    uint base = (i - 1u) * (GLOSSY_TAPS + 2u) + 1u;
    vec4 header = taps[base - 1u];
    // The residual's part from GLOSSY_FIRST_SUM on, the tail below: smooth at the sums' size.
    vec3 sum = textureLod(sums, vec4(n, float(i - 1u)), 0.0).rgb;
    if (i < GLOSSY_FIRST_SUM) {
        mat3 frame = basis_around(n);
        float lod_size = log2(pc.env_size);
        for (uint k = 0u; k < GLOSSY_TAPS; ++k) {
            vec4 tap = taps[base + 1u + k];
            vec3 l = frame * vec3(tap.xy, sqrt(max(0.0, 1.0 - dot(tap.xy, tap.xy))));
            // A level-0 texel at l spans (2 / env_size)² m³ steradians, m = |l|'s largest
            // component (the face's Jacobian, 1 / (1 + u² + v²)^(3/2) = m³ for a unit l): the
            // level whose texel has the tap's solid angle is tap.z + log2(env_size) - 1.5 log2(m).
            float m = max(abs(l.x), max(abs(l.y), abs(l.z)));
            float lod = clamp(tap.z + lod_size - 1.5 * log2(m), 0.0, pc.env_max_lod);
            sum += tap.w * textureLod(env, l, lod).rgb;
        }
    }
    // Each light as its pieces (lights.glsl) where n is near it; where n is farther than 5 of
    // its radii and 2 median angles, the light as its one cap: the pieces' flux, direction and
    // spread are the light's, what differs is second order in radius / distance (studio,
    // roughness 0.2: 2.02% RMS off the lobe, 1.92% with the pieces everywhere, for a tenth of the
    // pieces' evaluations). A light whose pieces did not fit is its one cap everywhere.
    uint count = min(lights.count.x, MAX_LIGHTS);
    uint first = 0u;
    for (uint j = 0u; j < count; ++j) {
        Light light = lights.light[j];
        uint pieces = uint(light.flux.w);
        float rho = acos(clamp(1.0 - light.dir_solid_angle.w / 6.28318530717958648, -1.0, 1.0));
        float reach = 5.0 * rho + 2.0 * header.z;
        bool far = reach < 3.14159265358979324 && dot(n, light.dir_solid_angle.xyz) < cos(reach);
        if (pieces == 0u || far) {
            sum += light_lobe(light, n, header, i);
        } else {
            for (uint p = first; p < min(first + pieces, MAX_LIGHT_PIECES); ++p) {
                sum += light_lobe(lights.piece[p], n, header, i);
            }
        }
        first += pieces;
    }
    store(i, texel, face, nearest_half(vec4(sum, 1.0)));
}
