// The ground plane's shadow factor from the whole sphere set (seed supplemental section 1.2),
// shared by the shadow update (shadow_bake.comp, which stores it in the ground shadow texture that
// the forward pass's background_shadow.frag reads) and its test harness (shadow_ground.comp).
//
// The CPU (renderer/src/shadows.rs, `layout_shadows`) bins the spheres into a grid of cells over
// the ground region where any sphere can cast F < 1 - epsilon; a point loops only over the spheres
// of its cell. Per sphere, eq. (4) with
// - the cosine integral over the cap clipped to the upper hemisphere (shadow.glsl),
// - L(S): the environment cube sampled towards the sphere's centre at the MIP level whose texel
//   solid angle equals the cap's, 2 pi (1 - cos alpha) (a cone-filtered lookup; the MIP chain is
//   the solid-angle-weighted box filter of environment.rs),
// - L(H^2): the irradiance cube at the plane normal +Y, which holds E/pi, the cosine-weighted mean
//   radiance over the hemisphere.
//
// The includer defines SHADOW_SET, SHADOW_SPHERES_BINDING and SHADOW_CELLS_BINDING.
#ifndef SHADOW_SCENE_GLSL
#define SHADOW_SCENE_GLSL
#include "shadow.glsl"

// Header, then the spheres (centre xyz, radius w). std430 twin: shadows::ShadowHeader.
layout(std430, set = SHADOW_SET, binding = SHADOW_SPHERES_BINDING) readonly buffer ShadowSpheres {
    vec4 region;   // ground region: x, z of its min corner (xy), of its max corner (zw)
    uvec4 counts;  // cells along x, cells along z, sphere count, combination (0 product, 1 pairwise,
                   // 2 cone)
    vec4 params;   // ground height, MIP level bias, level-0 texel solid angle, highest MIP level
    vec4 warp;     // the shadow texture's map of the ground: centre x, z, scale k, half-width Q
    vec4 spheres[];
} shadow_data;

// Per cell (row-major, z outer): first index and count into the index list that follows the cells.
layout(std430, set = SHADOW_SET, binding = SHADOW_CELLS_BINDING) readonly buffer ShadowCells {
    uint cell_data[];
} shadow_cells;

// Most caps the pairwise combination keeps in registers; a cell's list is sorted by decreasing
// influence (shadows.rs), and spheres past this many are multiplied in.
#define SHADOW_MAX_PER_CELL 16

// Index of the cell holding ground point p, or -1 outside the region.
int shadow_cell(vec3 p) {
    vec2 lo = shadow_data.region.xy, hi = shadow_data.region.zw;
    if (any(lessThan(p.xz, lo)) || any(greaterThanEqual(p.xz, hi))) return -1;
    uvec2 n = shadow_data.counts.xy;
    uvec2 c = min(uvec2((p.xz - lo) / (hi - lo) * vec2(n)), n - 1u);
    return int(c.y * n.x + c.x);
}

// The ground shadow texture's map of the ground (shadows.rs, `ShadowWarp`): with c the sphere
// set's centre, k its half-width and m = max(|x - c.x|, |z - c.z|), a ground point maps to
//     q = ((x, z) - c) / (k + m),   and back   (x, z) = c + q k / (1 - max(|q.x|, |q.y|)),
// a square of half-width R around c onto the square of half-width R / (k + R) < 1. A texel spans
// (k + m)^2 / k on the ground: fine under the object, where the shadow has its sharpest features
// (on the scale of the spheres and their heights), coarser with distance, where F's variation
// slows (its scale grows with the distance from the spheres) and its magnitude falls as d^-3.
// The texture covers q in [-Q, Q]^2, Q = warp.w.
vec2 shadow_ground_of(vec2 q) {
    vec4 w = shadow_data.warp;
    return w.xy + q * w.z / (1.0 - max(abs(q.x), abs(q.y)));
}

