#version 450
// Benchmark baseline (arlight bench capture): moves the bytes a capture pass moves — it reads the
// frame's planes and writes as many bytes as the decoded frame plus the cube texels the projection
// writes — with no arithmetic, so the capture's time can be read as a ratio to pure traffic.
layout(local_size_x = 64) in;
layout(std430, set = 0, binding = 0) readonly buffer Src { uint src[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Dst { uint dst[]; };
// row: invocations per row of the grid (rows of at most 65535 workgroups, as even as they divide).
layout(push_constant) uniform Push { uint src_words; uint dst_words; uint row; } pc;

void main() {
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * pc.row;
    if (i >= pc.dst_words) return;
    dst[i] = src[i % pc.src_words];
}
