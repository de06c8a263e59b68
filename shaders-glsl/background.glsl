// What the camera sees behind the virtual object, shared by background.frag and by the ground
// plane's shadow catcher (ground.frag), which darkens the same radiance by the shadow factor.
#ifndef BACKGROUND_GLSL
#define BACKGROUND_GLSL

// The radiance seen along world direction `dir` from the camera: the environment cube at level 0.
vec3 background_radiance(samplerCube environment, vec3 dir) {
    return textureLod(environment, dir, 0.0).rgb;
}

#endif
