#version 450
#extension GL_GOOGLE_include_directive : require
// Environment stage: one MIP level of the cube map from the level above, per face.
// Each parent texel is the solid-angle-weighted mean of its four children, so radiance times solid
// angle (the quantity every convolution integrates) is preserved from level to level; a plain box
// filter would over-weight the small corner texels of each face. The children's exact solid angles
// come from a float64 table (the same for all six faces by symmetry): in f32 the closed form
// cancels catastrophically for small texels, and the differential form drifts by O(d^2) per level.

#include "half.glsl"
layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
layout(set = 0, binding = 0, rgba16f) uniform readonly image2DArray src;
layout(set = 0, binding = 1, rgba16f) uniform writeonly image2DArray dst;
layout(std430, set = 0, binding = 2) readonly buffer SolidAngles { float solid_angle[]; } table;
// Faces face_base + z, the rectangle [x0, x1) x [y0, y1) of this level (a whole face, or above the
// texels a capture rewrote).
layout(push_constant) uniform Push { uint dst_size; uint table_offset; uint face_base; uint x0; uint y0; uint x1; uint y1; } pc;

void main() {
    uvec3 id = gl_GlobalInvocationID + uvec3(pc.x0, pc.y0, pc.face_base);
    if (id.x >= pc.x1 || id.y >= pc.y1) return;
    uint child_size = 2u * pc.dst_size;
    vec4 sum = vec4(0.0);
    float wsum = 0.0;
    for (uint k = 0u; k < 4u; ++k) {
        uvec2 c = 2u * id.xy + uvec2(k & 1u, k >> 1u);
        float w = table.solid_angle[pc.table_offset + c.y * child_size + c.x];
        sum += w * imageLoad(src, ivec3(c, id.z));
        wsum += w;
    }
    // Alpha is averaged like colour: 1 stays 1 for an environment, and the capture's coverage cube
    // (alpha = fraction seen, colour premultiplied) becomes its pull pyramid.
    imageStore(dst, ivec3(id), nearest_half(sum / wsum));
}