// q of texture coordinate uv in [0, 1]^2.
vec2 shadow_q(vec2 uv) {
    return (uv * 2.0 - 1.0) * shadow_data.warp.w;
}

vec2 shadow_texel_centre(ivec2 t, ivec2 size) {
    return shadow_ground_of(shadow_q((vec2(t) + 0.5) / vec2(size)));
}

vec2 shadow_uv(vec3 p) {
    vec4 w = shadow_data.warp;
    vec2 r = p.xz - w.xy;
    vec2 q = r / (w.z + max(abs(r.x), abs(r.y)));
    return q / (2.0 * w.w) + 0.5;
}

// The MIP level of the environment whose texel solid angle matches a cap of sin^2 alpha = s2:
// solid angle 2 pi (1 - cos alpha) = 2 pi s2 / (1 + cos alpha); level k texels have 4^k times the
// level-0 solid angle.
float shadow_lod_of(float omega) {
    float lod = 0.5 * log2(max(omega / shadow_data.params.z, 1e-30)) + shadow_data.params.y;
    return clamp(lod, 0.0, shadow_data.params.w);
}

float shadow_cap_lod(float s2) {
    float cos_a = sqrt(max(1.0 - s2, 0.0));
    return shadow_lod_of(2.0 * SHADOW_PI * s2 / (1.0 + cos_a));
}

// Lens (intersection) area of two planar discs of radii a and b, centres c apart: the small-cap
// approximation of two caps' overlap on the unit sphere.
float shadow_lens_area(float a, float b, float c) {
    if (c >= a + b) return 0.0;
    float m = min(a, b);
    if (c <= abs(a - b)) return SHADOW_PI * m * m;
    float a2 = a * a, b2 = b * b, c2 = c * c;
    float t1 = a2 * acos(clamp((c2 + a2 - b2) / (2.0 * c * a), -1.0, 1.0));
    float t2 = b2 * acos(clamp((c2 + b2 - a2) / (2.0 * c * b), -1.0, 1.0));
    float k = (-c + a + b) * (c + a - b) * (c - a + b) * (c + a + b);
    return t1 + t2 - 0.5 * sqrt(max(k, 0.0));
}

// One sphere's eq. (4) at p: false when its cap is empty or below the horizon; otherwise F_i and
// the cap (unit direction to the centre, angular radius).
bool shadow_one_sphere(vec3 p, vec4 s, samplerCube environment, float l_hemi, out float fi,
                       out vec4 cap) {
    fi = 1.0;
    cap = vec4(0.0);
    float occ = cap_cosine_clipped(p, s.xyz, s.w);
    if (occ <= 0.0) return false;
    vec3 v = s.xyz - p;
    float d2 = dot(v, v);
    float s2 = min(s.w * s.w / d2, 1.0);
    vec3 dir = v * inversesqrt(d2);
    float l_cap = shadow_luminance(textureLod(environment, dir, shadow_cap_lod(s2)).rgb);
    fi = shadow_factor_one(occ, l_cap, l_hemi);
    cap = vec4(dir, asin(sqrt(s2)));
    return true;
}

// The product of the per-sphere factors (independent caps): one pass, no storage.
float ground_shadow_product(vec3 p, uint first, uint count, samplerCube environment, float l_hemi) {
    float f = 1.0;
    for (uint k = 0u; k < count; ++k) {
        float fi;
        vec4 cap;
        vec4 s = shadow_data.spheres[shadow_cells.cell_data[first + k]];
        if (shadow_one_sphere(p, s, environment, l_hemi, fi, cap)) f = combine_product(f, fi);
    }
    return f;
}

