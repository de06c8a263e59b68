#version 450
#extension GL_GOOGLE_include_directive : require
// Forward pass, object: glTF metallic-roughness material lit by the IBL (ibl.glsl).
#include "frame.glsl"
#include "ibl.glsl"

layout(set = 0, binding = 1) uniform samplerCube environment;
layout(set = 0, binding = 2) uniform samplerCube irradiance_cube;
layout(set = 0, binding = 3) uniform samplerCubeArray specular_cube;
layout(set = 0, binding = 4) uniform sampler2D dfg_table;
layout(set = 0, binding = 6) uniform samplerCubeArray specular_wide;
layout(set = 0, binding = 7) uniform sampler2D split_weight_table;

layout(set = 1, binding = 0) uniform sampler2D base_color_tex;
layout(set = 1, binding = 1) uniform sampler2D metallic_roughness_tex;
layout(set = 1, binding = 2) uniform sampler2D normal_tex;
layout(set = 1, binding = 3) uniform sampler2D occlusion_tex;
layout(set = 1, binding = 4) uniform sampler2D emissive_tex;
// Per texture slot (the order of bindings 0-4), the rows of its 2x3 uv matrix (KHR_texture_transform,
// identity without it); row 0's w picks the coordinate set (0: TEXCOORD_0, 1: TEXCOORD_1).
layout(set = 1, binding = 5) uniform TextureCoordinates {
    vec4 rows[10];
} texcoords;
const int BASE_COLOR = 0, METALLIC_ROUGHNESS = 1, NORMAL = 2, OCCLUSION = 3, EMISSIVE = 4;

layout(push_constant) uniform Material {
    vec4 base_color;
    vec4 emissive_normal_scale;   // xyz emissive factor, w normal scale
    vec4 metal_rough_occ_cutoff;  // metallic, roughness, occlusion strength, alpha cutoff (< 0: opaque)
    uint flags;                   // bit 0: has a normal texture
} material;

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec2 in_uv;
layout(location = 3) in vec4 in_tangent;
layout(location = 4) in vec2 in_uv1;
layout(location = 5) in vec4 in_color;
layout(location = 0) out vec4 out_color;

vec2 slot_uv(int slot) {
    vec4 r0 = texcoords.rows[2 * slot], r1 = texcoords.rows[2 * slot + 1];
    vec3 uv = vec3(r0.w > 0.5 ? in_uv1 : in_uv, 1.0);
    return vec2(dot(r0.xyz, uv), dot(r1.xyz, uv));
}

vec3 shading_normal(vec3 n) {
    if ((material.flags & 1u) == 0u) return n;
    vec2 uv = slot_uv(NORMAL);
    vec3 tn = texture(normal_tex, uv).xyz * 2.0 - 1.0;
    tn.xy *= material.emissive_normal_scale.w;
    vec3 t, b;
    if (dot(in_tangent.xyz, in_tangent.xyz) > 0.0) {
        t = normalize(in_tangent.xyz - n * dot(n, in_tangent.xyz));
        b = cross(n, t) * (in_tangent.w < 0.0 ? -1.0 : 1.0);
    } else {
        // No TANGENT attribute: cotangent frame from screen-space derivatives (Schueler 2013,
        // "Followup: Normal Mapping Without Precomputed Tangents"). Its T and B are the gradients
        // of u and v times det(dp1, dp2, n), which is negative for a front face in Vulkan's y-down
        // framebuffer: the sign is taken out. glTF's v grows down the image and its normal maps are
        // "+Y up" (§3.9.3), so b = -grad v.
        vec3 dp1 = dFdx(in_position), dp2 = dFdy(in_position);
        vec2 duv1 = dFdx(uv), duv2 = dFdy(uv);
        vec3 dp2perp = cross(dp2, n), dp1perp = cross(n, dp1);
        t = dp2perp * duv1.x + dp1perp * duv2.x;
        b = dp2perp * duv1.y + dp1perp * duv2.y;
        float m = max(dot(t, t), dot(b, b));
        if (!(m > 1e-20)) return n; // uv without gradient: no frame to map into
        float s = (dot(cross(dp1, dp2), n) < 0.0 ? -1.0 : 1.0) * inversesqrt(m);
        t *= s;
        b *= -s;
    }
    vec3 mapped = mat3(t, b, n) * tn;
    return dot(mapped, mapped) > 0.0 ? normalize(mapped) : n;
}

void main() {
    vec4 base = material.base_color * in_color * texture(base_color_tex, slot_uv(BASE_COLOR));
    float cutoff = material.metal_rough_occ_cutoff.w;
    if (cutoff >= 0.0 && base.a < cutoff) discard;
    vec4 mr = texture(metallic_roughness_tex, slot_uv(METALLIC_ROUGHNESS)); // glTF: G roughness, B metallic
    float metallic = clamp(material.metal_rough_occ_cutoff.x * mr.b, 0.0, 1.0);
    float roughness = clamp(material.metal_rough_occ_cutoff.y * mr.g, 0.0, 1.0);
    float occlusion = 1.0 + material.metal_rough_occ_cutoff.z * (texture(occlusion_tex, slot_uv(OCCLUSION)).r - 1.0);
    if (frame.unlit != 0u) {
        out_color = finish(base.rgb, base.a);
        return;
    }
    vec3 n = normalize(in_normal);
    if (!gl_FrontFacing) n = -n;
    n = shading_normal(n);
    vec3 v = normalize(frame.camera_pos.xyz - in_position);
    // McGuire et al. 2013's diffuse (the lowest MIP level in the normal's direction) is kept as a
    // comparison mode for the seed's Fig. 4; it changes the diffuse term alone (the split sum mixes
    // in the irradiance cube it was fitted with).
    vec3 e_cube = ibl_irradiance(irradiance_cube, n);
    vec3 e = frame.mcguire_diffuse != 0u ? textureLod(environment, n, frame.mcguire_lod).rgb : e_cube;
    vec3 color = ibl_shade(e, e_cube, specular_cube, specular_wide, dfg_table, split_weight_table, frame.specular,
                           n, v, base.rgb, metallic, roughness, occlusion);
    color += material.emissive_normal_scale.xyz * texture(emissive_tex, slot_uv(EMISSIVE)).rgb;
    out_color = finish(color, base.a);
}
