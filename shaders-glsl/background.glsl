// What the camera sees behind the virtual object, shared by background.frag and by the ground
// plane's shadow catcher (background_shadow.frag), which darkens it by the shadow factor.
// The includer includes frame.glsl and declares `environment` (binding 1) and `camera_frame`
// (binding 5).
#ifndef BACKGROUND_GLSL
#define BACKGROUND_GLSL

// The radiance seen along world direction `dir` from the camera: the environment cube at level 0,
// or, in an AR session, the camera frame itself (capture's decoded, exposure-normalised image;
// the render camera is the phone's, so `dir` projects back to the target pixel it came through,
// and camera_uv takes that pixel's uv to the frame's). The float64 twin is forward.rs
// `background_texel`.
vec3 background_radiance(samplerCube environment, sampler2D camera_frame, vec3 dir) {
    if (frame.camera_background == 0u) return textureLod(environment, dir, 0.0).rgb;
    vec4 clip = frame.view_proj * vec4(frame.camera_pos.xyz + dir, 1.0);
    vec2 target_uv = clip.xy / clip.w * 0.5 + 0.5;
    vec3 t = vec3(target_uv, 1.0);
    vec2 uv = vec2(dot(frame.camera_uv[0].xyz, t), dot(frame.camera_uv[1].xyz, t));
    ivec2 size = textureSize(camera_frame, 0);
    ivec2 p = clamp(ivec2(uv * vec2(size)), ivec2(0), size - 1);
    return texelFetch(camera_frame, p, 0).rgb;
}

#endif