// Overlap-aware: inclusion-exclusion to second order. The union of the caps blocks sum(b_i)
// (b_i = 1 - F_i) minus, per pair, the overlap's area times the mean of the two caps' blocked
// fraction per unit area; clamped to [max b_i, min(1, sum b_i)], the bounds any union obeys.
// O(count^2) per point.
float ground_shadow_pairwise(vec3 p, uint first, uint count, samplerCube environment,
                             float l_hemi) {
    float b[SHADOW_MAX_PER_CELL];
    vec4 caps[SHADOW_MAX_PER_CELL];
    vec2 sc[SHADOW_MAX_PER_CELL]; // sin, cos of each cap's angular radius
    uint kept = 0u;
    float rest = 1.0;
    for (uint k = 0u; k < count; ++k) {
        float fi;
        vec4 cap;
        vec4 s = shadow_data.spheres[shadow_cells.cell_data[first + k]];
        if (!shadow_one_sphere(p, s, environment, l_hemi, fi, cap)) continue;
        if (kept < uint(SHADOW_MAX_PER_CELL)) {
            b[kept] = 1.0 - fi;
            caps[kept] = cap;
            sc[kept] = vec2(sin(cap.w), cos(cap.w));
            kept++;
        } else {
            rest = combine_product(rest, fi);
        }
    }
    float sum = 0.0, largest = 0.0, overlap = 0.0;
    for (uint i = 0u; i < kept; ++i) {
        sum += b[i];
        largest = max(largest, b[i]);
        float area_i = SHADOW_PI * caps[i].w * caps[i].w;
        for (uint j = i + 1u; j < kept; ++j) {
            // Disjoint caps (angle between centres >= alpha_i + alpha_j) cost two dot products:
            // cos(alpha_i + alpha_j) = cos_i cos_j - sin_i sin_j.
            float cos_g = dot(caps[i].xyz, caps[j].xyz);
            float cos_sum = sc[i].y * sc[j].y - sc[i].x * sc[j].x;
            if (cos_g <= cos_sum) continue;
            float gamma = acos(clamp(cos_g, -1.0, 1.0));
            float lens = shadow_lens_area(caps[i].w, caps[j].w, gamma);
            if (lens <= 0.0) continue;
            float area_j = SHADOW_PI * caps[j].w * caps[j].w;
            overlap += lens * 0.5 * (b[i] / area_i + b[j] / area_j);
        }
    }
    float blocked = clamp(sum - overlap, largest, min(sum, 1.0));
    return clamp(1.0 - blocked, 0.0, 1.0) * rest;
}

// A unit frame (t1, t2) orthogonal to unit `axis`, t1 along reference x axis (any unit vector
// when they are parallel).
void shadow_frame(vec3 axis, vec3 reference, out vec3 t1, out vec3 t2) {
    t1 = cross(reference, axis);
    float l1 = length(t1);
    t1 = l1 > 1e-4 ? t1 / l1 : vec3(1.0, 0.0, 0.0);
    t2 = cross(axis, t1);
}

// Direction k of n spread uniformly in solid angle over the cap around `axis` with
// 1 - cos alpha = `one_minus_cos` (frame t1, t2): stratified in cos theta, a golden-angle spiral
// in azimuth.
vec3 shadow_spiral(vec3 axis, vec3 t1, vec3 t2, float one_minus_cos, uint k, uint n) {
    float cos_t = 1.0 - (float(k) + 0.5) / float(n) * one_minus_cos;
    float sin_t = sqrt(max(1.0 - cos_t * cos_t, 0.0));
    float phi = float(k) * 2.39996323;
    return cos_t * axis + sin_t * (cos(phi) * t1 + sin(phi) * t2);
}

// Directions per cap of the cap radiance (shadow_cap_radiance).
#define SHADOW_CAP_SAMPLES 8

