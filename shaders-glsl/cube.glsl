// Cube map face conventions, shared by every pass that reads or writes a cube map.
// Faces in Vulkan order 0..5 = +X, -X, +Y, -Y, +Z, -Z. The (s, t) of a face follow the Vulkan spec's
// "Cube Map Face Selection" table (major axis rx → sc = -rz, tc = -ry, and so on), so a direction built
// here and then sampled through a samplerCube lands on the same texel.
#ifndef CUBE_GLSL
#define CUBE_GLSL

// Unnormalised direction through face coordinates (s, t) in [0,1]^2.
vec3 cube_dir_unnormalised(uint face, vec2 st) {
    vec2 uv = 2.0 * st - 1.0;
    switch (face) {
    case 0u: return vec3(1.0, -uv.y, -uv.x);
    case 1u: return vec3(-1.0, -uv.y, uv.x);
    case 2u: return vec3(uv.x, 1.0, uv.y);
    case 3u: return vec3(uv.x, -1.0, -uv.y);
    case 4u: return vec3(uv.x, -uv.y, 1.0);
    default: return vec3(-uv.x, -uv.y, -1.0);
    }
}

vec3 cube_dir(uint face, vec2 st) { return normalize(cube_dir_unnormalised(face, st)); }

// Direction of the centre of texel `texel` of an n x n face.
vec3 cube_texel_dir(uint face, uvec2 texel, uint n) {
    return cube_dir(face, (vec2(texel) + 0.5) / float(n));
}

#endif
