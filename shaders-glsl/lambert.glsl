// Exact cosine-weighted solid angle of a spherical polygon above a normal's horizon, the building
// block of the seed's all-faces diffuse (section 2: every face of the cube contributes, without
// seams). A square patch of a cube face projects onto the sphere as a polygon whose edges are great
// circle arcs (a straight line on a face lies in a plane through the centre), so Lambert's formula
// (Lambert 1760; Arvo 1995, "Applications of Irradiance Tensors", eq. 10) is exact for it:
//     F = (1 / 2pi) | sum_i theta_i (n . g_i) |,   g_i = unit normal of the plane of edge i,
// theta_i the edge's arc length, after clipping the polygon to n . w >= 0 (the horizon is a great
// circle too, so the clipped polygon still has great-circle edges). F is (1/pi) of the integral of
// max(0, n.w) over the patch: a patch of constant radiance L contributes L * F to E(n)/pi.
// renderer/src/convolve/reference.rs holds the float64 twin (reference::polygon_form_factor).
#ifndef LAMBERT_GLSL
#define LAMBERT_GLSL

// Arc angle times n . (unit edge-plane normal), robust for short edges (atan2, not acos).
float lambert_edge(vec3 a, vec3 b, vec3 n) {
    vec3 c = cross(a, b);
    float s = length(c);
    if (s < 1e-20) return 0.0;
    return atan(s, dot(a, b)) * dot(n, c) / s;
}

// Form factor of the quad v[0..3] (unit directions, either winding) above the horizon of n.
float quad_form_factor(vec3 n, vec3 v0, vec3 v1, vec3 v2, vec3 v3) {
    vec3 v[4] = vec3[4](v0, v1, v2, v3);
    float h[4] = float[4](dot(n, v0), dot(n, v1), dot(n, v2), dot(n, v3));
    if (h[0] >= 0.0 && h[1] >= 0.0 && h[2] >= 0.0 && h[3] >= 0.0) {
        // Entirely above the horizon: no clipping (the common case).
        float sum = lambert_edge(v0, v1, n) + lambert_edge(v1, v2, n) + lambert_edge(v2, v3, n)
                  + lambert_edge(v3, v0, n);
        return abs(sum) * (1.0 / (2.0 * 3.14159265358979323846));
    }
    if (h[0] <= 0.0 && h[1] <= 0.0 && h[2] <= 0.0 && h[3] <= 0.0) return 0.0;
    // Sutherland-Hodgman against the plane n.w = 0: a quad gives at most 5 vertices.
    vec3 p[5];
    int count = 0;
    for (int i = 0; i < 4; ++i) {
        int j = (i + 1) & 3;
        if (h[i] >= 0.0) p[count++] = v[i];
        if ((h[i] >= 0.0) != (h[j] >= 0.0)) {
            float t = h[i] / (h[i] - h[j]);
            p[count++] = normalize(mix(v[i], v[j], t));
        }
    }
    float sum = 0.0;
    for (int i = 0; i < count; ++i) sum += lambert_edge(p[i], p[(i + 1) % count], n);
    return abs(sum) * (1.0 / (2.0 * 3.14159265358979323846));
}

#endif
