// Real spherical harmonics to band 2 (Ramamoorthi & Hanrahan 2001, eq. 3), evaluated directly in
// arlight's world frame (x, y, z) = (d.x, d.y, d.z); any orthonormal frame serves for irradiance.
// Order: L00, L1-1, L10, L11, L2-2, L2-1, L20, L21, L22. renderer/src/convolve/sh.rs holds the float64 twin.
#ifndef SH9_GLSL
#define SH9_GLSL

// The constants at full precision: 1/(2 sqrt pi), sqrt3/(2 sqrt pi), sqrt15/(2 sqrt pi),
// sqrt5/(4 sqrt pi), sqrt15/(4 sqrt pi) (the paper prints them to 6 digits).
void sh9_basis(vec3 d, out float y[9]) {
    y[0] = 0.28209479177387814;
    y[1] = 0.4886025119029199 * d.y;
    y[2] = 0.4886025119029199 * d.z;
    y[3] = 0.4886025119029199 * d.x;
    y[4] = 1.0925484305920792 * d.x * d.y;
    y[5] = 1.0925484305920792 * d.y * d.z;
    y[6] = 0.31539156525252005 * (3.0 * d.z * d.z - 1.0);
    y[7] = 1.0925484305920792 * d.x * d.z;
    y[8] = 0.5462742152960396 * (d.x * d.x - d.y * d.y);
}

#endif