// The cosine-weighted mean luminance over the cap around unit `a` with 1 - cos alpha =
// `one_minus_cos`, clipped to the upper hemisphere: SHADOW_CAP_SAMPLES directions spread uniformly
// in solid angle (stratified in cos theta, a golden-angle spiral in azimuth), each an environment
// lookup at the MIP level of its share of the cap, weighted by w.y. The cap-centre lookup when no
// sample is above the horizon.
float shadow_cap_radiance(vec3 a, float one_minus_cos, samplerCube environment) {
    vec3 t1, t2;
    shadow_frame(a, vec3(0.0, 1.0, 0.0), t1, t2);
    float omega = 2.0 * SHADOW_PI * one_minus_cos;
    float lod = shadow_lod_of(omega / float(SHADOW_CAP_SAMPLES));
    float num = 0.0, den = 0.0;
    for (uint k = 0u; k < uint(SHADOW_CAP_SAMPLES); ++k) {
        vec3 w = shadow_spiral(a, t1, t2, one_minus_cos, k, uint(SHADOW_CAP_SAMPLES));
        if (w.y <= 0.0) continue;
        num += shadow_luminance(textureLod(environment, w, lod).rgb) * w.y;
        den += w.y;
    }
    if (den > 0.0) return num / den;
    return shadow_luminance(textureLod(environment, a, shadow_lod_of(omega)).rgb);
}

// Directions of the cone-sampled union.
#define SHADOW_CONE_SAMPLES 128

// The cone-sampled union (shadows.rs `Combine::Cone`): eq. (4)'s blocked radiance summed over the
// caps, sum_i occ_i L_i (occ_i the exact clipped cosine integral, L_i the cosine-weighted cap
// radiance of shadow_cap_radiance), times the share of it that the union keeps once overlaps are counted once,
//     R = integral over the union of L cos / integral of N L cos   (N: caps holding a direction),
// estimated on SHADOW_CONE_SAMPLES directions spread uniformly in solid angle over the narrowest
// cone around the caps' mean direction that holds them all. R is 1 for disjoint caps whatever
// their size, so a lone cap is eq. (4) with the cosine-weighted cap radiance; caps too small to
// hold a sample leave R to the others. Every listed sphere takes part: the cost is (spheres + samples) ×
// samples tests, no sphere pairs.
float ground_shadow_cone(vec3 p, uint first, uint count, samplerCube environment, float l_hemi) {
    // The sampling cone: around the occ-weighted mean of the caps' directions, wide enough to
    // hold every cap (at most the whole sphere of directions).
    vec3 sum = vec3(0.0);
    for (uint i = 0u; i < count; ++i) {
        vec4 s = shadow_data.spheres[shadow_cells.cell_data[first + i]];
        float occ = cap_cosine_clipped(p, s.xyz, s.w);
        if (occ > 0.0) sum += occ * normalize(s.xyz - p);
    }
    if (!(dot(sum, sum) > 0.0)) return 1.0;
    vec3 axis = normalize(sum);
    float theta = 0.0;
    for (uint i = 0u; i < count; ++i) {
        vec4 s = shadow_data.spheres[shadow_cells.cell_data[first + i]];
        vec3 v = s.xyz - p;
        float d = length(v);
        if (d <= s.w) return 0.0; // inside a sphere: every ray is blocked
        float a = acos(clamp(dot(v / d, axis), -1.0, 1.0)) + asin(s.w / d);
        if (cap_cosine_clipped(p, s.xyz, s.w) > 0.0) theta = max(theta, a);
    }
    theta = min(theta, SHADOW_PI);
    float one_minus_cos = 2.0 * sin(0.5 * theta) * sin(0.5 * theta);
    vec3 t1, t2;
    shadow_frame(axis, vec3(0.0, 0.0, 1.0), t1, t2);
    float lod = shadow_lod_of(2.0 * SHADOW_PI * one_minus_cos / float(SHADOW_CONE_SAMPLES));
    // The sample directions w_k and g_k = L(w_k) cos(w_k), 0 below the horizon.
    vec3 w[SHADOW_CONE_SAMPLES];
    float g[SHADOW_CONE_SAMPLES];
    for (uint k = 0u; k < uint(SHADOW_CONE_SAMPLES); ++k) {
        w[k] = shadow_spiral(axis, t1, t2, one_minus_cos, k, uint(SHADOW_CONE_SAMPLES));
        g[k] = w[k].y > 0.0 ? shadow_luminance(textureLod(environment, w[k], lod).rgb) * w[k].y : 0.0;
    }
    // Per sample, the product of (1 - m_i) over the caps, m_i its soft membership in cap i: 1
    // well inside, 0 well outside, linear across a band of the samples' spacing around the edge,
    // so that F varies continuously with p (a hard test would make it step as samples cross edges).
    float outside[SHADOW_CONE_SAMPLES];
    for (uint k = 0u; k < uint(SHADOW_CONE_SAMPLES); ++k) outside[k] = 1.0;
    float spacing = sqrt(2.0 * SHADOW_PI * one_minus_cos / float(SHADOW_CONE_SAMPLES));
    float counted = 0.0; // sum over the samples of g times the caps holding it
    float blocked = 0.0; // sum of occ_i L_i
    for (uint i = 0u; i < count; ++i) {
        vec4 s = shadow_data.spheres[shadow_cells.cell_data[first + i]];
        vec3 v = s.xyz - p;
        float d2 = dot(v, v); // > r^2: a point inside a sphere returned 0 above
        float occ = cap_cosine_clipped(p, s.xyz, s.w);
        if (occ <= 0.0) continue;
        float s2 = min(s.w * s.w / d2, 1.0);
        vec3 dir = v * inversesqrt(d2);
        float cos_a = sqrt(max(1.0 - s2, 0.0));
        blocked += occ * shadow_cap_radiance(dir, s2 / (1.0 + cos_a), environment);
        // Angular distance inside the edge ~ (w.dir - cos alpha) / sin alpha.
        float band = 1.0 / (max(sqrt(s2), 1e-6) * spacing);
        for (uint k = 0u; k < uint(SHADOW_CONE_SAMPLES); ++k) {
            float m = clamp(0.5 + (dot(w[k], dir) - cos_a) * band, 0.0, 1.0);
            counted += g[k] * m;
            outside[k] *= 1.0 - m;
        }
    }
    float united = 0.0;
    for (uint k = 0u; k < uint(SHADOW_CONE_SAMPLES); ++k) united += g[k] * (1.0 - outside[k]);
    float share = counted > 0.0 ? united / counted : 1.0;
    blocked *= share;
    if (blocked >= l_hemi) return 0.0;
    return clamp(1.0 - blocked / l_hemi, 0.0, 1.0);
}

