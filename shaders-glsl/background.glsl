// What the camera sees behind the virtual object, shared by background.frag and by the ground
// plane's shadow catcher (ground.frag), which darkens the same radiance by the shadow factor.
// The includer includes frame.glsl and declares `environment` (binding 1) and `camera_frame`
// (binding 5).
#ifndef BACKGROUND_GLSL
#define BACKGROUND_GLSL

// The radiance seen along world direction `dir` from the camera: the environment cube at level 0,
// or, in an AR session, the camera frame itself (capture's decoded, exposure-normalised image;
// the render camera is the phone's, so `dir` projects back to the pixel it came through).
vec3 background_radiance(samplerCube environment, sampler2D camera_frame, vec3 dir) {
    if (frame.camera_background == 0u) return textureLod(environment, dir, 0.0).rgb;
    vec4 clip = frame.view_proj * vec4(frame.camera_pos.xyz + dir, 1.0);
    vec2 uv = clip.xy / clip.w * 0.5 + 0.5;
    ivec2 size = textureSize(camera_frame, 0);
    ivec2 p = clamp(ivec2(uv * vec2(size)), ivec2(0), size - 1);
    return texelFetch(camera_frame, p, 0).rgb;
}

#endif
