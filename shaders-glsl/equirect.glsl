// Equirectangular (lat-long) mapping, +Y up. For (u, v) in [0,1]^2: theta = pi v from +Y,
// phi = 2 pi (u - 0.5), d = (sin theta sin phi, cos theta, -sin theta cos phi): the image centre looks
// along -Z and u grows towards +X. renderer/src/convolve/reference.rs holds the float64 twin.
#ifndef EQUIRECT_GLSL
#define EQUIRECT_GLSL

const float PI = 3.14159265358979323846;

// atan on [0, 1] to ~1e-7 absolute: Cephes' atanf (S. Moshier) reduction to |x| <= tan(pi/8) and its
// degree-9 odd polynomial. GLSL's built-in atan may be as loose as 4096 ulp under Vulkan's
// precision rules (SPIR-V environment spec, "Precision and Operation of SPIR-V Instructions"),
// which on lavapipe moved equirect taps by ~1% of a texel; this one is the same on every driver.
float atan_unit(float x) {
    float base = 0.0;
    if (x > 0.41421356237309503) { // tan(pi/8)
        base = 0.25 * PI;
        x = (x - 1.0) / (x + 1.0);
    }
    float z = x * x;
    return base + (((0.0805374449538 * z - 0.138776856032) * z + 0.199777106478) * z - 0.333329491539) * z * x + x;
}

float atan2_precise(float y, float x) {
    float ax = abs(x), ay = abs(y);
    if (ax == 0.0 && ay == 0.0) return 0.0;
    float a = ay <= ax ? atan_unit(ay / ax) : 0.5 * PI - atan_unit(ax / ay);
    if (x < 0.0) a = PI - a;
    return y < 0.0 ? -a : a;
}

vec2 equirect_uv(vec3 d) {
    float u = atan2_precise(d.x, -d.z) / (2.0 * PI) + 0.5;
    float v = atan2_precise(length(d.xz), d.y) / PI;
    return vec2(u, v);
}

#endif