#ifdef SHADOW_LIGHTS_BINDING
#include "lights.glsl"
// The lighting stage's dominant lights (convolve/lights.rs; a count of 0 when its diffuse method
// extracts none): they are not in `environment`, which is then the residual they leave.
layout(std430, set = SHADOW_SET, binding = SHADOW_LIGHTS_BINDING) readonly buffer ShadowLights {
    LIGHTS_BLOCK
} shadow_lights;

// Directions per light of the lights' visibility.
#define SHADOW_LIGHT_SAMPLES 32

// What the spheres hide of the dominant lights at p, in the units of l_hemi (E/pi): per light,
// its irradiance at +Y times the cosine-weighted share of its cap inside the union of the
// spheres' caps, on SHADOW_LIGHT_SAMPLES directions spread over the light (the cone union's soft
// membership, with a band no narrower than 0.3°, about the real sun's radius, for a light of no
// extent). A sun is handled exactly instead of through whichever MIP texel the caps' lookups
// happen to meet: its shadow is one solid shape with a penumbra as wide as the sun.
float ground_shadow_lights(vec3 p, uint first, uint count) {
    const vec3 up = vec3(0.0, 1.0, 0.0);
    float hidden = 0.0;
    uint lights = min(shadow_lights.count.x, MAX_LIGHTS);
    for (uint l = 0u; l < lights; ++l) {
        Light light = shadow_lights.light[l];
        float e = shadow_luminance(light_irradiance(light, up));
        if (!(e > 0.0)) continue;
        vec3 axis = light.dir_solid_angle.xyz;
        float one_minus_cos = clamp(light.dir_solid_angle.w / (2.0 * SHADOW_PI), 0.0, 1.0);
        float light_radius = acos(1.0 - one_minus_cos);
        float spacing = max(sqrt(light.dir_solid_angle.w / float(SHADOW_LIGHT_SAMPLES)), 5e-3);
        vec3 t1, t2;
        shadow_frame(axis, vec3(0.0, 0.0, 1.0), t1, t2);
        float outside[SHADOW_LIGHT_SAMPLES];
        for (uint k = 0u; k < uint(SHADOW_LIGHT_SAMPLES); ++k) outside[k] = 1.0;
        bool any_cap = false, inside = false;
        for (uint i = 0u; i < count; ++i) {
            vec4 s = shadow_data.spheres[shadow_cells.cell_data[first + i]];
            vec3 v = s.xyz - p;
            float d2 = dot(v, v);
            // Inside a sphere every ray is blocked (the cone union returns 0 there; product and
            // pairwise do not, so the light must not shine through).
            if (d2 <= s.w * s.w) { inside = true; break; }
            float s2 = min(s.w * s.w / d2, 1.0);
            vec3 dir = v * inversesqrt(d2);
            float cap_radius = asin(sqrt(s2));
            // Caps that miss the light (beyond both radii and the membership band) change nothing.
            if (acos(clamp(dot(dir, axis), -1.0, 1.0)) > cap_radius + light_radius + spacing) continue;
            any_cap = true;
            float cos_a = sqrt(max(1.0 - s2, 0.0));
            float band = 1.0 / (max(sqrt(s2), 1e-6) * spacing);
            for (uint k = 0u; k < uint(SHADOW_LIGHT_SAMPLES); ++k) {
                vec3 w = shadow_spiral(axis, t1, t2, one_minus_cos, k, uint(SHADOW_LIGHT_SAMPLES));
                float m = clamp(0.5 + (dot(w, dir) - cos_a) * band, 0.0, 1.0);
                outside[k] *= 1.0 - m;
            }
        }
        if (inside) { hidden += e; continue; }
        if (!any_cap) continue;
        float num = 0.0, den = 0.0;
        for (uint k = 0u; k < uint(SHADOW_LIGHT_SAMPLES); ++k) {
            vec3 w = shadow_spiral(axis, t1, t2, one_minus_cos, k, uint(SHADOW_LIGHT_SAMPLES));
            float c = max(w.y, 0.0);
            num += c * (1.0 - outside[k]);
            den += c;
        }
        if (den > 0.0) hidden += e * num / den;
    }
    return hidden;
}
#endif

// F at ground point p (y = ground height) from the spheres of its cell. `environment` is the
// captured cube with its MIP chain (or, with dominant lights, the residual they leave), `l_hemi`
// the luminance of the irradiance at +Y (lights included).
float ground_shadow(vec3 p, samplerCube environment, float l_hemi) {
    int cell = shadow_cell(p);
    if (cell < 0 || !(l_hemi > 0.0)) return 1.0;
    uint first = shadow_cells.cell_data[2 * cell];
    uint count = shadow_cells.cell_data[2 * cell + 1];
    float f;
    if (shadow_data.counts.w == 2u) {
        f = ground_shadow_cone(p, first, count, environment, l_hemi);
    } else {
        f = shadow_data.counts.w == 1u
            ? ground_shadow_pairwise(p, first, count, environment, l_hemi)
            : ground_shadow_product(p, first, count, environment, l_hemi);
    }
#ifdef SHADOW_LIGHTS_BINDING
    f -= ground_shadow_lights(p, first, count) / l_hemi;
#endif
    return clamp(f, 0.0, 1.0);
}

#endif
