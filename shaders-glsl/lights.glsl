// Dominant lights, the convolve stage's diffuse method for bright compact sources: a light is a
// uniform spherical cap (flux, direction to its centre, solid angle) that dominant_lights.comp
// takes out of the environment cube, and light_irradiance shades it exactly: the clamped-cosine
// integral of the cap, clipped at the normal's horizon (shadow.glsl's cap_cosine_clipped, with the
// cap as a sphere of radius sin(alpha) at unit distance). renderer/src/convolve/dominant_lights.rs is the float64
// twin (Light::irradiance, extract_blocks).
#ifndef LIGHTS_GLSL
#define LIGHTS_GLSL
#include "config.glsl"
#include "shadow.glsl"
#include "sh9.glsl"

struct Light {
    vec4 dir_solid_angle; // xyz: unit direction to the cap's centre; w: its solid angle, [0, 2pi]
    vec4 flux;            // rgb: the integral of L over the light (radiance = flux / solid angle)
};

// The residual's smooth part: its projection on the real SH of bands 0, 1, 2 and 4, every band up
// to 4 whose clamped-cosine factor is not 0 (A_3 = 0), sh9.glsl's nine then band 4 (m = -4..4,
// the standard Cartesian forms; float64 twin sh::sh_band4_basis, orthonormality tested there).
void light_sh_basis(vec3 d, out float y[LIGHT_SH]) {
    float y9[9];
    sh9_basis(d, y9);
    for (int k = 0; k < 9; ++k) y[k] = y9[k];
    float x = d.x, yy = d.y, z = d.z, x2 = x * x, y2 = yy * yy, z2 = z * z;
    y[9] = 2.5033429417967046 * x * yy * (x2 - y2);             // (3/4) sqrt(35/pi)
    y[10] = 1.7701307697799304 * (3.0 * x2 - y2) * yy * z;      // (3/4) sqrt(35/2pi)
    y[11] = 0.9461746957575601 * x * yy * (7.0 * z2 - 1.0);     // (3/4) sqrt(5/pi)
    y[12] = 0.6690465435572892 * yy * z * (7.0 * z2 - 3.0);     // (3/4) sqrt(5/2pi)
    y[13] = 0.10578554691520431 * (35.0 * z2 * z2 - 30.0 * z2 + 3.0); // (3/16) sqrt(1/pi)
    y[14] = 0.6690465435572892 * x * z * (7.0 * z2 - 3.0);
    y[15] = 0.47308734787878004 * (x2 - y2) * (7.0 * z2 - 1.0); // (3/8) sqrt(5/pi)
    y[16] = 1.7701307697799304 * (x2 - 3.0 * y2) * x * z;
    y[17] = 0.6258357354491761 * (x2 * (x2 - 3.0 * y2) - y2 * (3.0 * x2 - y2)); // (3/16) sqrt(35/pi)
}

// A_l / pi of coefficient k: 1, 2/3, 1/4 for bands 0, 1, 2; -1/24 for band 4.
float light_sh_factor(int k) {
    return k == 0 ? 1.0 : (k < 4 ? 2.0 / 3.0 : (k < 9 ? 0.25 : -1.0 / 24.0));
}

// The lights buffer (convolve::LIGHTS_BUFFER_BYTES): how many, the lights, the residual's smooth
// part as irradiance coefficients (E(n)/pi = sum sh_k y_k(n), light_sh_basis's order), and the
// lights' pieces (below).
// One block of dominant_lights.comp: the extraction level's texels under one residual texel.
struct Block {
    vec4 clamped; // rgb: flux with bright texels cut to tau; w: the block's solid angle
    vec4 excess;  // rgb: flux above tau; w: the brightest texel's luminance (0: none above tau)
    vec4 moment;  // xyz: sum of direction x luminance of the excess x solid angle; w: that weight
    vec4 peak;    // xyz: direction of the brightest texel; w (mode 1): 1 + its light, 0: none
    vec4 mean_dir; // xyz: sum of direction x luminance of the clamped radiance x solid angle
};

// count: x the lights, y tau (glossy_residual.comp), z the pieces. A piece is one block a light
// took, as a cap of its own (the block's excess: its flux, its luminance-weighted mean direction
// and the cap of that spread, as dominant_lights.comp makes a light of its blocks), listed light
// by light: the glossy levels add the pieces, not the light's one cap (a studio's softbox is a
// rectangle, not a disc). A light's flux.w is how many pieces it has listed: 0 when they did not
// all fit (the glossy levels then add its one cap).
#define LIGHTS_BLOCK uvec4 count; Light light[MAX_LIGHTS]; vec4 sh[LIGHT_SH]; Light piece[MAX_LIGHT_PIECES];

// E(n)/pi of one light. Wholly above the horizon the cap's integral is pi sin^2(alpha) cos(theta)
// and, with x = 1 - cos(alpha) = solid angle / 2pi, radiance * that / pi is flux * cos(theta) *
// (2 - x) / 2pi: no division by the solid angle, so a one-texel sun (or a point, x = 0) is exact.
vec3 light_irradiance(Light l, vec3 n) {
    const float TWO_PI = 6.28318530717958648;
    float c = dot(n, l.dir_solid_angle.xyz);
    float x = clamp(l.dir_solid_angle.w / TWO_PI, 0.0, 1.0 - 1e-6);
    float sin_a = sqrt(x * (2.0 - x));
    if (c >= sin_a) return l.flux.rgb * (c * (2.0 - x) / TWO_PI);
    if (c <= -sin_a) return vec3(0.0);
    // Crossing the horizon (so x > 0): the clipped integral of a cap centred at cos(theta) = c.
    float i = cap_cosine_clipped(vec3(0.0), vec3(sqrt(max(1.0 - c * c, 0.0)), c, 0.0), sin_a);
    return l.flux.rgb * (i / (TWO_PI * x));
}

#endif
