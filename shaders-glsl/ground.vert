#version 450
#extension GL_GOOGLE_include_directive : require
// Forward pass, shadow catcher: one quad per ground cell that lists at least one sphere (instance =
// cell), so the ground is drawn only where some sphere can cast F < 1 - epsilon. Empty cells
// collapse to a degenerate (zero-area) quad that rasterises nothing.
#include "frame.glsl"
#define SHADOW_SET 2
#define SHADOW_SPHERES_BINDING 0
#define SHADOW_CELLS_BINDING 1
#include "shadow_scene.glsl"

layout(location = 0) out vec3 out_position;

void main() {
    uint cell = uint(gl_InstanceIndex);
    uvec2 n = shadow_data.counts.xy;
    uvec2 c = uvec2(cell % n.x, cell / n.x);
    // Two triangles in (x, z), counter-clockwise seen from above (+Y), so back-face culling drops
    // the plane for a camera below the ground.
    const uvec2 corners[6] = uvec2[6](uvec2(0, 0), uvec2(0, 1), uvec2(1, 0),
                                      uvec2(1, 0), uvec2(0, 1), uvec2(1, 1));
    uvec2 k = corners[gl_VertexIndex];
    vec2 lo = shadow_data.region.xy, hi = shadow_data.region.zw;
    vec2 xz = lo + (hi - lo) * vec2(c + k) / vec2(n);
    if (shadow_cells.cell_data[2 * cell + 1] == 0u) xz = lo;
    out_position = vec3(xz.x, shadow_data.params.x, xz.y);
    gl_Position = frame.view_proj * vec4(out_position, 1.0);
}
