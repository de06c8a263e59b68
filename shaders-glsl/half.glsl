// Round-to-nearest conversion to fp16 before an rgba16f store. Vulkan leaves the rounding of a
// float written to a 16-bit float image to the implementation (round-to-nearest-even or toward
// zero); lavapipe truncates, which biases every write by half an ulp on average (-2.4e-4 relative),
// and the bias compounds down a MIP chain. Storing a value that is already exactly representable
// makes the hardware's rounding mode irrelevant.
#ifndef HALF_GLSL
#define HALF_GLSL

float nearest_half(float x) {
    // Snap to the fp16 grid in f32 arithmetic: exact (powers of two, roundEven), and nothing a
    // driver's optimiser can fold away, unlike unpackHalf2x16(packHalf2x16(x)).
    if (isnan(x) || isinf(x) || x == 0.0) return x;
    int e;
    frexp(x, e);                                  // |x| in [2^(e-1), 2^e)
    float ulp = ldexp(1.0, max(e - 11, -24));     // 10 fraction bits; subnormals below 2^-14
    return roundEven(x / ulp) * ulp;
}

vec3 nearest_half(vec3 v) { return vec3(nearest_half(v.x), nearest_half(v.y), nearest_half(v.z)); }

vec4 nearest_half(vec4 v) {
    return vec4(nearest_half(v.x), nearest_half(v.y), nearest_half(v.z), nearest_half(v.w));
}

#endif
