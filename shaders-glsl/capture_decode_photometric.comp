#version 450
#extension GL_GOOGLE_include_directive : require
// The capture's decode for a camera with a tabulated (EMoR) response or vignetting
// (capture/response.rs): capture_decode.glsl with yuv.glsl's photometric model compiled in.
#define CAPTURE_PHOTOMETRIC
#include "capture_decode.glsl"
