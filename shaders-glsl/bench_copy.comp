#version 450
// Benchmark baseline (arlight bench capture): moves the bytes a capture pass moves — it reads the
// frame's planes and writes as many bytes as the decoded frame plus the cube texels the projection
// writes — with no arithmetic, so the capture's time can be read as a ratio to pure traffic.
layout(local_size_x = 64) in;
layout(std430, set = 0, binding = 0) readonly buffer Src { uint src[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Dst { uint dst[]; };
layout(push_constant) uniform Push { uint src_words; uint dst_words; } pc;

void main() {
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * 65535u * 64u;
    if (i >= pc.dst_words) return;
    dst[i] = src[i % pc.src_words];
}
