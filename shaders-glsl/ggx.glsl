// GGX (Trowbridge-Reitz) microfacet distribution and its importance sampling, alpha = roughness^2
// (glTF's perceptual roughness). renderer/src/convolve/reference.rs holds the float64 twins.
#ifndef GGX_GLSL
#define GGX_GLSL

float ggx_d(float n_dot_h, float alpha) {
    float a2 = alpha * alpha;
    float f = (n_dot_h * a2 - n_dot_h) * n_dot_h + 1.0;
    return a2 / (3.14159265358979323846 * f * f);
}

// Hammersley point i of n (radical inverse in base 2).
vec2 hammersley(uint i, uint n) {
    return vec2((float(i) + 0.5) / float(n), float(bitfieldReverse(i)) * 2.3283064365386963e-10);
}

// Half vector around +Z for GGX, pdf(h) = D(h) (n.h) (Walter et al. 2007, eq. 35-36).
vec3 ggx_sample_h(vec2 xi, float alpha) {
    float phi = 2.0 * 3.14159265358979323846 * xi.y;
    float cos_t = sqrt((1.0 - xi.x) / (1.0 + (alpha * alpha - 1.0) * xi.x));
    float sin_t = sqrt(max(0.0, 1.0 - cos_t * cos_t));
    return vec3(sin_t * cos(phi), sin_t * sin(phi), cos_t);
}

// Orthonormal basis around n (Duff et al. 2017, "Building an Orthonormal Basis, Revisited").
mat3 basis_around(vec3 n) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float b = n.x * n.y * a;
    vec3 t = vec3(1.0 + s * n.x * n.x * a, s * b, -s * n.x);
    vec3 bt = vec3(b, s + n.y * n.y * a, -n.y);
    return mat3(t, bt, n);
}

#endif
